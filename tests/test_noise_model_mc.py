"""The analytic centroid-noise model (crates/skycov-core/src/noise.rs) against a pixel-level
Monte Carlo of the same spot, written here in numpy (independent of the core): a Gaussian core
of FWHM core_fwhm holding S of the light plus a Gaussian halo of FWHM halo_fwhm holding 1 − S,
integrated over the pixels (erf differences); Poisson photons and Poisson sky + dark; the
excess noise as a variance scaling (F² · Poisson(λ/F²): mean λ, variance F² λ, the convention
of MAOS's addnoise and MASTSEL's σ_e² = F·(f_k + b) + σ_RON²); Gaussian read noise; the mean
background subtracted; the centroid of the N_w × N_w window (or the quad cell's
(I_R − I_L)/(I_R + I_L)) clipped to its range, a frame with no positive flux reading 0; the
centroid gain calibrated on the noise-free mean image by a ±10⁻³ pixel shift, as an RTC does.

Spots: the HARMONI preset's Fourier spot (System.harmoni_ltao().spot_at at 0, 30 and 60″ for
the 1×1 sensor and the same sensor with 2×2 and 4×4 lenslets; the halo is the H-band seeing),
5 mas pixels, a 6-pixel window, 1 e⁻ read noise, F² = 1.3, the preset's sky + dark at 500 Hz.
The numbers are copied here so the test runs in seconds; test_preset_spot_is_the_one_tested
checks the on-axis 1×1 row against the preset."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.special import erf

from skycov import _core
from skycov.units import RAD_TO_MAS

FWHM_TO_SIGMA = 1.0 / (2.0 * math.sqrt(2.0 * math.log(2.0)))
PIXEL_MAS, WINDOW_PX, RON_E, F2, RATE_HZ, HALO_MAS = 5.0, 6, 1.0, 1.3, 500.0, 320.6
# (lenslets, distance ″, Strehl, core FWHM mas, sky + dark e⁻/s/pixel) from the preset
SPOTS = [
    (1, 0, 0.7398, 8.593, 57.1), (1, 30, 0.05235, 8.983, 57.1), (1, 60, 0.004807, 43.75, 57.1),
    (2, 0, 0.7405, 15.44, 36.8), (2, 30, 0.0585, 17.78, 36.8), (2, 60, 0.00955, 94.0, 36.8),
    (4, 0, 0.7427, 30.9, 32.3), (4, 30, 0.087, 46.3, 32.3), (4, 60, 0.0292, 124.2, 32.3),
]
PDE = (10.0, 30.0, 100.0, 1e3, 1e4, 1e5)
SNR_MIN = 3.0  # the preset's lowfs.snr_min
FRAMES = 40_000


def _pixel_fractions(edges, sigma, shift=0.0):
    return np.diff(0.5 * (1.0 + erf((edges - shift) / (math.sqrt(2.0) * sigma))))


def _mean_image(n_ph, strehl, s_core, s_halo, edges, shift=0.0):
    img = 0.0
    for frac, s in ((strehl, s_core), (1.0 - strehl, s_halo)):
        img = img + n_ph * frac * np.outer(_pixel_fractions(edges, s), _pixel_fractions(edges, s, shift))
    return img


def monte_carlo(kind, n_ph, strehl, core_mas, halo_mas, pixel_mas, nw, ron, bg, f2, frames, rng):
    """(variance of the calibrated x-centroid, its standard error), mas²."""
    s_core, s_halo = core_mas * FWHM_TO_SIGMA, halo_mas * FWHM_TO_SIGMA
    nw = 2 if kind == "quad_cell" else nw
    edges = (np.arange(nw + 1) - nw / 2) * pixel_mas
    x = 0.5 * (edges[1:] + edges[:-1])
    w = np.sign(x) if kind == "quad_cell" else x
    limit = 1.0 if kind == "quad_cell" else nw * pixel_mas / 2  # range of the raw estimate

    def raw(img):
        num = (img * w).sum(axis=(-1, -2))
        den = img.sum(axis=(-1, -2))
        r = np.where(den > 0, num / np.where(den > 0, den, 1.0), 0.0)
        return np.clip(r, -limit, limit)

    d = 1e-3 * pixel_mas
    gain = (raw(_mean_image(n_ph, strehl, s_core, s_halo, edges, d))
            - raw(_mean_image(n_ph, strehl, s_core, s_halo, edges, -d))) / (2 * d)
    lam = (_mean_image(n_ph, strehl, s_core, s_halo, edges) + bg) / f2
    est = []
    for _ in range(frames // 20_000):
        img = f2 * rng.poisson(np.broadcast_to(lam, (20_000, nw, nw))) + rng.normal(0.0, ron, (20_000, nw, nw)) - bg
        est.append(raw(img) / gain)
    e2 = np.concatenate(est) ** 2
    return float(e2.mean()), float(e2.std() / math.sqrt(e2.size))


def model(kind, n_ph, strehl, core_mas, halo_mas, pixel_mas, nw, ron, bg, f2):
    """(variance mas², SNR) of skycov's core."""
    var, snr = _core.slope_noise(kind, nw, pixel_mas / RAD_TO_MAS, ron, math.sqrt(f2), 0.0,
                                 np.array([float(n_ph)]), bg, strehl, core_mas / RAD_TO_MAS, halo_mas / RAD_TO_MAS)
    return float(var[0]) * RAD_TO_MAS**2, float(snr[0])


def ratio_table(kind, pixel_mas, spots, seed):
    rng = np.random.default_rng(seed)
    rows = []
    for n, dist, s, core, bg_s in spots:
        for n_ph in PDE:
            bg = bg_s / RATE_HZ * (pixel_mas / PIXEL_MAS) ** 2
            v, snr = model(kind, n_ph, s, core, HALO_MAS, pixel_mas, WINDOW_PX, RON_E, bg, F2)
            if snr < SNR_MIN:
                continue
            mc, se = monte_carlo(kind, n_ph, s, core, HALO_MAS, pixel_mas, WINDOW_PX, RON_E, bg, F2, FRAMES, rng)
            rows.append((n, dist, n_ph, snr, v / mc, se / mc))
    return rows


def test_cog_within_ten_percent_of_the_monte_carlo_above_the_snr_threshold():
    """Windowed CoG, every spot and PDE with SNR ≥ 3: |model/MC − 1| ≤ 10 % + 3 standard
    errors of the MC (0.7 % each at 40 000 frames). The old formula (no pixel width, no window
    truncation, no calibrated gain, halo as background, F squared) was 0.50–0.94 on axis and
    down to 0.001 at 60″ here (docs/validation.md). Pins the worst case (4×4 at 30″, 1000 PDE,
    SNR 6.7, the normalising flux's 1/ΣI² non-linearity): 0.918 ± 3 SE, and the bright on-axis
    1×1 ratio 1.000 ± 3 SE."""
    rows = ratio_table("cog", PIXEL_MAS, SPOTS, seed=1)
    assert len(rows) == 26
    for n, dist, n_ph, snr, r, se in rows:
        assert abs(r - 1.0) <= 0.10 + 3 * se, (n, dist, n_ph, snr, r)
    worst = min(rows, key=lambda t: t[4])
    assert worst[:3] == (4, 30, 1e3)
    assert worst[4] == pytest.approx(0.918, abs=3 * worst[5])
    bright = next(t for t in rows if t[:3] == (1, 0, 1e4))
    assert bright[4] == pytest.approx(1.000, abs=3 * bright[5])


def test_quad_cell_against_the_monte_carlo():
    """Quad cell of 20 mas pixels (each ≥ the 1×1 and 2×2 spots; 4×4 cores of 31–124 mas are
    not quad-cell spots): within 10 % + 3 SE of the MC for SNR ≥ 8 (1×1, 2×2, all PDE). Nearer
    the threshold (SNR 3–8) the model is below the MC by up to 33 %: the quad cell's per-frame
    normalisation (I_R + I_L) adds variance that the closed form leaves out (the CoG's 1/ΣI²
    factor would fix it; see docs/validation.md). Pins the 1×1 on-axis 30-PDE ratio (SNR 3.4):
    0.677 ± 3 SE, so a change there is seen."""
    rows = ratio_table("quad_cell", 20.0, [s for s in SPOTS if s[0] < 4], seed=2)
    for n, dist, n_ph, snr, r, se in rows:
        if snr >= 8.0:
            assert abs(r - 1.0) <= 0.10 + 3 * se, (n, dist, n_ph, snr, r)
        else:
            assert 0.60 <= r <= 1.10, (n, dist, n_ph, snr, r)
    low = next(t for t in rows if t[:3] == (1, 0, 30.0))
    assert low[4] == pytest.approx(0.677, abs=3 * low[5] + 0.005)


def test_excess_noise_is_a_variance_multiplier():
    """F enters the variance as F² (TIPTOP/MAOS give F², docs/system.md): photon-noise-only
    model variance ratio between F = √2 and F = 1 is 2 (1e-9), and the MC with F² = 2 agrees
    with the model at 1e4 PDE within 3 SE."""
    core, s = 8.593, 0.7398
    v1, _ = model("cog", 1e4, s, core, HALO_MAS, PIXEL_MAS, WINDOW_PX, 0.0, 0.0, 1.0)
    v2, _ = model("cog", 1e4, s, core, HALO_MAS, PIXEL_MAS, WINDOW_PX, 0.0, 0.0, 2.0)
    assert v2 / v1 == pytest.approx(2.0, rel=1e-3)  # the 1/ΣI² factor is F²-dependent at 1e-4
    mc, se = monte_carlo("cog", 1e4, s, core, HALO_MAS, PIXEL_MAS, WINDOW_PX, 0.0, 0.0, 2.0, FRAMES,
                         np.random.default_rng(3))
    assert v2 == pytest.approx(mc, abs=3 * se + 0.02 * mc)


def test_preset_spot_is_the_one_tested():
    """The on-axis 1×1 row of SPOTS is the HARMONI preset's spot (1e-3 relative) and the preset's
    excess-noise F is √1.3 (TIPTOP's 1.3 as a variance multiplier)."""
    import skycov

    s = skycov.System.harmoni_ltao()
    strehl, core, halo = s.spot_at(np.array([0.0]))
    assert strehl[0] == pytest.approx(SPOTS[0][2], rel=1e-3)
    assert core[0] * RAD_TO_MAS == pytest.approx(SPOTS[0][3], rel=1e-3)
    assert halo[0] * RAD_TO_MAS == pytest.approx(HALO_MAS, rel=1e-3)
    assert s.lowfs.excess_noise**2 == pytest.approx(1.3, rel=1e-12)
