"""The jitter table (skycov.jitter_table): its rows against evaluate_asterism for the same stars,
its Strehl/EE loss against psf.LongExposure with the jitter directly, the physics of the trends."""

import math

import numpy as np
import pytest

import skycov
from skycov import fourier, photometry, psf
from skycov import jitter_table as jt

MAGS = (12.0, 15.0, 17.0, 18.5)
DIST = (0.0, 20.0, 45.0)


@pytest.fixture(scope="module")
def system(harmoni_preset):
    return harmoni_preset  # System.harmoni_ltao(), prepared once for the session


@pytest.fixture(scope="module")
def rows(system):
    return jt.condition_rows(system, MAGS, DIST, ("H", "K"), 20.0)


def _row(rows, n, m, d):
    (r,) = [r for r in rows if r["n_stars"] == n and r["mag_H"] == m and r["distance_arcsec"] == d]
    return r


def _star(m, x):
    col = skycov.starfield.StarCountModel(90.0).colours(np.array([m]), np.array([0.5]))
    return (x, 0.0, {"H": m, "J": m + float(col["J-H"][0]), "K": m - float(col["H-K"][0])})


def test_one_star_rows_equal_evaluate_asterism(system, rows):
    # the table is the batch kernel; evaluate_asterism is the one-asterism path of the same
    # kernel: the same star gives the same jitter per axis to 1e-12 (relative)
    for m in MAGS:
        for d in DIST:
            ref = skycov.evaluate_asterism(system, [_star(m, d)])
            r = _row(rows, 1, m, d)
            assert r["valid"] == ref.valid
            if ref.valid:
                assert r["jitter_mas"] == pytest.approx(ref.jitter_mas, rel=1e-12)
                assert r["jitter_x_mas"] == pytest.approx(ref.jitter_x_mas, rel=1e-12)
                assert r["jitter_y_mas"] == pytest.approx(ref.jitter_y_mas, rel=1e-12)
                assert r["frame_rate_hz"] == ref.frame_rate_hz


def test_two_star_rows_are_the_symmetric_pair(system, rows):
    # geometry: two stars of equal magnitude at (+d, 0) and (−d, 0); no 2-star row at d = 0
    assert not [r for r in rows if r["n_stars"] == 2 and r["distance_arcsec"] == 0.0]
    ref = skycov.evaluate_asterism(system, [_star(15.0, 45.0), _star(15.0, -45.0)])
    assert _row(rows, 2, 15.0, 45.0)["jitter_mas"] == pytest.approx(ref.jitter_mas, rel=1e-12)


def test_strehl_and_ee_loss_against_long_exposure(system, rows):
    # The science loss is the on-axis long exposure of the [ho] residual with the row's jitter
    # ellipse: psf.LongExposure(..., jitter_mas=(σx, σy)) directly, Strehl and 20 mas ensquared
    # energy to 1e-9 (relative: jitter_grid and the direct OTF are the same products in another order)
    p = fourier.residual_psd(system.high_order_loop(), system.atmosphere, system.telescope, (0.0, 0.0),
                             **system.psd_grid())
    for band in ("H", "K"):
        lam = photometry.band_wavelength_m(band)
        e0 = psf.LongExposure(p.total, p.dk, lam, system.telescope)
        for m, d in ((12.0, 0.0), (17.0, 20.0), (15.0, 45.0)):
            r = _row(rows, 1, m, d)
            e = psf.LongExposure(p.total, p.dk, lam, system.telescope,
                                 jitter_mas=(r["jitter_x_mas"], r["jitter_y_mas"]))
            assert r[f"strehl_{band}"] == pytest.approx(e.strehl, rel=1e-9)
            assert r[f"ee_{band}"] == pytest.approx(e.encircled_energy(20.0, shape="square"), rel=1e-9)
            assert r[f"strehl_loss_{band}"] == pytest.approx(1 - e.strehl / e0.strehl, rel=1e-9, abs=1e-12)


def test_trends(rows):
    # Physics: at a fixed distance the jitter does not fall with a fainter star (less flux, more
    # noise: the search may only change rate); at a fixed magnitude a single star farther off axis
    # has more tilt anisoplanatism (and a worse spot): non-decreasing. The Strehl loss grows with
    # the jitter, and the K loss is below the H loss (λ larger: the jitter is a smaller part of λ/D).
    for d in DIST:
        j = [_row(rows, 1, m, d)["jitter_mas"] for m in MAGS]
        j = [x for x in j if np.isfinite(x)]
        assert all(b >= a for a, b in zip(j, j[1:], strict=False))
    for m in MAGS:
        j = [_row(rows, 1, m, d)["jitter_mas"] for d in DIST]
        j = [x for x in j if np.isfinite(x)]
        assert all(b >= a for a, b in zip(j, j[1:], strict=False))
    r = _row(rows, 1, 17.0, 20.0)
    assert 0.0 < r["strehl_loss_K"] < r["strehl_loss_H"] < 1.0


def test_pinned_rows(rows):
    # Regression pins from this run (HARMONI preset with the residual floor of issue #13, the
    # centroid noise of the physical-optics window response (the default noise model since
    # 3545ab6), median profile, zenith): the bright on-axis star and a 17th-magnitude star at
    # 20'', ±1 % (relative: model numerics only). The bright star sits on the floor: its
    # telescope-jitter term is TIPTOP's 2.53 mas FWHM per axis, (2.53/(2√(2 ln 2)))² mas².
    # Re-pinned 2026-12-22 for the physical noise: bright 1.0792 → 1.0880 mas, 17 @ 20'' 1.4916 →
    # 1.8606 mas. Check of the move: with noise_model = "analytic" the same rows give 1.0795 and
    # 1.5065 (the old pins, the latter +1.0 % from the common-mode prior of 6c958ab that moved it
    # without a re-pin); the physical run's terms at 17 @ 20'' (300 Hz both ways) are noise 1.469
    # mas² (analytic 0.556: the physical images' window response gives 2.6× the Gaussian model's),
    # wind shake 0.564 (0.315: the noisier loop has less bandwidth), tomography 0.258 (0.241),
    # and their sum with the 1.154 mas² floor is 1.8606² mas².
    # Re-pinned 2026-12-22 for the budget's disturbance rejection made the continuous residual's
    # (|1 − A_0|² + the intersample ripple, docs/controllers.md "The disturbances"): bright 1.0880
    # → 1.0894 mas (within the ±1 %, not re-pinned), 17 @ 20'' 1.8606 → 1.8953 mas. Why: M4's
    # staircase between commands leaves a wind-shake residual the m = 0 rejection did not book, so
    # the shake term rises and the search moves the star from 300 to 400 Hz (terms now: noise 1.378,
    # wind shake 0.778, tomography 0.257, temporal 0.025 mas², + the floor = 1.8953² mas²); the
    # end-to-end Monte Carlo's LQG y-shake rows, 1.8–2× the old budget, agree with the new one
    # within 1σ (docs/validation.md).
    # Re-pinned 2026-12-22 for the preset's LO window 6 → 4 px (TIPTOP HarmoniLTAO_3.ini's
    # WindowRadiusWCoG = 2, docs/system.md): bright 1.0894 → 1.0800 mas, 17 @ 20'' 1.8953 → 1.5060
    # mas. Check of the move: the same rows with lowfs.window_px = 6 give 1.089448 and 1.895296
    # (the old pins exactly); at 4 px the 17 @ 20'' terms are noise 0.556 mas² (1.378 at 6 px: the
    # 20 mas window admits less of the speckle halo and 16 pixels of read noise and sky instead of
    # 36), wind shake 0.317 (0.778: the search moves it from 400 to 500 Hz), tomography 0.238,
    # temporal 0.003, and with the 1.154 mas² floor they sum to 1.5060² mas²; the bright star's
    # noise 0.0186 → 0.0033 mas² and shake 0.014 → 0.0087 leave it on the floor, √1.1663 = 1.0800.
    r = _row(rows, 1, 12.0, 0.0)
    assert r["var_telescope_jitter"] == pytest.approx((2.53 / (2 * math.sqrt(2 * math.log(2)))) ** 2, rel=1e-9)
    assert _row(rows, 1, 12.0, 0.0)["jitter_mas"] == pytest.approx(PINNED_BRIGHT, rel=0.01)
    assert _row(rows, 1, 17.0, 20.0)["jitter_mas"] == pytest.approx(PINNED_17_20, rel=0.01)


PINNED_BRIGHT = 1.079973  # LO window 6 → 4 px (2026-12-22): was 1.087956
PINNED_17_20 = 1.505969  # LO window 6 → 4 px (2026-12-22): was 1.895296


def test_bad_inputs(system):
    with pytest.raises(ValueError, match=r"invalid distances\[0\] = 70.0: must be ≤ 60.0 arcsec"):
        jt.build(system, distances=(70.0,))
    with pytest.raises(ValueError, match=r"invalid bands\[0\] = 'Z': one of J, H, K"):
        jt.build(system, bands=("Z",))
    with pytest.raises(ValueError, match=r"invalid profiles = 'eso-q9'"):
        jt.build(system, profiles=("eso-q9",))
    with pytest.raises(ValueError, match=r"invalid zeniths\[0\] = 95.0"):
        jt.build(system, zeniths=(95.0,))
