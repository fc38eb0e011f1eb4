"""The Fourier NGS spot (``[spot] model = "fourier"``, issue #11): the table of (band × distance →
Strehl, FWHM) computed at preparation from the [ho] loop's residual PSDs (skycov.fourier) and the
tilt-removed long exposure of one LO sub-aperture (skycov.psf), fed to the "table" path.

These tests need skycov.fourier (engineer C) and skycov.psf (engineer D): they fail on a branch
without them and run after the merge — except the no-fallback test, which holds everywhere."""

import dataclasses

import numpy as np
import pytest
from scipy.special import j1, jv

import skycov
from skycov import photometry
from skycov.system import fourier_spot
from skycov.units import RAD_TO_ARCSEC, RAD_TO_MAS


def _system(**lowfs):
    """The HARMONI preset with the Fourier spot (and LO-sensor changes ``lowfs``)."""
    base = skycov.System.harmoni_ltao()
    return skycov.System.harmoni_ltao(spot=skycov.NgsSpot(model="fourier"),
                                      lowfs=dataclasses.replace(base.lowfs, **lowfs))


@pytest.fixture(scope="module")
def fourier_h():
    return _system(band="H")


def _rows(system, band):
    rows = sorted((r for r in system.spot_table() if r["band"] == band), key=lambda r: r["distance_arcsec"])
    return (np.array([r["distance_arcsec"] for r in rows]), np.array([r["strehl"] for r in rows]),
            np.array([r["fwhm_mas"] for r in rows]))


def test_no_fallback_to_the_parametric_spot():
    """The physics function refuses a Fourier spot without its table (an error naming
    spot.model), never putting the parametric spot in its place."""
    s = _system(band="H")
    from skycov.system import physics

    with pytest.raises(ValueError, match=r"^invalid spot\.model = 'fourier': the Fourier spot is tabulated"):
        physics.spot_strehl_fwhm(s.spot, [10.0], "H", 1.65e-6, 1e-8)


def test_table_nodes_and_the_spot_path(fourier_h):
    """The table covers 0 … 60″ in 5″ steps for the sensed band; System.spot_at reads it
    through the "table" path: at a node exactly the node's row (FWHM mas → rad), midway the
    mean of the neighbours (linear), the halo the seeing at the band (unchanged)."""
    d, s, fw = _rows(fourier_h, "H")
    np.testing.assert_allclose(d, np.arange(0.0, 60.1, 5.0), atol=1e-12)
    strehl, core, halo = fourier_h.spot_at([30.0, 32.5], None)
    i = 6
    assert strehl[0] == pytest.approx(s[i], rel=1e-12)
    assert core[0] == pytest.approx(fw[i] / RAD_TO_MAS, rel=1e-12)
    assert strehl[1] == pytest.approx(0.5 * (s[i] + s[i + 1]), rel=1e-12)
    lam = photometry.band_wavelength_m("H")
    assert halo[0] == pytest.approx(fourier_h.atmosphere.seeing_arcsec(lam) / RAD_TO_ARCSEC, rel=1e-12)


def _marechal_strehl(system, band, direction=(0.0, 0.0)):
    """exp(−σ²) with σ² the phase variance at the band of the residual PSD with piston and tilt
    removed by Noll's (1976, JOSA 66 207) filters of a circular pupil of diameter D:
    1 − (2J1(x)/x)² − 16 (J2(x)/x)², x = πD|k|, computed here from the raw PSD."""
    from skycov import fourier

    grid = system.psd_grid()
    r = fourier.residual_psd(system.high_order_loop(), system.atmosphere, system.telescope, direction, **grid)
    n, dk = grid["n"], grid["dk"]
    k = (np.arange(n) - n // 2) * dk
    x = np.pi * system.telescope.diameter_m * np.hypot(k[:, None], k[None, :])
    xs = np.where(x == 0, 1.0, x)
    keep = np.where(x == 0, 0.0, 1.0 - (2 * j1(xs) / xs) ** 2 - 16 * (jv(2, xs) / xs) ** 2)
    lam = photometry.band_wavelength_m(band)
    var = (2 * np.pi / lam) ** 2 * np.sum(np.asarray(r.total) * keep) * dk * dk * 1e-18
    return float(np.exp(-var))


def test_on_axis_k_strehl_is_the_marechal_value_of_the_tilt_removed_residual():
    """1×1 LO sensor in K on axis: the table's Strehl (the long-exposure OTF of skycov.psf) against
    the extended Maréchal approximation exp(−σ²) of the piston/tilt-removed residual computed here
    by Noll's filters. For a residual whose structure function saturates within the pupil the
    long-exposure Strehl is exp(−σ²) up to the pupil-edge terms; the filters are those of the
    unobstructed disc. Tolerance 0.01 in Strehl (measured before the merge: 0.4909 against
    0.4907)."""
    s = _system(band="K")
    _, strehl, _ = _rows(s, "K")
    assert strehl[0] == pytest.approx(_marechal_strehl(s, "K"), abs=0.01)


def test_the_spot_degrades_off_axis(fourier_h):
    """An LTAO loop optimised on axis: the H-band Strehl falls with the distance and the spot
    never gets narrower (the anisoplanatism φ(θ) − φ(0) grows with θ; tolerance 1 % for the
    FWHM's sampling), and at the field's edge the Strehl is below half the on-axis one (60″ is
    several isoplanatic angles in H — θ0 ∝ λ^{6/5}, a few arcsec at 500 nm, ≈ 10″ in H — so the
    anisoplanatism there exceeds the on-axis residual)."""
    d, s, fw = _rows(fourier_h, "H")
    assert np.all(np.diff(s) <= 0.0)
    assert np.all(np.diff(fw) >= -0.01 * fw[:-1])
    assert s[-1] < 0.5 * s[0]


def test_subaperture_spot_of_a_10x10_sensor():
    """10×10 LO sensor (d = 3.9 m) in K on axis: one sub-aperture's spot is near its diffraction
    limit, FWHM between 0.85 λ/d (a square aperture's sinc² is 0.886 λ/d across the axes) and
    1.3 λ/d; a smaller aperture sees less of the residual, so its Strehl is at least the full
    pupil's (tolerance 0.01)."""
    s10 = _system(band="K", n_subapertures=10)
    s1 = _system(band="K")
    lam = photometry.band_wavelength_m("K")
    lam_over_d = lam / (39.0 / 10) * RAD_TO_MAS
    _, strehl10, fw10 = _rows(s10, "K")
    _, strehl1, _ = _rows(s1, "K")
    assert 0.85 * lam_over_d <= fw10[0] <= 1.3 * lam_over_d
    assert strehl10[0] >= strehl1[0] - 0.01


def test_wide_band_tabulates_every_member_band():
    """The IK wide band tabulates I, J, H and K (photon-weighted by spot_at); the Strehl grows
    with the wavelength at every distance (σ² ∝ λ⁻² for one wavefront). The spot's PSDs and
    Strehl do not depend on the centroid-noise model: the analytic one spares the test the
    physical window response in four bands (≈ 60 CPU-s with its floor target)."""
    s = _system(band="IK", noise_model="analytic")
    bands = {r["band"] for r in s.spot_table()}
    assert bands == {"I", "J", "H", "K"}
    strehl = np.array([_rows(s, b)[1] for b in ("I", "J", "H", "K")])
    assert np.all(np.diff(strehl, axis=0) >= -1e-9)


def test_preparation_builds_the_table_once():
    """The table is built with the preparation's first need and kept (identical object)."""
    s = _system(band="H")
    t = s.spot_table()
    assert s.spot_table() is t
    assert len(t) == fourier_spot.distances_arcsec(60.0).size
