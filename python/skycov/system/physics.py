"""The physics of a system description that feeds the kernel: star flux, the NGS spot after LGS
correction (seed §2.3), the sky + dark background, the aliasing floor of the slope noise, the
per-axis disturbance PSDs, and the kernel's per-star arrays. Functions of a
:class:`skycov.System` (the methods of the same names call them). For the high-order loop
(``[ho]``): the integrator's stable gains and the LGS slope noise from photon counts."""

from __future__ import annotations

import math

import numpy as np

from .. import photometry, psd
from .._validate import bad
from ..units import RAD_TO_ARCSEC, RAD_TO_MAS

__all__ = ["aliasing_variance_rad2", "background_e_per_s", "cog_slope_noise_mas", "disturbance", "telescope_jitter",
           "integrator_max_gain", "noise_model", "spot_at", "spot_strehl_fwhm", "star_arrays", "star_flux",
           "table_strehl_fwhm", "window_response_at"]


def spot_strehl_fwhm(spot, distance_arcsec, band: str, wavelength_m: float, core_fwhm_rad: float, rows=None):
    """(Strehl, core FWHM rad) arrays at the distances for one single band. ``rows``: the Fourier
    spot's table (``model="fourier"``), computed by :func:`skycov.system.fourier_spot.tabulate`."""
    d = np.asarray(distance_arcsec, dtype=float)
    if spot.model == "ltao":
        s2 = (spot.onaxis_residual_nm * 1e-9) ** 2 + (d / spot.iso_angle_arcsec) ** (5.0 / 3.0) * (
            500e-9 / (2 * math.pi)) ** 2
        return np.exp(-((2 * math.pi / wavelength_m) ** 2) * s2), np.full_like(d, core_fwhm_rad)
    if spot.model == "fourier":
        if rows is None:
            # never the parametric spot in its place: the table comes from the system's [ho] loop
            raise bad("spot.model", spot.model, "the Fourier spot is tabulated from the system's [ho] loop: "
                      "evaluate it through System.spot_at (or pass System.spot_table())")
        return table_strehl_fwhm(rows, d, band, "spot.model")
    return table_strehl_fwhm(spot.table, d, band, "spot.table")


def table_strehl_fwhm(table, distance_arcsec, band: str, key: str = "spot.table"):
    """(Strehl, core FWHM rad) at the distances from rows {distance_arcsec, band, strehl,
    fwhm_mas}, linear in distance, clamped at the ends (the "table" and "fourier" spots)."""
    d = np.asarray(distance_arcsec, dtype=float)
    rows = sorted((r for r in table if r["band"] == band), key=lambda r: r["distance_arcsec"])
    if not rows:
        raise bad(key, f"band {band}", f"no rows for the sensed band {band}")
    x = np.array([r["distance_arcsec"] for r in rows])
    s = np.interp(d, x, [r["strehl"] for r in rows])
    fw = np.interp(d, x, [r["fwhm_mas"] for r in rows]) / RAD_TO_MAS
    return s, fw


def star_flux(system, mags) -> np.ndarray:
    """Photo-electrons per second over the pupil in the sensing band from ``mags``, a dict
    {band: magnitude array}; raises ValueError naming a missing band or a NaN magnitude."""
    w = system.lowfs
    if w.band == photometry.WIDE_BAND:
        missing = [b for b in photometry.WIDE_BAND_MEMBERS if b not in mags]
        if missing:
            raise ValueError(f"invalid star magnitudes: the wide band IK needs {', '.join(missing)} as well")
        return photometry.photons_per_second({b: mags[b] for b in photometry.WIDE_BAND_MEMBERS}, "IK",
                                             area_m2=system.collecting_area_m2, throughput=w.throughput, qe=w.qe,
                                             airmass=system.airmass, mag_system=w.mag_system)
    if w.band not in mags:
        raise ValueError(f"invalid star magnitudes: the sensor works in {w.band}; give mag_{w.band}")
    return photometry.photons_per_second(mags[w.band], w.band, area_m2=system.collecting_area_m2,
                                         throughput=w.throughput[w.band], qe=w.qe[w.band], airmass=system.airmass,
                                         mag_system=w.mag_system)


def _band_weights(system, d, mags) -> dict:
    """{band: photon rate} of each sensed band for the stars (ones for a single band): the
    weights of the wide band's photon-weighted spot and window response."""
    bands = system.lowfs.sensed_bands
    if len(bands) == 1:
        return {bands[0]: np.ones_like(d)}
    w = system.lowfs
    return {b: photometry.photons_per_second(mags[b], b, area_m2=1.0, throughput=w.throughput[b], qe=w.qe[b],
                                             airmass=system.airmass, mag_system=w.mag_system) * np.ones_like(d)
            for b in bands}


def spot_at(system, distance_arcsec, mags=None):
    """(Strehl, core FWHM rad, halo FWHM rad) arrays at off-axis distances. For the wide
    band the three are photon-weighted over I–K with the star's colours (``mags``)."""
    d = np.atleast_1d(np.asarray(distance_arcsec, dtype=float))
    n = system.lowfs.n_subapertures
    sub = system.subaperture_size_m()
    bands = system.lowfs.sensed_bands
    rows = system.spot_table() if system.spot.model == "fourier" else None
    weights = _band_weights(system, d, mags)
    total = sum(weights.values())
    s_acc = np.zeros_like(d)
    core_acc = np.zeros_like(d)
    halo_acc = np.zeros_like(d)
    for b in bands:
        lam = photometry.band_wavelength_m(b)
        core = lam / sub
        s, c = system.spot.strehl_fwhm(d, b, lam, core, rows)
        halo = system.atmosphere.seeing_arcsec(lam) / RAD_TO_ARCSEC
        # a seeing halo can never be narrower than the sub-aperture's diffraction
        halo = max(halo, core) if n > 1 else halo
        s_acc += weights[b] * s
        core_acc += weights[b] * c
        halo_acc += weights[b] * halo
    return s_acc / total, core_acc / total, halo_acc / total


#: the measured window response's fields per photon of the star (core noise::WindowResponse), the
#: columns of the kernel's seventh star array and of the Fourier spot table's rows: the window's
#: flux, then each field along the star's radial (_r) and tangential (_t) axis (measured at
#: (d, 0); the kernel rotates them by the star's position angle, core budget/star.rs)
WINDOW_RESPONSE_FIELDS = ("in_window", "gain_r", "gain_t", "moment_r", "moment_t", "pixel_moment_r",
                          "pixel_moment_t", "floor_r", "floor_t")


def noise_model(system) -> str:
    """The budget's centroid-noise model, ``[lowfs] noise_model`` resolved: "physical" (the
    window response measured on the Fourier spot's physical-optics images) or "analytic" (the
    Gaussian core + halo; the only choice for spots without a residual PSD: "ltao", "table").
    None resolves to "physical" for the Fourier spot (validated against the photon-drawing
    simulation, docs/validation.md) and to "analytic" for the others."""
    m = system.lowfs.noise_model
    if m is None:
        return "physical" if system.spot.model == "fourier" else "analytic"
    if m == "physical" and system.spot.model != "fourier":
        raise bad("lowfs.noise_model", m, f"'analytic' for spot.model = {system.spot.model!r}: the physical "
                  "response is measured on the images of the Fourier spot's residual PSD (spot.model = 'fourier')")
    return m


def window_response_at(system, distance_arcsec, mags=None) -> np.ndarray:
    """The measured window responses (n × 9, :data:`WINDOW_RESPONSE_FIELDS`) at off-axis
    distances from the Fourier spot table: linear in distance between its nodes (clamped at the
    ends, like the Strehl), photon-weighted over the bands of the wide band (every field is per
    photon of the star, core physical_wfs/response.rs). A star next to a node without a
    response (NaN fields: no tilt response, :func:`skycov.system.fourier_spot.tabulate`) gets
    NaN, which the kernel reads as "the analytic response" for that star."""
    d = np.atleast_1d(np.asarray(distance_arcsec, dtype=float))
    rows = system.spot_table()
    weights = _band_weights(system, d, mags)
    total = sum(weights.values())
    out = np.zeros((d.size, len(WINDOW_RESPONSE_FIELDS)))
    for b, wgt in weights.items():
        rb = sorted((r for r in rows if r["band"] == b), key=lambda r: r["distance_arcsec"])
        if not rb or any(f not in rb[0] for f in WINDOW_RESPONSE_FIELDS):
            raise bad("lowfs.noise_model", "physical", f"the Fourier spot table has no window response in {b}")
        x = np.array([r["distance_arcsec"] for r in rb])
        for j, f in enumerate(WINDOW_RESPONSE_FIELDS):
            out[:, j] += wgt * np.interp(d, x, [r[f] for r in rb])
    return out / np.asarray(total)[:, None]


def background_e_per_s(system, n_valid: int) -> float:
    """Sky + dark photo-electrons per pixel per second."""
    w = system.lowfs
    pix = w.pixel_scale_mas / 1e3
    area = system.collecting_area_m2 / n_valid
    sky = sum(photometry.sky_photons_per_second(w.sky_mag_per_arcsec2[b], b, pixel_area_arcsec2=pix * pix,
                                                 area_m2=area, throughput=w.throughput[b], qe=w.qe[b])
              for b in w.sensed_bands)
    return float(sky) + w.dark_e_per_s


def aliasing_variance_rad2(system) -> float:
    """High-flux floor of the slope noise: per-axis variance (rad²) of a sub-aperture's
    average slope due to the turbulence the LTAO loop leaves uncorrected — spatial
    frequencies outside the DM's square |fx|, |fy| ≤ f_c = 1/(2·pitch) [the fitting-error
    spectrum; Rigaut, Véran & Lai 1998]:
    σ² = ∫∫_{max(|fx|,|fy|) > f_c} (2π fx)² W_OPD(f) sinc²(fx d) sinc²(fy d) d²f,
    W_OPD = (λ0/2π)² W_φ(λ0) the OPD spectrum, sinc(u) = sin(πu)/(πu), d the sub-aperture.
    Log-polar quadrature; where sinc² oscillates faster than the grid (|u| > 8) it is
    replaced by its mean 1/(2π²u²)."""
    d = system.subaperture_size_m()
    fc = 1.0 / (2.0 * system.dm_pitch_m)
    f = np.geomspace(fc, 2000.0 * fc, 1200)
    th = (np.arange(720) + 0.5) * (2 * math.pi / 720)
    fx = f[:, None] * np.cos(th)[None, :]
    fy = f[:, None] * np.sin(th)[None, :]
    outside = np.maximum(np.abs(fx), np.abs(fy)) > fc

    def sinc2(u):
        u = np.abs(u)
        return np.where(u < 8.0, np.sinc(u) ** 2, 1.0 / (2 * math.pi**2 * np.maximum(u, 1e-300) ** 2))

    w_opd = system.atmosphere.phase_psd(f) * (500e-9 / (2 * math.pi)) ** 2
    integrand = (2 * math.pi * fx) ** 2 * w_opd[:, None] * sinc2(fx * d) * sinc2(fy * d) * outside
    ring = integrand.sum(axis=1) * (2 * math.pi / th.size)  # ∫ dθ
    return float(np.trapezoid(ring * f, f))  # ∫ f df

# -- Rust preparation ----------------------------------------------------------------------


def disturbance(system, f_hz):
    """Per-axis disturbance PSDs (mas²/Hz) at ``f_hz``: {"x"/"y": (atmosphere, wind shake,
    vibrations)}."""
    tip, tilt = psd.turbulence_tilt(system.atmosphere, system.telescope, f_hz)
    if system.loop.windshake:
        wx, wy = psd.windshake_elt(f_hz, rms_mas=system.loop.windshake_rms_mas, file=system.loop.windshake_file)
    else:
        wx = wy = np.zeros_like(f_hz)
    vx, vy = np.zeros_like(f_hz), np.zeros_like(f_hz)
    for v in system.loop.vibrations:
        p = psd.vibration(f_hz, v["f0_hz"], v["rms_mas"], v["damping"])
        if v["axis"] in ("x", "both"):
            vx = vx + p
        if v["axis"] in ("y", "both"):
            vy = vy + p
    return {"x": (tip, wx, vx), "y": (tilt, wy, vy)}


def telescope_jitter(system, f_hz):
    """The telescope jitter of the residual floor (docs/system.md "Residual floor"): (residual
    mas² per axis added after the loop, PSD mas²/Hz at ``f_hz`` through the loop or None,
    open-loop mas² per axis), from ``loop.telescope_jitter``. An invalid asterism reports the
    open-loop disturbance of the preparation as before (atmosphere, wind shake, vibrations):
    its jitter's open-loop share is 0 (≈ 1 mas against hundreds)."""
    lp = system.loop
    var = lp.telescope_jitter_var_mas2
    if lp.telescope_jitter == "white":
        return (0.0, 0.0), psd.telescope_jitter_white(f_hz, var, lp.telescope_jitter_band_hz), (0.0, 0.0)
    return (var, var), None, (0.0, 0.0)


def star_arrays(system, x_arcsec, y_arcsec, flux, mags) -> tuple[np.ndarray, ...]:
    """The kernel's per-star arrays (x rad, y rad, e⁻/s over the pupil, Strehl, core FWHM rad,
    halo FWHM rad, and with ``noise_model = "physical"`` the measured window responses n × 9)
    for stars at (x, y) arcsec with ``flux`` e⁻/s and magnitudes ``mags`` (the wide band weights
    its spot and response with them): the one builder used by the coverage, the asterism
    evaluation and the studies."""
    x = np.asarray(x_arcsec, dtype=float)
    y = np.asarray(y_arcsec, dtype=float)
    flux = np.asarray(flux, dtype=float) * np.ones(x.size)
    d = np.hypot(x, y)
    s, c, h = spot_at(system, d, mags)
    cols = [x / RAD_TO_ARCSEC, y / RAD_TO_ARCSEC, flux, s, c, h]
    if noise_model(system) == "physical":
        cols.append(window_response_at(system, d, mags).reshape(x.size, len(WINDOW_RESPONSE_FIELDS)))
    return tuple(np.ascontiguousarray(v, dtype=float) for v in cols)


# -- the high-order loop ([ho]) ------------------------------------------------------------------


def integrator_max_gain(delay_frames: float) -> float:
    """The largest stable gain of an integrator with a pure delay of ``delay_frames`` = d ≥ 1
    frames, h_ol = g z^{−d}/(1 − z^{−1}) (the convention of :class:`skycov.control.Loop`):
    g_max = 2 sin(π/(2(2d − 1))). At the phase crossover −ωd + ω/2 − π/2 = −π, i.e.
    ω = π/(2d − 1), |h_ol| = g/(2 sin(ω/2)) = 1 (Nyquist; d = 1: 2, d = 2: 1, d = 3: 0.618)."""
    return 2.0 * math.sin(math.pi / (2.0 * (2.0 * float(delay_frames) - 1.0)))


def cog_slope_noise_mas(photons: float, spot_fwhm_arcsec: float, pixel_arcsec: float, read_noise_e: float,
                        window_px: int) -> float:
    """One-axis rms of a Shack-Hartmann centre of gravity (mas) for ``photons`` per sub-aperture
    per frame on a Gaussian spot of FWHM θ, read noise σ_r per pixel in an N_w × N_w window of
    pixel p: σ² = (θ/2√(2 ln 2))²/N + σ_r² p² N_w²(N_w² − 1)/(12 N²) [photon term: Rousset 1999,
    in Roddier (ed.) "Adaptive Optics in Astronomy" §5; read-noise term: Σ x_i² σ_r²/N² over the
    window, Thomas et al. 2006 MNRAS 371 323].

    Not the LO model of the core (``_core.slope_noise``, crates/skycov-core/src/noise.rs), on
    purpose for now: this continuous-position form sets the ``[ho]`` preset's LGS noise
    (``HARMONI_LGS_NOISE_MAS`` = 39.8 mas, pinned by the HO tests, the Fourier spot table and
    docs/validation.md). The core's pixel-level model adds Sheppard's p²/12 per photon, which
    for 1.214″ pixels on a 1.2″ spot raises the photon term from 22.8 to 27.7 mas and the total
    to ≈ 42.9 mas; switching the preset to it is a change of the HO budget (docs/validation.md,
    "Centroid noise against a pixel-level Monte Carlo")."""
    sigma_spot = spot_fwhm_arcsec / (2.0 * math.sqrt(2.0 * math.log(2.0)))
    var = sigma_spot**2 / photons + read_noise_e**2 * pixel_arcsec**2 * window_px**2 * (window_px**2 - 1) / (
        12.0 * photons**2)
    return 1e3 * math.sqrt(var)
