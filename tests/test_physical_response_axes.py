"""The physical window response per axis (issue #12 item 2): off axis the LTAO halo is elongated
radially, so the centroid noise of a star at (d, 0) differs along x (radial) and y (tangential).
Checks: each axis's response against the photon-drawing simulation of that axis
(``_core.noise_curve``, Poisson photons), the gains and the tangential/radial ratio at 30″, the
Jensen bias of the old axis-averaged booking, the guard against star arrays without the
responses, and the one noise model of ``studies.tomography_vs_modes``. The rotation of the
(radial, tangential) pair into the budget's x/y block is tested in
crates/skycov-core/src/budget/axes_tests.rs."""

import dataclasses

import numpy as np
import pytest

import skycov
from skycov import _core, noise_curves, photometry, studies
from skycov.system import physics
from skycov.units import RAD_TO_MAS

SEED = 2016
PHOTONS = np.array([1e3, 3e3, 1e4])


@pytest.fixture(scope="module")
def harmoni():
    """The preset with the 6 × 6 window of the diagnosis (bench/window_response_axes.py, whose
    independent 2000-frame run gives the pins below): the anisotropy is largest there (the preset's
    4 × 4 window truncates the radially elongated halo: t/r 0.67–0.80 at 30″ in 600 frames,
    against < 0.5 at 6 px), and the sensitivity study steps the window to 6 px."""
    preset = skycov.System.harmoni_ltao()
    return skycov.System.harmoni_ltao(lowfs=dataclasses.replace(preset.lowfs, window_px=6))


@pytest.fixture(scope="module")
def at30(harmoni):
    """The response (600 frames) and the simulation (600 frames, Poisson photons only, F² = 1) of
    the preset's sensor (1×1, H, 6×6 CoG of 5 mas) at (30″, 0) on the 256² PSD, same seed: the
    same gain calibration (32 screens, stream 2) and noise-free frames, so what is compared is
    the delta method's photon term against drawn photons, per axis."""
    w = harmoni.lowfs
    lam = photometry.band_wavelength_m(w.sensed_bands[0])
    psd, dk = noise_curves.residual_psd(harmoni, 30.0, crop_n=256)
    args = (psd, dk, harmoni.telescope._core, w.n_subapertures, lam, w.pixel_scale_mas / RAD_TO_MAS,
            w.window_px, w.centroider)
    c = _core.noise_curve(*args, 0.0, 0.0, 1.0, PHOTONS, 600, SEED)
    r = _core.window_response(*args, 600, SEED, calibration_screens=32)
    return c, r


def _fields(r):
    return tuple(float(r[f]) for f in physics.WINDOW_RESPONSE_FIELDS)


def _budget_var(harmoni, fields, photons, per_axis=True):
    w = harmoni.lowfs
    # no read noise, no background, F = 1, no aliasing floor: the simulation's detector
    return _core.slope_noise(w.centroider, int(w.window_px), w.pixel_scale_mas / RAD_TO_MAS, 0.0, 1.0, 0.0,
                             photons, 0.0, 0.05, 1e-8, 3e-6, window_response=fields, per_axis=per_axis)


def test_per_axis_response_against_the_simulation(harmoni, at30):
    """At (30″, 0), 10³–10⁴ photons (window SNR 8.6–27): the budget's σ² of each axis (the
    response's own gain, moment and floor, noise.rs's evaluator with its normalising factor)
    within 3 % + 3 SE of the simulated variance of that axis (SE: the simulation's
    √((m₄ − m₂²)/M) and the response's photon-term SE combined; 3 %: the delta method's second
    order at W N ≥ 74 photons in the window). The axes differ by more than their SE: radial
    (x) ≈ 2.5 × tangential (y)."""
    c, r = at30
    vr, vt, _ = _budget_var(harmoni, _fields(r), PHOTONS)
    for axis, ax, pred in (("x", "r", vr), ("y", "t", vt)):
        sim = np.asarray(c[f"var_{axis}"])
        g = r[f"calibrated_gain_{ax}"]
        se = np.hypot(np.asarray(c[f"var_se_{axis}"]), r[f"photon_se_{ax}"] / (g * g * PHOTONS))
        assert np.all(np.abs(pred - sim) < 0.03 * sim + 3 * se), (axis, pred / sim, se / sim)
    ratio = np.asarray(c["var_y"]) / np.asarray(c["var_x"])
    assert np.all(ratio < 0.5), ratio


def test_gains_and_the_axis_ratio_at_30(at30):
    """Pinned against the diagnosis's independent run (bench/window_response_axes.py, seed 2016, the
    same 32-screen calibration, 2000 frames): g_r = 0.348, g_t = 0.509 (the calibration alone:
    to 1e-3); the tangential/radial photon coefficient A_t g_r²/(A_r g_t²) = 0.40 and floor ratio
    0.35 (the 2000-frame values; here 600 frames, ±0.05: their SE ≈ 8 % and 4 %)."""
    _, r = at30
    assert r["calibrated_gain_r"] == pytest.approx(0.348, abs=1e-3)
    assert r["calibrated_gain_t"] == pytest.approx(0.509, abs=1e-3)
    photon = (r["photon_t"] / r["calibrated_gain_t"] ** 2) / (r["photon_r"] / r["calibrated_gain_r"] ** 2)
    floor = r["floor_t"] / r["floor_r"]
    assert photon == pytest.approx(0.40, abs=0.05)
    assert floor == pytest.approx(0.35, abs=0.05)


def test_jensen_bias_of_the_axis_averaged_booking(harmoni, at30):
    """The old booking averaged the gains before squaring: σ² = ⟨A⟩/(ḡ² N) + ⟨floor⟩. Per axis the
    photon term is ½(A_r/g_r² + A_t/g_t²)/N, larger since 1/g² is convex: the closed form
    ½(A_r/g_r² + A_t/g_t²)/(Ā/ḡ²) written out from the fields against the evaluator's axis mean at
    10⁴ photons (floor removed; 1e-3: the saturation clamp σ²/σ²_max differs per axis). Pinned: 1.14
    at 30″ (600 frames, seed 2016; the gains alone give ½(ḡ²/g_r² + ḡ²/g_t²) = 1.11, the diagnosis's
    axis mean over the 64-frame booking 1.08 ± 7 %)."""
    _, r = at30
    f = dict(zip(physics.WINDOW_RESPONSE_FIELDS, _fields(r), strict=True))
    iso = dict(f)
    for k in ("gain", "moment", "pixel_moment", "floor"):
        iso[f"{k}_r"] = iso[f"{k}_t"] = 0.5 * (f[f"{k}_r"] + f[f"{k}_t"])
    n = np.array([1e4])
    mean_axes, _ = _budget_var(harmoni, _fields(r), n, per_axis=False)
    old, _ = _budget_var(harmoni, tuple(iso[k] for k in physics.WINDOW_RESPONSE_FIELDS), n, per_axis=False)
    floor = 0.5 * (f["floor_r"] + f["floor_t"])
    a_r, a_t = f["moment_r"] / f["gain_r"] ** 2, f["moment_t"] / f["gain_t"] ** 2
    a_iso = iso["moment_r"] / iso["gain_r"] ** 2
    closed = 0.5 * (a_r + a_t) / a_iso
    assert (mean_axes[0] - floor) / (old[0] - floor) == pytest.approx(closed, rel=1e-3)
    g = iso["gain_r"]
    assert 0.5 * (g * g / f["gain_r"] ** 2 + g * g / f["gain_t"] ** 2) == pytest.approx(1.11, abs=0.01)
    assert closed == pytest.approx(1.14, abs=0.02)


def test_physical_system_refuses_star_arrays_without_responses(harmoni):
    """The kernel of a physical-noise system called with the six analytic arrays is refused naming
    the argument and the seventh array expected (it used to book the Gaussian spot's noise); six
    empty arrays (no star) pass."""
    assert physics.noise_model(harmoni) == "physical"
    a = physics.star_arrays(harmoni, [30.0], [0.0], [1e5], {"H": np.array([15.0])})
    assert len(a) == 7 and a[6].shape == (1, 9)
    core = harmoni.prepared().core
    core.evaluate(a, (0.0, 0.0))
    with pytest.raises(ValueError, match=r"stars.*6 arrays.*physical.*window responses"):
        core.evaluate(a[:6], (0.0, 0.0))
    # no star, nothing booked: six empty arrays pass (the coverage's empty chunks)
    empty = tuple(np.zeros(0) for _ in range(6))
    assert len(core.search_fields(empty, np.zeros(1, np.int64), (0.0, 0.0), 0.0, 8, 2)["valid"]) == 0


def test_tomography_vs_modes_uses_one_noise_model(harmoni):
    """Every N of the seed's Fig. 8 study books the analytic noise (stated in the result): its
    1×1 entry is open_loop_error with the analytic system's own slope noise (the same
    photons), to 1e-12; with the physical model for N = 1 only it used to mix two models."""
    out = studies.tomography_vs_modes(harmoni, n_subapertures=(1,), n_modes=(3,), off_axis_arcsec=(30.0,),
                                      pde=1e4)
    assert out["noise_model"] == "analytic"
    analytic = skycov.System.harmoni_ltao(lowfs=dataclasses.replace(harmoni.lowfs, noise_model="analytic"))
    want = skycov.tomography.open_loop_error(analytic, [(30.0, 0.0)], n_subapertures=1, n_modes=3,
                                             photons=1e4).total_mas
    assert out["error_mas"][0, 0, 0] == pytest.approx(want, rel=1e-12)
