"""The Fourier NGS spot (``[spot] model = "fourier"``, issue #11, seed §2.3): the NGS image after
LGS correction computed, not assumed. The residual wavefront PSDs of the system's high-order
LTAO loop (``[ho]``, :func:`skycov.fourier.field_psds`) across the field give, band by band, the
long-exposure image of one sub-aperture of the low-order sensor with the tilt removed (the NGS
loop corrects it; :class:`skycov.psf.LongExposure`), tabulated as (band × off-axis distance →
Strehl, FWHM). The table feeds the path of the ``"table"`` spot
(:func:`skycov.system.physics.table_strehl_fwhm`); nothing falls back to the parametric spot.

The table is one-dimensional in distance, computed along +x (towards the first LGS of the ring).
Off axis the residual of an LTAO loop optimised on axis is dominated by the anisoplanatism
φ(θ) − φ(0), which does not see the LGS ring's orientation: for HARMONI the H-band Strehl towards
an LGS and half-way between two agree to 1e-4 at 15–60″, the FWHM to 1 % (measured with the
Fourier model of issue #11 before the merge, n = 256), so a second azimuth would double the cost
for nothing."""

from __future__ import annotations

import math

import numpy as np

from .. import photometry

#: the table's step in off-axis distance, arcsec: the anisoplanatism of a 34″ LGS ring varies
#: on scales of the ring's radius; 5″ steps interpolate it linearly (13 nodes over 0–60″)
STEP_ARCSEC = 5.0
#: at most this many distances (a 10′ field is tabulated in 25 steps of 25″)
MAX_DISTANCES = 25
#: noise-free frames of the measured window response per distance and band
#: (``noise_model = "physical"``), the first of them: where the floor matters more follow
#: (RESPONSE_FLOOR_REL_SE); cost ≈ 1.0 ms CPU per frame on the HARMONI preset (2.5 ms before the
#: cheaper frames of docs/performance.md, 2026-12-22)
RESPONSE_FRAMES = 64
#: the response's fixed seed (node i of band j uses RESPONSE_SEED + 100 j + i: independent nodes)
RESPONSE_SEED = 2016
#: the response's gain calibration: 0 is the RTC's mean image in its infinite-screen limit, the
#: exact long exposure (core physical_wfs/long_exposure.rs; the noise curves keep their 32 screens
#: unless told): no calibration scatter, the cost of ~100 screens (≈ 0.25 CPU-s per node); with
#: 128 screens the gains scattered by 6.9 % (radial) at 30″ from seed to seed (docs/validation.md
#: "Per-axis physical response")
RESPONSE_CALIBRATION_SCREENS = 0
#: more frames where the floor matters: after the first RESPONSE_FRAMES, frames in chunks of 256
#: until each axis's floor has a standard error ≤ max(RESPONSE_FLOOR_REL_SE × floor,
#: RESPONSE_FLOOR_ABS_SE_MAS2), at most RESPONSE_MAX_FRAMES (core response::FloorTarget; None:
#: the first frames only). The floor's per-frame errors are not correlated with the G − Z tilt
#: (|ρ| ≤ 0.4, of their squares ≤ 0.16: a control variate gains ≤ 3 %), so frames it is. On the
#: HARMONI preset the 13 nodes take 64 (0–15″, floor ≤ 0.04 mas²) to 2048 frames (≈ 11 CPU-s in
#: all since the cheaper frames, 29 before; docs/validation.md, docs/performance.md)
RESPONSE_FLOOR_REL_SE = 0.05
RESPONSE_FLOOR_ABS_SE_MAS2 = 0.01
RESPONSE_MAX_FRAMES = 2048
#: the response images the central RESPONSE_CROP_N² frequencies of the PSD (same dk; on the
#: default 512² grid at 0.0125/m the crop keeps |f| ≤ 1.6/m, the whole DM-corrected band and the
#: first fitting octave); the light of the frequencies dropped is scattered far outside a LO
#: window, which :func:`window_response` books as a Strehl factor; None: the whole grid
RESPONSE_CROP_N = 256


def distances_arcsec(field_radius_arcsec: float) -> np.ndarray:
    """The table's off-axis distances: 0 … the technical field's radius in equal steps of at most
    :data:`STEP_ARCSEC` (fewer, coarser steps beyond 120″: at most :data:`MAX_DISTANCES`)."""
    n = min(MAX_DISTANCES, max(2, math.ceil(field_radius_arcsec / STEP_ARCSEC - 1e-9) + 1))
    return np.linspace(0.0, float(field_radius_arcsec), n)


def _totals(result, count: int) -> list[tuple[np.ndarray, float]]:
    """(total PSD n×n nm²·m², dk) per direction from :func:`skycov.fourier.field_psds` (one
    ``ResidualPsd`` per direction)."""
    items = [(np.asarray(r.total, dtype=float), float(r.dk)) for r in result]
    if len(items) != count:
        raise ValueError(f"invalid spot.model = 'fourier': skycov.fourier.field_psds gave {len(items)} PSDs for "
                         f"{count} directions")
    return items


def _crop(w: np.ndarray, crop_n: int | None) -> tuple[np.ndarray, np.ndarray]:
    """(the central crop_n² frequencies, a copy of ``w`` with them zeroed: what is dropped)."""
    n = w.shape[0]
    if crop_n is None or crop_n >= n:
        return np.ascontiguousarray(w), np.zeros_like(w)
    lo = n // 2 - crop_n // 2
    rest = np.array(w, dtype=float)
    rest[lo:lo + crop_n, lo:lo + crop_n] = 0.0
    return np.ascontiguousarray(w[lo:lo + crop_n, lo:lo + crop_n]), rest


def window_response(system, psd: np.ndarray, dk: float, band: str, *, frames: int = RESPONSE_FRAMES,
                    seed: int = RESPONSE_SEED, crop_n: int | None = RESPONSE_CROP_N,
                    calibration_screens: int = RESPONSE_CALIBRATION_SCREENS,
                    floor_rel_se: float | None = RESPONSE_FLOOR_REL_SE,
                    floor_abs_se_mas2: float = RESPONSE_FLOOR_ABS_SE_MAS2,
                    max_frames: int = RESPONSE_MAX_FRAMES) -> dict:
    """The budget's window response of the system's low-order sensor in ``band`` on one residual
    PSD (``_core.window_response``: the delta-method coefficients of ``frames`` noise-free
    short exposures, core physical_wfs/response.rs), the PSD cropped to ``crop_n``; per axis of the
    image (``_r``: x, ``_t``: y), the radial and tangential axes of a star at (d, 0). The gain is
    calibrated on ``calibration_screens`` screens' mean image (0: its exact limit); after the first
    ``frames``, more frames until each axis's floor has a standard error ≤ max(``floor_rel_se`` ×
    floor, ``floor_abs_se_mas2``), at most ``max_frames`` (``floor_rel_se=None``: ``frames`` only).

    The cropped frequencies (variance σ²_c of phase) scatter their light to angles beyond
    λ·(crop_n/2)·dk (0.5″ in H), far outside the window: the image in the window is the cropped
    one times the coherent fraction f = exp(−σ²_c) (extended Maréchal), so the photons per star
    in the window, the signal and the photon moment scale by f (in_window, gain, moment), the
    pixel moment and the floor not (response.rs mapping: P = B W², B ∝ 1/W²). Measured on the
    HARMONI preset on axis: with the factor the crop to 256² gives W, A, B of the whole 512²
    grid within 0.2 %, without it 5–9 % off (docs/validation.md)."""
    from .. import _core
    from ..units import RAD_TO_MAS

    w = system.lowfs
    kept, dropped = _crop(psd, crop_n)
    lam = photometry.band_wavelength_m(band)
    sigma2 = float(dropped.sum()) * dk * dk * (2 * math.pi / (lam * 1e9)) ** 2  # nm² → rad² of phase
    out = dict(_core.window_response(kept, dk, system.telescope._core, w.n_subapertures, lam,
                                     w.pixel_scale_mas / RAD_TO_MAS, w.window_px, w.centroider, frames, seed,
                                     calibration_screens=calibration_screens, floor_rel_se=floor_rel_se,
                                     floor_abs_se=floor_abs_se_mas2 / RAD_TO_MAS ** 2,
                                     max_frames=max(frames, max_frames)))
    f = math.exp(-sigma2)
    for k in ("in_window", "gain_r", "gain_t", "moment_r", "moment_t"):
        out[k] *= f
    out["cropped_phase_var_rad2"] = sigma2
    return out


def tabulate(system) -> list[dict]:
    """Rows {distance_arcsec, band, strehl, fwhm_mas} of the Fourier NGS spot of ``system``: for
    each sensed band (its pivot wavelength) and each distance of :func:`distances_arcsec`, the
    tilt-removed long exposure of one sub-aperture of the N×N low-order sensor (the whole
    annular pupil for N = 1, not a D × D square); the FWHM is the mean of the x and y cuts. A
    value the PSF cannot give (Strehl outside [0, 1], FWHM not finite and > 0) is an error,
    never replaced. With ``[lowfs] noise_model = "physical"`` each row also holds
    the measured window response (:func:`window_response`, the fields of
    :data:`skycov.system.physics.WINDOW_RESPONSE_FIELDS`); where the sensor's gain calibration
    finds no response to a tilt (the I band beyond ~40″ for HARMONI's 30 mas window) the fields
    are NaN and the row says so under "response": the kernel gives those stars the analytic
    response (documented in docs/system.md, not silent)."""
    from .. import fourier, psf
    from .physics import WINDOW_RESPONSE_FIELDS, noise_model

    ho = system.high_order_loop()
    dist = distances_arcsec(system.field_radius_arcsec)
    directions = [(float(d), 0.0) for d in dist]
    grid = system.psd_grid()
    psds = _totals(fourier.field_psds(ho, system.atmosphere, system.telescope, directions, **grid), len(directions))
    system._on_axis_psd = psds[0]  # distance 0: the science table's PSD (one computation, not two)
    n_sub = system.lowfs.n_subapertures
    physical = noise_model(system) == "physical"
    rows = []
    for j, band in enumerate(system.lowfs.sensed_bands):
        lam = photometry.band_wavelength_m(band)
        for i, ((x, y), (w, dk)) in enumerate(zip(directions, psds, strict=True)):
            e = psf.LongExposure(w, dk, lam, system.telescope, remove_tilt=True,
                                 subaperture=None if n_sub == 1 else n_sub)
            # one core width for the noise model: the mean of the x and y cuts
            s, fw = float(e.strehl), float(e.fwhm_mas)
            if not (0.0 <= s <= 1.0 and math.isfinite(fw) and fw > 0.0):
                raise ValueError(f"invalid spot.model = 'fourier': the PSF at ({x:.3g}″, {y:.3g}″) in {band} has "
                                 f"Strehl {s!r} and FWHM {fw!r} mas (Strehl in [0, 1] and a finite FWHM > 0 "
                                 "needed; check the [ho] grid: ho.psd_n, ho.psd_dk_per_m)")
            row = {"distance_arcsec": float(x), "band": band, "strehl": s, "fwhm_mas": fw}
            if physical:
                try:
                    r = window_response(system, w, dk, band, seed=RESPONSE_SEED + 100 * j + i)
                    row.update({f: float(r[f]) for f in WINDOW_RESPONSE_FIELDS})
                except ValueError as exc:
                    if "centroid gain" not in str(exc):
                        raise
                    # the RTC's calibration finds no tilt response (a speckle halo filling the
                    # window): no measured response exists; the stars there keep the analytic
                    # one (NaN fields, read by the kernel as "analytic"; counted in the row)
                    row.update({f: math.nan for f in WINDOW_RESPONSE_FIELDS})
                    row["response"] = "none: the calibration finds no tilt response"
            rows.append(row)
    return rows
