"""Noise curves of the low-order Shack-Hartmann by physical-optics simulation (issue #12 item 1,
the seed's Fig. 2; Correia et al. 2016 §2.3): the slope-error rms per axis against the photons per
sub-aperture per frame (PDE) for N×N sensors, from random short-exposure residual screens of the
system's high-order loop at the star's distance (Fourier model, global tilt removed: the NGS loop
corrects it), imaged at the sensor's pixel scale, detected (photon, sky + dark background, read
noise, excess noise) and centroided with an RTC-calibrated gain (skycov-core ``physical_wfs``).

The error is (measured − true) slope, the true slope the sub-aperture's Z-tilt; its variance at
very high flux (the noise-free image) is the aliasing floor. Beside it the analytic model the
budget uses (``_core.slope_noise`` with the system's spot, background and aliasing floor).

Conventions: ``lowfs.excess_noise`` is F (docs/system.md "Excess-noise convention"); the simulation
takes the variance multiplier F² of the photon + background terms (TIPTOP's "ExcessNoiseFactor";
2 for an EMCCD at high gain); the
analytic model is called exactly as the budget calls it. Flux = photo-electrons entering one
sub-aperture per frame (before the window's losses); rms = √((σx² + σy²)/2), the "1-axis rms"."""

from __future__ import annotations

import dataclasses
import math
import sys
from collections.abc import Callable, Sequence

import numpy as np

from . import _core, photometry
from ._validate import bad
from .units import RAD_TO_MAS

__all__ = ["DEFAULT_PHOTONS", "DEFAULT_SIZES", "MAX_FRAMES", "analytic_curve", "physical_curve", "residual_psd",
           "sensor_system", "simulate", "simulate_size"]

#: the seed's sensor sizes (N of N×N)
DEFAULT_SIZES = (1, 2, 4, 10, 20)
#: PDE per sub-aperture per frame: 10⁰ … 10⁵, five per decade
DEFAULT_PHOTONS = np.geomspace(1.0, 1e5, 26)
#: the core's bound on the frames of one curve
MAX_FRAMES = 1_000_000


def residual_psd(system, distance_arcsec: float = 0.0, crop_n: int | None = None,
                 position_angle_rad: float = 0.0) -> tuple[np.ndarray, float]:
    """(total residual wavefront PSD n×n nm²·m², dk) of the system's HO loop at the field position
    distance·(cos, sin)(position_angle_rad) arcsec (default (distance, 0): the radial axis is x),
    on the system's Fourier grid (:meth:`skycov.System.psd_grid`). The PSD turns with the star
    (the anisoplanatic residual is elongated along the star's direction). ``crop_n`` keeps the
    central crop_n × crop_n frequencies (same dk, so the screen's box is unchanged and its step
    doubles for half the side): the fitting residual beyond (crop_n/2)·dk is dropped — its light
    goes to angles ≥ λ·crop_n·dk/2 (0.5″ in H for 256 × 0.0125/m), far outside a LO window, so the
    cost is the Strehl it takes from the window (stated approximation; 4× faster screens)."""
    from . import fourier

    d = float(distance_arcsec)
    if not (math.isfinite(d) and 0.0 <= d <= 600.0):
        raise bad("distance_arcsec", distance_arcsec, "an off-axis distance in [0, 600] arcsec")
    a = float(position_angle_rad)
    if not math.isfinite(a):
        raise bad("position_angle_rad", position_angle_rad, "a finite angle in radians")
    p = fourier.field_psds(system.high_order_loop(), system.atmosphere, system.telescope,
                           [(d * math.cos(a), d * math.sin(a))],
                           **system.psd_grid())[0]
    w = np.asarray(p.total, dtype=float)
    if crop_n is not None:
        n = w.shape[0]
        if not (isinstance(crop_n, int | np.integer) and 16 <= crop_n <= n and crop_n % 2 == 0):
            raise bad("crop_n", crop_n, f"an even grid side in 16 … {n} (the system's psd_n)")
        lo = n // 2 - crop_n // 2
        w = w[lo:lo + crop_n, lo:lo + crop_n]
    return np.ascontiguousarray(w), float(p.dk)


def sensor_system(system, n_sub: int, band: str | None = None):
    """The system with an N×N low-order sensor (and the sensing band ``band``)."""
    changes = {"n_subapertures": int(n_sub)}
    if band is not None:
        changes["band"] = band
    return system.with_(lowfs=dataclasses.replace(system.lowfs, **changes))


def _background_per_frame(system, frame_rate_hz: float) -> float:
    n_valid, _ = system.sensor_geometry()
    return system.background_e_per_s(n_valid) / frame_rate_hz


def analytic_curve(system, photons, distance_arcsec: float, frame_rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """(σ² rad² per axis, SNR) of the analytic model at ``photons`` per sub-aperture per frame —
    the budget's call of ``_core.slope_noise`` with the system's spot at the distance."""
    w = system.lowfs
    s, core_fwhm, halo = _spot_system(system).spot_at(distance_arcsec)
    var, snr = _core.slope_noise(w.centroider, w.window_px, w.pixel_scale_mas / RAD_TO_MAS, w.read_noise_e,
                                 w.excess_noise, system.aliasing_variance_rad2(),
                                 np.ascontiguousarray(photons, dtype=float),
                                 _background_per_frame(system, frame_rate_hz), float(s[0]), float(core_fwhm[0]),
                                 float(halo[0]))
    return np.asarray(var), np.asarray(snr)


def _spot_system(system):
    """The system whose spot table gives ``spot_at``: for the physical noise model its copy with
    ``noise_model = "analytic"`` — the Strehl and FWHM rows are the same computation in both
    models' tables (tested), and only the physical one measures the window response at every
    node (≈ 29 CPU-s for HARMONI), which the curves never read (they measure their own)."""
    from .system.physics import noise_model

    if system.spot.model != "fourier" or noise_model(system) != "physical":
        return system
    return system.with_(lowfs=dataclasses.replace(system.lowfs, noise_model="analytic"))


def physical_curve(system, psd: np.ndarray, dk: float, photons, frame_rate_hz: float, *, frames: int | None = None,
                   seed: int | None = None, crop_n: int | None = None,
                   per_axis: bool = False) -> tuple[np.ndarray, np.ndarray, dict]:
    """(σ² rad², the mean of the radial and tangential axes — with ``per_axis`` the 2 × n array of
    the radial and tangential axes —, SNR, response) of the budget's physical
    noise model (``[lowfs] noise_model = "physical"``) at ``photons`` per sub-aperture per frame: the window response of
    the system's sensor measured on ``psd`` (:func:`skycov.system.fourier_spot.window_response`,
    its frames, seed and crop by default) through ``_core.slope_noise``, the budget's evaluator;
    the SNR stays the analytic spot's (the usability criterion) at distance 0."""
    from .system import fourier_spot
    from .system.physics import WINDOW_RESPONSE_FIELDS

    w = system.lowfs
    kw = {"frames": frames if frames is not None else fourier_spot.RESPONSE_FRAMES,
          "seed": seed if seed is not None else fourier_spot.RESPONSE_SEED,
          "crop_n": crop_n}
    r = fourier_spot.window_response(system, psd, dk, w.sensed_bands[0], **kw)
    s, core_fwhm, halo = _spot_system(system).spot_at(0.0)
    out = _core.slope_noise(w.centroider, w.window_px, w.pixel_scale_mas / RAD_TO_MAS, w.read_noise_e,
                            w.excess_noise, system.aliasing_variance_rad2(),
                            np.ascontiguousarray(photons, dtype=float),
                            _background_per_frame(system, frame_rate_hz), float(s[0]), float(core_fwhm[0]),
                            float(halo[0]), window_response=tuple(float(r[f]) for f in WINDOW_RESPONSE_FIELDS),
                            per_axis=per_axis)
    if per_axis:
        return np.array([out[0], out[1]]), np.asarray(out[2]), r
    return np.asarray(out[0]), np.asarray(out[1]), r


def simulate_size(system, psd: np.ndarray, dk: float, *, photons, frames: int, seed: int, frame_rate_hz: float,
                  threshold: float = 0.0, calibration_screens: int | None = None) -> dict:
    """The core's simulated curve for the system's own sensor (``system.lowfs``) on one PSD; the gain
    calibrated on ``calibration_screens`` screens (None: the noise curves' 32; 0: the exact long
    exposure, as the budget's response calibrates)."""
    w = system.lowfs
    if len(w.sensed_bands) != 1:
        raise bad("band", w.band, "one band (the simulation images one wavelength; not the wide band IK)")
    lam = photometry.band_wavelength_m(w.sensed_bands[0])
    return _core.noise_curve(psd, dk, system.telescope._core, w.n_subapertures, lam, w.pixel_scale_mas / RAD_TO_MAS,
                             w.window_px, w.centroider, _background_per_frame(system, frame_rate_hz), w.read_noise_e,
                             w.excess_noise ** 2, np.ascontiguousarray(photons, dtype=float), frames, seed,
                             threshold=threshold, calibration_screens=calibration_screens)


def _progress_bar(done: int, total: int, label: str) -> None:
    width = 30
    k = int(width * done / total)
    sys.stderr.write(f"\r  [{'#' * k}{'.' * (width - k)}] {done}/{total} {label}   ")
    if done == total:
        sys.stderr.write("\n")
    sys.stderr.flush()


def simulate(system, *, band: str = "H", distance_arcsec: float = 0.0, sizes: Sequence[int] = DEFAULT_SIZES,
             photons=None, frames: int = 2000, seed: int = 1, frame_rate_hz: float | None = None,
             threshold: float = 0.0, crop_n: int | None = None,
             progress: bool | Callable[[int, int, str], None] = False) -> list[dict]:
    """Rows {n_sub, photons, sim_rms_mas, sim_rms_se_mas, analytic_rms_mas, snr, floor_rms_mas,
    gain, fill, frames} for each sensor size and flux: simulated (one PSD at the distance, shared
    by the sizes) beside the analytic model. ``frame_rate_hz`` (default: the system's fastest)
    sets the background per frame; ``crop_n`` crops the PSD (:func:`residual_psd`); ``progress``
    True draws a bar on stderr (or give a callable (done, total, label))."""
    band = photometry.band_name(band)
    if band == photometry.WIDE_BAND:
        raise bad("band", band, "one of V, R, I, J, H, K (the simulation images one wavelength)")
    sizes = [int(n) for n in sizes]
    if not sizes or any(n < 1 or n > 256 for n in sizes):
        raise bad("sizes", sizes, "sensor sizes N of N×N in 1 … 256")
    if not (isinstance(frames, int | np.integer) and 2 <= frames <= MAX_FRAMES):
        raise bad("frames", frames, f"a whole number of frames in 2 … {MAX_FRAMES}")
    ph = DEFAULT_PHOTONS if photons is None else np.asarray(photons, dtype=float)
    rate = float(frame_rate_hz if frame_rate_hz is not None else max(system.lowfs.frame_rates_hz))
    if not (math.isfinite(rate) and rate > 0):
        raise bad("frame_rate_hz", frame_rate_hz, "a frame rate > 0 Hz")
    report = _progress_bar if progress is True else (progress or None)
    psd, dk = residual_psd(system, distance_arcsec, crop_n)
    rows = []
    for i, n in enumerate(sizes):
        if report:
            report(i, len(sizes), f"{n}x{n}")
        s = sensor_system(system, n, band)
        c = simulate_size(s, psd, dk, photons=ph, frames=frames, seed=seed, frame_rate_hz=rate, threshold=threshold)
        var_a, snr = analytic_curve(s, ph, distance_arcsec, rate)
        v = 0.5 * (c["var_x"] + c["var_y"])
        se = 0.5 * np.hypot(c["var_se_x"], c["var_se_y"])
        rms = np.sqrt(v)
        floor = math.sqrt(0.5 * sum(c["floor_var"]))
        for k in range(ph.size):
            rows.append({"n_sub": n, "band": band, "distance_arcsec": float(distance_arcsec), "photons": float(ph[k]),
                         "sim_rms_mas": float(rms[k] * RAD_TO_MAS),
                         "sim_rms_se_mas": float(se[k] / (2 * rms[k]) * RAD_TO_MAS) if rms[k] > 0 else 0.0,
                         "analytic_rms_mas": float(math.sqrt(var_a[k]) * RAD_TO_MAS), "snr": float(snr[k]),
                         "floor_rms_mas": floor * RAD_TO_MAS, "gain": float(0.5 * sum(c["gain"])),
                         "fill": float(c["fill"]), "frames": int(c["frames"])})
    if report:
        report(len(sizes), len(sizes), "done")
    return rows

