"""The budget's centroid noise from the physical-optics images (``[lowfs] noise_model``, issue #12
item 2): the key's validation, the Fourier spot table's window responses reaching the kernel's star
arrays (linear in distance like the Strehl), the PSD crop's Strehl factor against the whole grid,
and the budget's evaluator on the measured response against the full photon-drawing simulation of
the HARMONI preset. The closed forms and the 8 m test-pupil comparison (1×1, 2×2, CoG, quad cell)
are in crates/skycov-core/src/physical_wfs/response_tests.rs."""

import dataclasses

import numpy as np
import pytest

import skycov
from skycov import _core, noise_curves
from skycov.system import fourier_spot, physics


def _harmoni(**lowfs):
    base = skycov.System.harmoni_ltao()
    return skycov.System.harmoni_ltao(lowfs=dataclasses.replace(base.lowfs, **lowfs))


@pytest.fixture(scope="module")
def harmoni():
    return _harmoni(noise_model="physical")


def test_noise_model_key_is_validated():
    """A value outside "physical"/"analytic" is refused naming lowfs.noise_model; "physical" with a
    spot without a residual PSD ("ltao") is refused when the star arrays are built."""
    with pytest.raises(ValueError, match=r"lowfs\.noise_model"):
        _harmoni(noise_model="gaussian")
    s = skycov.System.harmoni_ltao(spot=skycov.NgsSpot(model="ltao"),
                                   lowfs=dataclasses.replace(skycov.System.harmoni_ltao().lowfs,
                                                             noise_model="physical"))
    with pytest.raises(ValueError, match=r"lowfs\.noise_model.*'fourier'"):
        physics.star_arrays(s, [10.0], [0.0], [1e5], {"H": np.array([15.0])})
    assert physics.noise_model(skycov.System.harmoni_ltao(spot=skycov.NgsSpot(model="ltao"))) == "analytic"


def test_star_arrays_carry_the_response(harmoni):
    """"physical": a seventh (n × 9) array, at a node the node's row, midway between two nodes
    their mean (linear in distance, as the Strehl); "analytic" (explicit: the preset's None
    resolves to "physical" for the Fourier spot, physics.noise_model) gives the six arrays of
    the Gaussian spot."""
    assert physics.noise_model(harmoni) == "physical"
    assert physics.noise_model(skycov.System.harmoni_ltao()) == "physical"
    assert physics.noise_model(_harmoni(noise_model="analytic")) == "analytic"
    rows = sorted((r for r in harmoni.spot_table() if r["band"] == "H"), key=lambda r: r["distance_arcsec"])
    a = physics.star_arrays(harmoni, [30.0, 32.5], [0.0, 0.0], [1e5, 1e5], {"H": np.array([15.0, 15.0])})
    assert len(a) == 7 and a[6].shape == (2, len(physics.WINDOW_RESPONSE_FIELDS))
    for j, f in enumerate(physics.WINDOW_RESPONSE_FIELDS):
        assert a[6][0, j] == pytest.approx(rows[6][f], rel=1e-12)
        assert a[6][1, j] == pytest.approx(0.5 * (rows[6][f] + rows[7][f]), rel=1e-12)
    # the window loses light off axis: 53 % on axis, 5 % at 30″ (the Strehl 0.74 → 0.05). Re-pinned
    # for the preset's LO window 6 → 4 px (2026-12-22; 30 → 20 mas): on axis the Strehl times an
    # obstructed Airy core's share of a 20 mas square (0.720, bench/window_disc_vs_square.py's
    # spot; 0.863 in 30 mas) gives 0.74 × 0.720 = 0.533 (0.639 for the old 0.635), the halo's
    # light inside the square being small; at 30″ the halo is most of it (0.052 × 0.720 = 0.038
    # from the core)
    assert rows[0]["in_window"] == pytest.approx(0.527, abs=0.01)  # LO window 6 → 4 px: was 0.635
    assert rows[6]["in_window"] == pytest.approx(0.048, abs=0.01)  # LO window 6 → 4 px: was 0.074
    b = physics.star_arrays(_harmoni(noise_model="analytic"), [30.0], [0.0], [1e5], {"H": np.array([15.0])})
    assert len(b) == 6


def test_crop_strehl_factor_against_the_whole_grid(harmoni):
    """The response on the PSD cropped to 256² with the Strehl factor exp(−σ²_c) of the dropped
    frequencies gives the whole 512² grid's window flux, signal and photon moment within 1 %
    (48 frames each, on axis: the per-frame scatter of W is ~1 %, so the SE is ~0.2 %); without the
    factor the crop is 4.6 % high (σ²_c = 0.046 rad², pinned)."""
    psd, dk = noise_curves.residual_psd(harmoni, 0.0)
    full = fourier_spot.window_response(harmoni, psd, dk, "H", frames=48, crop_n=None)
    crop = fourier_spot.window_response(harmoni, psd, dk, "H", frames=48, crop_n=256)
    assert crop["cropped_phase_var_rad2"] == pytest.approx(0.046, abs=0.002)
    for k in ("in_window", "gain_r", "gain_t", "moment_r", "moment_t", "pixel_moment_r", "pixel_moment_t"):
        assert crop[k] == pytest.approx(full[k], rel=0.01), k
    assert crop["window"] / full["window"] - 1.0 == pytest.approx(0.047, abs=0.01)


def test_budget_against_the_full_simulation(harmoni):
    """HARMONI preset, H, on axis, 1×1 CoG (5 mas, 4×4, 1 e⁻, F² = 1.3, dark + sky at 800 Hz) on the
    PSD cropped to 256² for both: the budget's physical σ² (response of 200 frames, another seed)
    against noise_curve (600 frames, Poisson photons) within 10 % + 3 combined SE at 10², 10³ and
    10⁴ PDE (model SNR 6–75); the analytic model misses the simulation by more than that at the
    ends (docs/validation.md). With the former 6×6 window it was 2–4× below at every flux; with
    the preset's 4×4 (TIPTOP's window, 2026-12-22) it is 0.74× at 10² PDE, 0.97× at 10³ and 1.66×
    at 10⁴ (measured 2026-12-22; why the Gaussian model crosses the images at this window is not
    analysed here — the budget does not use it for the Fourier spot)."""
    psd, dk = noise_curves.residual_psd(harmoni, 0.0, crop_n=256)
    ph = np.array([1e2, 1e3, 1e4])
    rate = 800.0
    sim = noise_curves.simulate_size(harmoni, psd, dk, photons=ph, frames=600, seed=5, frame_rate_hz=rate)
    var, snr, r = noise_curves.physical_curve(harmoni, psd, dk, ph, rate, frames=200, seed=6)
    v = 0.5 * (sim["var_x"] + sim["var_y"])  # physical_curve's σ² is the mean of the axes
    se = 0.5 * np.hypot(sim["var_se_x"], sim["var_se_y"])
    se = np.hypot(se, 0.5 * np.hypot(r["floor_se_r"], r["floor_se_t"]))
    assert np.all(snr >= 3.0)
    assert np.all(np.abs(var - v) < 0.1 * v + 3 * se), (var / v, se / v)
    va, _ = noise_curves.analytic_curve(harmoni, ph, 0.0, rate)
    # LO window 6 → 4 px (2026-12-22): was np.all(va < 0.6 * v), 2–4× below at 6 px
    assert va[0] < 0.8 * v[0] and va[2] > 1.4 * v[2], va / v


def test_slope_noise_names_a_bad_response():
    with pytest.raises(ValueError, match="window_response"):
        _core.slope_noise("cog", 6, 2.4e-8, 1.0, 1.0, 0.0, np.array([100.0]), 0.5, 0.5, 4e-8, 3e-6,
                          window_response=(0.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.0, 0.0))


def test_kernel_reads_a_nan_response_as_the_analytic_one(harmoni):
    """A star whose response row is NaN (no tilt response at its node) is evaluated with the
    analytic response: the budget equals the six-array evaluation of the same preparation read as
    analytic (the physical one refuses six arrays) bit for bit; a response array of the
    wrong shape is refused naming window_response."""
    prep = harmoni.prepared()
    a = physics.star_arrays(harmoni, [10.0], [0.0], [2e5], {"H": np.array([15.0])})
    nan = a[:6] + (np.full((1, len(physics.WINDOW_RESPONSE_FIELDS)), np.nan),)
    b7, _ = prep.core.evaluate(nan, (0.0, 0.0))
    b6, _ = prep.core.with_noise_model("analytic").evaluate(a[:6], (0.0, 0.0))
    for k in b6:
        np.testing.assert_array_equal(b7[k], b6[k])
    bp, _ = prep.core.evaluate(a, (0.0, 0.0))
    assert bp["noise_x"][0] > b6["noise_x"][0]  # the measured response is noisier here
    with pytest.raises(ValueError, match="window_response"):
        prep.core.evaluate(a[:6] + (np.zeros((1, 4)),), (0.0, 0.0))


def test_preparation_response_exact_gain_and_floor_target(harmoni):
    """The preparation's response at (30″, 0) on the preset (1×1, H, 4×4 CoG of 5 mas): the gain is
    calibrated on the exact long exposure (core long_exposure.rs), so it does not depend on the seed
    (two seeds: equal to 1e-12), and it agrees with the finite-screen calibration's mean over 10
    seeds of 512 screens each, 0.6023 ± 0.0026 (radial) and 0.6774 ± 0.0019 (tangential)
    (`bench/window_response_axes.py --scatter 30 --screens 512`, an independent run of screens;
    within 3 SE). The floor target is met: each axis's floor SE ≤ 5 % of the floor (the bound the
    preparation sets), or the frames reached the cap."""
    psd, dk = noise_curves.residual_psd(harmoni, 30.0)
    r = fourier_spot.window_response(harmoni, psd, dk, "H")
    other = fourier_spot.window_response(harmoni, psd, dk, "H", seed=fourier_spot.RESPONSE_SEED + 7,
                                         floor_rel_se=None)
    assert fourier_spot.RESPONSE_CALIBRATION_SCREENS == 0
    for ax, (mean, se) in (("r", (0.6023, 0.0026)), ("t", (0.6774, 0.0019))):
        g = r[f"calibrated_gain_{ax}"]
        assert g == pytest.approx(other[f"calibrated_gain_{ax}"], rel=1e-12)
        assert abs(g - mean) < 3 * se, (ax, g)
        assert (r[f"floor_se_{ax}"] <= 0.05 * r[f"floor_{ax}"] * (1 + 1e-9)
                or r["frames"] == fourier_spot.RESPONSE_MAX_FRAMES), (ax, r[f"floor_{ax}"], r[f"floor_se_{ax}"])
    assert other["frames"] == fourier_spot.RESPONSE_FRAMES < r["frames"] <= fourier_spot.RESPONSE_MAX_FRAMES
