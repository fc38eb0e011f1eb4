"""Tomographic tip/tilt estimation for studies (seed §4.2, Fig. 8): any N×N Shack-Hartmann and
any number of Zernike modes, in slope space, with the exact covariances. The asterism kernel
(:func:`skycov.evaluate_asterism`) uses the same estimator on tip/tilt sensors; this module is
the general path for trade studies.

    from skycov import tomography
    e = tomography.open_loop_error(system, [(30, 0)], n_subapertures=10, n_modes=21, photons=1e3)
    e.tomography_mas2, e.noise_mas2          # per axis (x, y)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import _core
from .covariance import zernike_covariance
from .units import RAD_TO_ARCSEC, RAD_TO_MAS, one_axis_rms, tilt_mas_per_m
from .wfs import slope_matrix


@dataclass(frozen=True)
class OpenLoopError:
    """Open-loop estimation error of the science tip/tilt (seed eq. 14), mas² per axis (x, y)."""

    tomography_mas2: tuple
    noise_mas2: tuple
    reconstructor: np.ndarray

    @property
    def total_mas(self) -> float:
        """One-axis rms √(mean over the axes of tomography + noise)."""
        return one_axis_rms(self.tomography_mas2[0] + self.noise_mas2[0],
                            self.tomography_mas2[1] + self.noise_mas2[1])


def slope_noise_rad2(system, photons, distance_arcsec, n_subapertures: int | None = None,
                     noise_model: str | None = None):
    """Per-slope noise variance (rad²) of one sub-aperture receiving ``photons`` photo-electrons
    per frame, for a star ``distance_arcsec`` off axis, with the system's detector, spot and
    background (at its first candidate frame rate); also the SNR. For another lenslet count
    than the system's, the pixels are rescaled to Nyquist-sample the sub-aperture's
    diffraction (λ/2d) with the same window in pixels. ``noise_model``: None for the system's
    own (its measured window response for its own sensor with ``noise_model = "physical"``: the
    mean of the radial and tangential axes), "analytic" for the Gaussian spot's."""
    w = system.lowfs
    n = w.n_subapertures if n_subapertures is None else int(n_subapertures)
    sub = system.telescope.diameter_m / n
    lam = system.wavelength_m
    strehl, _, halo = system.spot_at([distance_arcsec], _zero_colour_mags(system))
    core = lam / sub
    prep = system.prepared()
    bg = prep.background_e_per_s / w.frame_rates_hz[0]
    pixel = w.pixel_scale_mas / RAD_TO_MAS if n == w.n_subapertures else lam / (2 * sub)
    from .system import physics  # the system package imports this module's users

    # the kernel's noise model: the measured window response for the system's own sensor
    window = None
    if noise_model not in (None, "analytic"):
        raise ValueError(f"invalid noise_model = {noise_model!r}: None (the system's) or 'analytic'")
    if noise_model is None and n == w.n_subapertures and physics.noise_model(system) == "physical":
        row = tuple(float(v) for v in physics.window_response_at(system, [distance_arcsec],
                                                                  _zero_colour_mags(system))[0])
        window = None if any(math.isnan(v) for v in row) else row
    var, snr = _core.slope_noise(w.centroider, int(w.window_px), pixel, w.read_noise_e,
                                 w.excess_noise, prep.aliasing_var, np.atleast_1d(np.asarray(photons, dtype=float)),
                                 bg, float(strehl[0]), core, float(halo[0]), window_response=window)
    return var, snr


def _zero_colour_mags(system):
    return {b: np.zeros(1) for b in system.lowfs.sensed_bands}


def open_loop_error(system, stars_arcsec, science=(0.0, 0.0), *, n_subapertures: int = 1, n_modes: int = 3,
                    photons=None, slope_noise=None, reconstructor: str = "mmse",
                    n_truth_modes: int | None = None, prediction_s: float = 0.0) -> OpenLoopError:
    """Open-loop error of estimating the science tip/tilt from ``stars_arcsec`` [(x, y), …]
    with N×N sub-apertures each, the estimator modelling Noll modes 2 … ``n_modes`` at every
    star (3: tip and tilt). Noise: ``photons`` per sub-aperture per frame per star (scalar or
    one per star, through the system's noise model) or ``slope_noise`` (rad² per slope, per
    star). ``reconstructor``: "mmse" or "glao" (each star's least-squares tip/tilt, averaged).

    The error is evaluated on a turbulence holding Noll modes 2 … ``n_truth_modes`` (default:
    the estimated modes, the convention of the seed's Fig. 8): with more truth modes than
    estimated, the higher modes that produce average slope (coma, …) bias the estimate, and the
    figure shows what modelling them buys. Covariances are those of the uncorrected turbulence
    (as in the seed); the LTAO loop's own correction of those modes is not modelled here.

    ``prediction_s`` = Δt > 0 estimates the science tip/tilt Δt ahead of the measurements
    [seed §4.2, "adjusting the angles over which the correlations are computed"; Correia et al.
    2015]: under frozen flow the science–star covariance of layer l uses the footprint
    displacement h_l (θ_star − θ_sci) + v_l Δt (v_l the layer's wind vector, docs/conventions.md),
    evaluated exactly per layer; Σ_xx and Σ_yy are unchanged. The error is then the error of the
    predicted tilt against the tilt Δt later."""
    if n_modes < 3:
        raise ValueError(f"invalid n_modes = {n_modes}: at least 3 (Noll 2, 3: tip and tilt)")
    nt = int(n_modes if n_truth_modes is None else n_truth_modes)
    if nt < n_modes:
        raise ValueError(f"invalid n_truth_modes = {nt}: at least n_modes ({n_modes})")
    stars = [(float(x), float(y)) for x, y in stars_arcsec]
    k = len(stars)
    if k == 0:
        raise ValueError("invalid stars_arcsec: at least one star")
    truth = list(range(2, nt + 1))
    tel, atm = system.telescope, system.atmosphere
    d = tel.diameter_m
    du = np.ascontiguousarray(slope_matrix(tel, n_subapertures, truth, system.lowfs.fill_threshold))
    if reconstructor not in ("mmse", "glao"):
        raise ValueError(f"invalid reconstructor = {reconstructor!r}: 'mmse' or 'glao'")
    if slope_noise is None:
        if photons is None:
            raise ValueError("invalid noise: give photons (per sub-aperture per frame) or slope_noise (rad²)")
        ph = np.broadcast_to(np.asarray(photons, dtype=float), (k,))
        slope_noise = [float(slope_noise_rad2(system, ph[i], math.hypot(*stars[i]), n_subapertures)[0][0])
                       for i in range(k)]
    sn = np.broadcast_to(np.asarray(slope_noise, dtype=float), (k,))
    sci = (float(science[0]), float(science[1]))
    cxx = zernike_covariance(atm, tel, truth, stars, stars)
    if prediction_s:
        dt = float(prediction_s)
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"invalid prediction_s = {prediction_s}: a delay > 0 s (0: no prediction)")
        # Σ_yx of the science tilt Δt later: per star, the layers' frozen-flow displacements
        blocks = [_core.zernike_covariance_displaced(
            atm._core, tel._core, truth,
            _core.frozen_flow_displacements(atm._core, _rad(star), _rad(sci), dt))[:2] for star in stars]
        cyx = np.hstack(blocks)
    else:
        cyx = zernike_covariance(atm, tel, truth, [sci], stars)[:2]
    cyy = zernike_covariance(atm, tel, [2, 3], [sci], [sci])
    (tomo, noise_t), rec = _core.slope_space_error(
        np.ascontiguousarray(cxx), np.ascontiguousarray(cyx), np.ascontiguousarray(cyy), du, d,
        [_rad(s) for s in stars], _rad(sci), [float(v) for v in sn], int(n_modes) - 1, reconstructor)
    m2 = tilt_mas_per_m(d) ** 2
    return OpenLoopError(tuple(t * m2 for t in tomo), tuple(n * m2 for n in noise_t), rec)


def _rad(direction_arcsec):
    return (direction_arcsec[0] / RAD_TO_ARCSEC, direction_arcsec[1] / RAD_TO_ARCSEC)


__all__ = ["OpenLoopError", "open_loop_error", "slope_noise_rad2"]
