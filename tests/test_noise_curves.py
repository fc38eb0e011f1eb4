"""Simulated LO noise curves (issue #12 item 1, seed Fig. 2) through the binding, on the HARMONI
preset's own residual PSD: the n_ph^(−1/2) law, the low-flux saturation against the clamped-Cauchy
closed form, the excess-noise convention, determinism, and bad input named. The closed forms of the
centroid (photon term with p²/12, read-noise Σx², quad-cell gain, Poisson, Parseval and the
structure function of the screens) are tested in crates/skycov-core/src/physical_wfs/tests.rs."""

import dataclasses
import math

import numpy as np
import pytest

from skycov import _core, noise_curves
from skycov.system import System
from skycov.units import RAD_TO_MAS

H = 1.65e-6  # the H band's pivot wavelength is not needed to 1e-3 here: the checks are relative


@pytest.fixture(scope="module")
def harmoni():
    # the preset's PSD cropped to 256² (4× cheaper screens; the physics checked is the centroid's)
    s = System.harmoni_ltao()
    psd, dk = noise_curves.residual_psd(s, 0.0, crop_n=256)
    return s, psd, dk


def _curve(harmoni, photons, *, ron=0.0, bg=0.0, f2=1.0, frames=400, seed=3, n_sub=1):
    s, psd, dk = harmoni
    w = s.lowfs
    return _core.noise_curve(psd, dk, s.telescope._core, n_sub, H, w.pixel_scale_mas / RAD_TO_MAS, w.window_px, "cog",
                             bg, ron, f2, np.asarray(photons, dtype=float), frames, seed)


def test_photon_noise_slope_is_minus_half(harmoni):
    # photon noise only, full pupil, 5 mas pixels, the preset's 4×4 window: the std of (measured − true) with
    # the noise-free floor removed falls as n_ph^(−1/2) between 10² and 10⁴ PDE — least-squares slope
    # of log σ over 5 fluxes, −0.5 within 0.04 (400 frames: ~7 % per variance, 3.5 % per σ)
    ph = np.geomspace(1e2, 1e4, 5)
    c = _curve(harmoni, ph)
    v = 0.5 * (c["var_x"] + c["var_y"]) - 0.5 * sum(c["floor_var"])
    slope = np.polyfit(np.log(ph), 0.5 * np.log(v), 1)[0]
    assert abs(slope + 0.5) < 0.04, slope
    # N = 1 with the global tilt removed over the same pupil: no true tilt left
    assert max(c["true_tilt_var"]) < 1e-28
    # the gain of the 20 mas window on the H-band ELT spot is below 1 (the window truncates the halo)
    assert 0.5 < c["gain"][0] < 1.0


def test_low_flux_saturation_is_a_clamped_cauchy(harmoni):
    # no photons, read noise only: the CoG is a ratio of independent centred Gaussians, a Cauchy
    # law of scale c = p√((N_w² − 1)/12) clamped to ±L = N_w p/2 (the window): variance
    # (2c/π)(L − c atan(L/c)) + L²(1 − (2/π) atan(L/c)), divided by the calibrated gain²;
    # within 4 standard errors of 800 frames
    s, _, _ = harmoni
    p = s.lowfs.pixel_scale_mas / RAD_TO_MAS
    nw = s.lowfs.window_px
    c = _curve(harmoni, [0.0], ron=1.0, frames=800)
    L, cc = 0.5 * nw * p, p * math.sqrt((nw * nw - 1) / 12.0)
    at = math.atan(L / cc)
    truth = 2 * cc / math.pi * (L - cc * at) + L * L * (1 - 2 / math.pi * at)
    for a, g in zip("xy", c["gain"], strict=True):
        v, se = c[f"var_{a}"][0] * g * g, c[f"var_se_{a}"][0] * g * g
        assert abs(v - truth) < 4 * se, (a, v, se, truth)
    # pinned: 1.877 px² for the preset's 4×4 pixels (the analytic model's uniform limit is L²/3 =
    # 1.333 px²); it was 4.271 px² (uniform 3 px²) for the 6×6 window before the preset's switch to
    # TIPTOP's 4 px (2026-12-22): the same closed form at N_w = 6
    assert nw == 4
    assert truth / p**2 == pytest.approx(1.877, abs=2e-3)  # LO window 6 → 4 px (2026-12-22): was 4.271


def test_excess_noise_is_a_variance_multiplier(harmoni):
    # F² = 2 (EMCCD at high gain, the stated convention) doubles the photon-noise variance at
    # 10³ PDE: the ratio of (var − floor) is 2 within 4 combined standard errors (same screens)
    ph = [1e3]
    a, b = _curve(harmoni, ph, frames=400), _curve(harmoni, ph, f2=2.0, frames=400)
    fa = 0.5 * sum(a["floor_var"])
    va, vb = 0.5 * (a["var_x"][0] + a["var_y"][0]) - fa, 0.5 * (b["var_x"][0] + b["var_y"][0]) - fa
    se = math.hypot(2 * 0.5 * math.hypot(a["var_se_x"][0], a["var_se_y"][0]), 0.5 * math.hypot(b["var_se_x"][0],
                                                                                                  b["var_se_y"][0]))
    assert abs(vb - 2 * va) < 4 * se, (va, vb, se)


def test_deterministic_with_a_seed(harmoni):
    a = _curve(harmoni, [10.0, 1e3], frames=20, seed=5)
    b = _curve(harmoni, [10.0, 1e3], frames=20, seed=5)
    c = _curve(harmoni, [10.0, 1e3], frames=20, seed=6)
    assert np.array_equal(a["var_x"], b["var_x"]) and a["floor_var"] == b["floor_var"]
    assert not np.array_equal(a["var_x"], c["var_x"])


def test_simulate_rows_and_the_analytic_curve(harmoni):
    # the public function: one row per (size, flux), the simulated rms falling with flux towards
    # its floor, the analytic model beside it finite and > 0, the 2×2 sub-aperture partly
    # obstructed (fill < 1)
    s, _, _ = harmoni
    rows = noise_curves.simulate(s, sizes=(1, 2), photons=[10.0, 1e2, 1e3, 1e4], frames=60, seed=2, crop_n=256)
    assert len(rows) == 8
    one = [r for r in rows if r["n_sub"] == 1]
    rms = [r["sim_rms_mas"] for r in one]
    assert all(a > b for a, b in zip(rms, rms[1:], strict=False)), rms
    assert all(r["analytic_rms_mas"] > 0 and math.isfinite(r["analytic_rms_mas"]) for r in rows)
    assert one[-1]["sim_rms_mas"] >= one[-1]["floor_rms_mas"] * 0.99
    assert [r for r in rows if r["n_sub"] == 2][0]["fill"] < 1.0


def test_pixel_sensor_measures_a_known_tilt(harmoni):
    # the single-frame sensor: a 0.2-pixel tilt at 10⁵ photons is measured unbiased (mean of 60
    # frames within 4 SE + 3 % of the tilt: the gain is calibrated at ±0.1 λ/d, and the truncated
    # window's CoG is not linear — a 1-pixel tilt reads 7.5 % high, measured)
    s, psd, dk = harmoni
    w = s.lowfs
    p = w.pixel_scale_mas / RAD_TO_MAS
    sensor = _core.PixelSensor(psd, dk, s.telescope._core, 1, H, p, w.window_px, "cog", 0.0, 1.0, 1.0, 4)
    t = 0.2 * p
    x = np.array([sensor.measure(t, 0.0, 1e5)[0] for _ in range(60)])
    assert abs(x.mean() - t) < 4 * x.std() / math.sqrt(x.size) + 0.03 * t, (x.mean(), t)


@pytest.mark.parametrize(("kw", "name"), [({"frames": 1}, "frames"), ({"sizes": (0,)}, "sizes"),
                                          ({"band": "IK"}, "band"), ({"distance_arcsec": -1.0}, "distance")])
def test_bad_input_is_named(harmoni, kw, name):
    s, _, _ = harmoni
    with pytest.raises(ValueError, match=name):
        noise_curves.simulate(s, **kw)


def test_core_bad_input_is_named(harmoni):
    with pytest.raises(ValueError, match="excess_variance"):
        _curve(harmoni, [1.0], f2=0.5)
    with pytest.raises(ValueError, match="photons"):
        _curve(harmoni, [-1.0])
    with pytest.raises(ValueError, match="centroider"):
        s, psd, dk = harmoni
        _core.noise_curve(psd, dk, s.telescope._core, 1, H, 1e-8, 6, "peak", 0.0, 0.0, 1.0, np.ones(1), 4, 1)


def test_residual_psd_turns_with_the_star():
    """The HO residual PSD at (0, 30″) is the one at (30″, 0) turned by 90° (the array's
    transpose: f_x ↔ f_y), not the same array: the anisoplanatic residual is elongated along the
    star's direction, so a star's position angle must reach its images (skycov.simulate's pixel
    sensor). Tolerance 2 % of the peak: the preset's six LGS sit every 60°, a ring that a 90° turn
    does not map onto itself (0.41 % measured at n = 256); the untransposed arrays differ by the
    order of the peak (0.99 measured)."""
    s = System.harmoni_ltao()
    s = s.with_(ho=dataclasses.replace(s.ho, psd_n=256))
    a, _ = noise_curves.residual_psd(s, 30.0)
    b, _ = noise_curves.residual_psd(s, 30.0, position_angle_rad=math.pi / 2)
    peak = a.max()
    assert np.abs(b - a.T).max() / peak < 0.02
    assert np.abs(b - a).max() / peak > 0.5
    with pytest.raises(ValueError, match="position_angle_rad"):
        noise_curves.residual_psd(s, 30.0, position_angle_rad=math.nan)


def test_the_analytic_curve_reads_the_physical_systems_own_spot(harmoni_preset):
    """The analytic curve of a physical-noise system takes its spot (Strehl, FWHM) from the
    analytic-model copy's spot table, which skips the window response's frames (≈ 29 CPU-s for
    HARMONI) the curve never reads. Checked against the physical table itself: the curve equals
    `_core.slope_noise` called with the physical system's own `spot_at` at 0, 20 and 45″, to the
    bit (the two tables' Strehl and FWHM rows are one computation; any difference in them would
    show here)."""
    sys_ = harmoni_preset
    w = sys_.lowfs
    ph = np.geomspace(1.0, 1e5, 11)
    rate = max(w.frame_rates_hz)
    bg = sys_.background_e_per_s(sys_.sensor_geometry()[0]) / rate
    for d in (0.0, 20.0, 45.0):
        s, core, halo = sys_.spot_at(d)  # the physical table (the session fixture's own)
        want = _core.slope_noise(w.centroider, w.window_px, w.pixel_scale_mas / RAD_TO_MAS, w.read_noise_e,
                                 w.excess_noise, sys_.aliasing_variance_rad2(), ph, bg, float(s[0]),
                                 float(core[0]), float(halo[0]))
        var, snr = noise_curves.analytic_curve(sys_, ph, d, rate)
        assert np.array_equal(var, np.asarray(want[0])) and np.array_equal(snr, np.asarray(want[1]))
