"""Disturbance PSDs: Parseval against the covariance core, the ELT wind shake, vibrations."""

import math

import numpy as np
import pytest

import skycov
from skycov import psd


def _integrate_loglog(f, p):
    return float(np.trapezoid(p * f, np.log(f)))


@pytest.mark.parametrize("L0", [25.0, 50.0])
def test_turbulence_tilt_parseval(L0, elt):
    """∫ S_tip dν = ∫ S_tilt dν = Z-tilt variance of the covariance core (ESO median), to 1e-5
    (log grid 1e-7…1e4 Hz: the cross-wind PSD is flat below v/L0, so a grid starting at 1e-4 Hz
    would miss 1e-3 of the variance; measured agreement 1e-9 and 1e-6)."""
    atm = skycov.Atmosphere.eso_median(L0_m=L0)
    f = np.geomspace(1e-7, 1e4, 2200)
    tip, tilt = psd.turbulence_tilt(atm, elt, f)
    var = atm.ztilt_rms_mas(elt) ** 2
    assert _integrate_loglog(f, tip) == pytest.approx(var, rel=1e-5)
    assert _integrate_loglog(f, tilt) == pytest.approx(var, rel=1e-5)


def test_single_layer_axes_along_and_across_the_wind(elt):
    """Wind along x with finite L0: the along-wind (tip) PSD falls as ν² at low frequency, the
    cross-wind (tilt) one is flat; at high frequency both fall as ν^{-17/3} (Conan et al. 1995)."""
    atm = skycov.Atmosphere([5000.0], [1.0], [10.0], [0.0], r0_m=0.15, L0_m=25.0)
    f = np.array([1e-4, 2e-4, 200.0, 400.0])
    tip, tilt = psd.turbulence_tilt(atm, elt, f)
    assert tip[1] / tip[0] == pytest.approx(4.0, rel=1e-2)
    assert tilt[1] / tilt[0] == pytest.approx(1.0, rel=1e-2)
    for p in (tip, tilt):
        slope = math.log(p[3] / p[2]) / math.log(2.0)
        assert slope == pytest.approx(-17 / 3, abs=0.15)


def test_static_layers_are_reported_apart(elt):
    atm = skycov.Atmosphere([0.0, 8000.0], [0.5, 0.5], [0.0, 20.0], [0.0, 0.0], r0_m=0.15, L0_m=25.0)
    f = np.geomspace(1e-7, 1e4, 2200)
    tip, _ = psd.turbulence_tilt(atm, elt, f)
    static = psd.turbulence_static_variance(atm, elt)
    total = atm.ztilt_rms_mas(elt) ** 2
    assert static == pytest.approx(0.5 * total, rel=1e-9)
    assert _integrate_loglog(f, tip) + static == pytest.approx(total, rel=1e-3)


def test_windshake_elt_rms_and_scaling():
    """Bundled ELT wind shake: tilt 173.3 mas and tip 7.3 mas rms over 0.25–250 Hz (file
    header, D = 38.5 m); scaling to 270 mas on the larger axis."""
    f = np.linspace(0.25, 250.0, 999 * 4 + 1)
    x, y = psd.windshake_elt(f)
    assert psd.rms(f, y) == pytest.approx(173.3, rel=2e-3)
    assert psd.rms(f, x) == pytest.approx(7.3, rel=1e-2)
    x2, y2 = psd.windshake_elt(f, rms_mas=270.0)
    assert psd.rms(f, y2) == pytest.approx(270.0, rel=2e-3)
    assert psd.rms(f, x2) / psd.rms(f, x) == pytest.approx(270.0 / psd.rms(f, y), rel=1e-3)
    assert np.all(psd.windshake_elt([0.1, 300.0])[1] == 0)
    with pytest.raises(ValueError, match="axis"):
        psd.windshake_elt(f, rms_mas=1.0, axis="z")


def test_user_psd_file(tmp_path):
    p = tmp_path / "ws.csv"
    p.write_text("# my PSD\nfreq_Hz,x_mas2_per_Hz,y_mas2_per_Hz\n1,2,3\n2,1,1\n4,0.5,0.25\n")
    f, x, y = psd.load_psd(p)
    np.testing.assert_array_equal(f, [1, 2, 4])
    np.testing.assert_array_equal(y, [3, 1, 0.25])
    bad = tmp_path / "bad.csv"
    bad.write_text("freq_Hz,x,y\n1,2,3\n2,1,1\n")
    with pytest.raises(ValueError, match="_mas2_per_Hz"):
        psd.load_psd(bad)
    nonmono = tmp_path / "nm.csv"
    nonmono.write_text("freq_Hz,x_mas2_per_Hz,y_mas2_per_Hz\n1,2,3\n1,1,1\n")
    with pytest.raises(ValueError, match="increase"):
        psd.load_psd(nonmono)


@pytest.mark.parametrize("f0, rms, xi", [(13.0, 2.0, 0.05), (47.0, 0.5, 0.01)])
def test_vibration_peak_integrates_to_its_rms(f0, rms, xi):
    """∫_0^∞ PSD = rms² (closed form π/(8ξν0³) of the resonance integral), 1e-3 on a fine grid."""
    f = np.concatenate([np.linspace(1e-3, 2 * f0, 400_001), np.geomspace(2 * f0, 1e5, 20001)[1:]])
    p = psd.vibration(f, f0, rms, xi)
    assert math.sqrt(np.trapezoid(p, f)) == pytest.approx(rms, rel=1e-3)
    assert f[np.argmax(p)] == pytest.approx(f0 * math.sqrt(1 - 2 * xi**2), rel=1e-3)


def test_timeseries_reproduces_its_psd():
    """Spectral synthesis: variance = ∫_0^{fs/2} PSD (2 % for 2^17 samples of a smooth
    spectrum); a Welch periodogram (63 averages, ~13 % scatter per bin) follows the PSD: its
    ratio to the PSD averages to 1 within 3 % over 5–100 Hz and within 10 % in blocks of 32 bins;
    the same seed gives the same series."""
    from scipy.signal import welch

    fs = 500.0
    f = np.linspace(0.0, fs / 2, 5001)
    p = psd.vibration(np.maximum(f, 1e-6), 20.0, 3.0, 0.1) + 0.01
    x = psd.timeseries(f, p, fs, 2**17, seed=5, frame_average=False)
    assert np.var(x) == pytest.approx(np.trapezoid(p, f), rel=0.02)
    fw, pw = welch(x, fs=fs, nperseg=4096)
    band = (fw > 5) & (fw < 100)
    ratio = pw[band] / np.interp(fw[band], f, p)
    assert ratio.mean() == pytest.approx(1.0, abs=0.03)
    blocks = ratio[: ratio.size // 32 * 32].reshape(-1, 32).mean(axis=1)
    np.testing.assert_allclose(blocks, 1.0, atol=0.1)
    np.testing.assert_array_equal(x, psd.timeseries(f, p, fs, 2**17, seed=5, frame_average=False))
    with pytest.raises(ValueError, match="power of two"):
        psd.timeseries(f, p, fs, 1000)
