"""The seed's asterism studies (Correia et al. 2016 §4–5), recomputed with skycov's models:

- :func:`jitter_vs_pde` — seed Fig. 10: residual jitter (atmosphere + wind shake) of one or two
  tip/tilt stars versus photo-detection events (PDE) per aperture per frame, at several
  off-axis angles, with LQG-AR2 (the kernel's tables) and the optimised double integrator +
  lead (tuned per noise level);
- :func:`tomography_vs_modes` — seed Fig. 8: open-loop tomographic error versus the number of
  Zernike modes estimated, for N×N sensors;
- :func:`reconstructors_vs_distance` — MMSE versus GLAO average versus virtual DM (seed §4.2);
- :func:`jitter_map` — jitter of one star versus its position in the technical field.

``skycov jitter-map`` runs them, writes the figures and tables, and prints the comparison with
the seed's quoted numbers (docs/validation.md).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from . import _core, control
from .system import System
from .system.physics import star_arrays
from .tomography import open_loop_error, slope_noise_rad2
from .units import RAD_TO_ARCSEC, one_axis_rms, tilt_mas_per_m

PDE_GRID = (10.0, 30.0, 100.0, 300.0, 1e3, 3e3, 1e4, 1e5, 1e6)
ANGLES = (0.0, 15.0, 30.0, 60.0)


def seed_fig10_system(base: System | None = None) -> System:
    """The seed's Fig. 10 set-up: HARMONI with the 35-layer ESO profile at L0 = 50 m, a
    single-aperture (1×1) H-band sensor with photon noise only (no read noise, dark or sky,
    F = 1), a 500 Hz loop with 2 frames of delay on the ELT M4/M5, LQG-AR2."""
    base = base or System.harmoni_ltao()
    w = dataclasses.replace(base.lowfs, n_subapertures=1, read_noise_e=0.0, dark_e_per_s=0.0, excess_noise=1.0,
                            sky_mag_per_arcsec2={b: 99.0 for b in base.lowfs.sky_mag_per_arcsec2},
                            frame_rates_hz=(500.0,), snr_min=0.0)
    loop = dataclasses.replace(base.loop, controller="lqg_ar2")
    return base.with_(atmosphere=base.atmosphere.with_(L0_m=50.0), lowfs=w, loop=loop,
                      field_radius_arcsec=max(base.field_radius_arcsec, 60.0), name="seed_fig10")


def _kernel_arrays(system: System, positions, pde):
    """Kernel star arrays for stars at ``positions`` (arcsec) with ``pde`` photo-electrons per
    sub-aperture per frame at the system's first frame rate."""
    p = np.asarray(positions, dtype=float).reshape(-1, 2)
    prep = system.prepared()
    rate = float(prep.frame_rates_hz[0])
    flux = np.broadcast_to(np.asarray(pde, dtype=float), (p.shape[0],)) * rate * prep.n_valid
    zero = {b: np.zeros(p.shape[0]) for b in system.lowfs.sensed_bands}
    return star_arrays(system, p[:, 0], p[:, 1], flux, zero)


def _tilt_noise(system: System, arrays):
    """Noise of each star's tip/tilt estimate (m², the kernel's model), for kernel star arrays at
    the system's first frame rate, each star with its own photons and spot: the core's
    ``PreparedSystem.tilt_noise_blocks`` (budget/star.rs: the star's radial/tangential slope noise
    rotated by its position angle, R(φ) diag(σ_r², σ_t²) R(φ)ᵀ, through the sensor's tip/tilt
    extraction E (Σ ⊗ I) Eᵀ, budget/sensor.rs): (block-diagonal 2K × 2K matrix, list of the 2 × 2
    blocks)."""
    blocks = np.asarray(system.prepared().core.tilt_noise_blocks(arrays, 0))
    k = blocks.shape[0]
    noise = np.zeros((2 * k, 2 * k))
    for i in range(k):
        noise[2 * i:2 * i + 2, 2 * i:2 * i + 2] = blocks[i]
    return noise, list(blocks)


def _kernel_jitter(system: System, positions, pde, science=(0.0, 0.0)) -> dict:
    b, _ = system.prepared().core.evaluate(_kernel_arrays(system, positions, pde),
                                           (science[0] / RAD_TO_ARCSEC, science[1] / RAD_TO_ARCSEC))
    terms = {k: 0.5 * (float(b[f"{k}_x"][0]) + float(b[f"{k}_y"][0]))
             for k in ("tomography", "noise", "temporal", "windshake", "vibration")}
    return {"jitter_mas": math.sqrt(sum(terms.values())), "valid": bool(b["valid"][0]), **terms}


def _lead_jitter(system: System, positions, pde, science=(0.0, 0.0)) -> float:
    """Jitter with the double integrator + lead tuned for the asterism's noise: open-loop MMSE
    (tomography + per-frame noise σ²_n of the estimate), then per axis the lead tuned on that
    axis's disturbance for σ²_n (residual + NPC·σ²_n)."""
    prep = system.prepared()
    arrays = _kernel_arrays(system, positions, pde)
    p = np.asarray(positions, dtype=float).reshape(-1, 2)
    tel, atm = system.telescope, system.atmosphere
    from .covariance import zernike_covariance

    stars = [tuple(v) for v in p]
    cxx = zernike_covariance(atm, tel, [2, 3], stars, stars)
    cyx = zernike_covariance(atm, tel, [2, 3], [tuple(science)], stars)
    cyy = zernike_covariance(atm, tel, [2, 3], [tuple(science)], [tuple(science)])
    w = system.lowfs
    rate = float(prep.frame_rates_hz[0])
    noise, _ = _tilt_noise(system, arrays)
    (aniso, nz), _ = _core.tomography_terms(cxx, cyx, cyy, noise)
    m2 = tilt_mas_per_m(tel.diameter_m) ** 2
    f = prep.f_hz
    dist = prep.disturbance
    total = 0.0
    for a, axis in enumerate(("x", "y")):
        comps = dist[axis]
        t = control.tune(control.DoubleIntegratorLead(0.05, 25.0, 5.0), f, comps[0] + comps[1] + comps[2],
                         max(nz[a] * m2, 1e-12), rate, w.delay_frames, mirrors=system.loop.mirror_model(),
                         min_gain_margin_db=system.loop.min_gain_margin_db,
                         min_phase_margin_deg=system.loop.min_phase_margin_deg)
        total += aniso[a] * m2 + t.total_var
    return math.sqrt(0.5 * total)


def jitter_vs_pde(system: System | None = None, pde=PDE_GRID, angles=ANGLES, n_stars: int = 1,
                  lead: bool = True) -> dict:
    """Seed Fig. 10 rows: {"pde", "angles", "lqg" [angle][pde] mas, "lead" (or None)}. One
    star at (θ, 0), or two at (±θ, 0) with the same flux each."""
    system = system or seed_fig10_system()
    out_lqg = np.zeros((len(angles), len(pde)))
    out_lead = np.zeros((len(angles), len(pde))) if lead else None
    for i, th in enumerate(angles):
        pos = [(th, 0.0)] if n_stars == 1 else [(th, 0.0), (-th, 0.0)]
        for j, p in enumerate(pde):
            out_lqg[i, j] = _kernel_jitter(system, pos, p)["jitter_mas"]
            if lead:
                out_lead[i, j] = _lead_jitter(system, pos, p)
    return {"pde": np.asarray(pde), "angles": np.asarray(angles), "lqg": out_lqg, "lead": out_lead,
            "n_stars": n_stars}


def tomography_vs_modes(system: System | None = None, n_subapertures=(1, 2, 4, 10, 20),
                        n_modes=(3, 6, 10, 15, 21, 28), off_axis_arcsec=(0.0, 30.0, 60.0), pde: float = 1e4) -> dict:
    """Seed Fig. 8: open-loop error (tomography + noise, mas one-axis) of one star, the pupil's
    ``pde`` photo-electrons per frame shared by the valid sub-apertures, versus the number of
    Zernike modes estimated (Noll 2 … n) for N×N sensors, at each off-axis distance.

    One noise model for every N: the analytic (Gaussian core + halo) spot's, the pixels rescaled
    to Nyquist-sample each sub-aperture (:func:`skycov.tomography.slope_noise_rad2`); the
    physical window response is measured for the system's own sensor only, so using it for its
    N and the analytic model for the others would mix two models in one figure (the result says
    which under "noise_model")."""
    system = system or System.harmoni_ltao()
    from .wfs import valid_subapertures

    err = np.zeros((len(off_axis_arcsec), len(n_subapertures), len(n_modes)))
    for a, th in enumerate(off_axis_arcsec):
        for i, n in enumerate(n_subapertures):
            nv = len(valid_subapertures(system.telescope, n, system.lowfs.fill_threshold))
            for k, nz in enumerate(n_modes):
                sn = float(slope_noise_rad2(system, pde / nv, th, n, noise_model="analytic")[0][0])
                err[a, i, k] = open_loop_error(system, [(th, 0.0)], n_subapertures=n, n_modes=nz,
                                               slope_noise=[sn]).total_mas
    return {"n_subapertures": np.asarray(n_subapertures), "n_modes": np.asarray(n_modes),
            "off_axis_arcsec": np.asarray(off_axis_arcsec), "error_mas": err, "pde": pde,
            "noise_model": "analytic"}


def reconstructors_vs_distance(system: System | None = None, distances=(0.0, 10.0, 20.0, 30.0, 45.0, 60.0),
                               radius_arcsec: float = 40.0, pde: float = 300.0) -> dict:
    """MMSE, GLAO average and virtual DM (open loop, seed §4.2) for three equally bright stars on
    a circle of ``radius_arcsec`` (an equilateral asterism centred on axis), science at
    (d, 0) for each distance d: error (tomography + noise, mas one-axis)."""
    system = system or System.harmoni_ltao()
    prep = system.prepared()
    tel, atm = system.telescope, system.atmosphere
    from .covariance import zernike_covariance

    stars = [(radius_arcsec * math.cos(a), radius_arcsec * math.sin(a)) for a in (0.3, 0.3 + 2.0944, 0.3 + 4.1888)]
    arrays = _kernel_arrays(system, stars, pde)
    noise, blocks = _tilt_noise(system, arrays)
    tilt_noise = [[float(v) for v in blk.ravel()] for blk in blocks]
    cxx = zernike_covariance(atm, tel, [2, 3], stars, stars)
    m2 = tilt_mas_per_m(tel.diameter_m) ** 2
    dirs = [(x / RAD_TO_ARCSEC, y / RAD_TO_ARCSEC) for x, y in stars]
    out = {"mmse": [], "glao": [], "virtual_dm": []}
    for d in distances:
        sci = (float(d), 0.0)
        cyx = zernike_covariance(atm, tel, [2, 3], [sci], stars)
        cyy = zernike_covariance(atm, tel, [2, 3], [sci], [sci])
        (a, n), _ = _core.tomography_terms(cxx, cyx, cyy, noise)
        out["mmse"].append(one_axis_rms((a[0] + n[0]) * m2, (a[1] + n[1]) * m2))
        for kind in ("glao", "virtual_dm"):
            r = _core.tilt_reconstructor(kind, dirs, tilt_noise, (sci[0] / RAD_TO_ARCSEC, 0.0),
                                         0.5 * tel.diameter_m, prep.vdm_range_m)
            (a, n), _ = _core.tomography_terms(cxx, cyx, cyy, noise, None, r)
            out[kind].append(one_axis_rms((a[0] + n[0]) * m2, (a[1] + n[1]) * m2))
    return {"distances": np.asarray(distances), "stars": stars, "pde": pde,
            **{k: np.asarray(v) for k, v in out.items()}}


def jitter_map(system: System | None = None, mag: float = 17.0, band: str | None = None, n: int = 41) -> dict:
    """Closed-loop jitter (mas, one-axis) of a single star of magnitude ``mag`` versus its
    position on an n × n grid over the technical field (NaN outside it), science on axis."""
    system = system or System.harmoni_ltao()
    band = band or system.lowfs.band
    rf = system.field_radius_arcsec
    g = np.linspace(-rf, rf, n)
    xx, yy = np.meshgrid(g, g)
    inside = np.hypot(xx, yy) <= rf
    x, y = xx[inside], yy[inside]
    mags = {b: np.full(x.size, float(mag)) for b in system.lowfs.sensed_bands}
    from .asterism import kernel_stars

    arrays = kernel_stars(system, x, y, mags)
    idx = np.arange(x.size, dtype=np.int64)
    b = system.prepared().core.evaluate_batch(arrays, np.arange(x.size + 1, dtype=np.int64), idx, np.zeros(1),
                                              np.zeros(1))
    keys = ("tomography", "noise", "temporal", "windshake", "vibration")
    out = np.full(xx.shape, np.nan)
    out[inside] = one_axis_rms(sum(b[f"{k}_x"] for k in keys), sum(b[f"{k}_y"] for k in keys))
    return {"x_arcsec": g, "y_arcsec": g, "jitter_mas": out, "mag": mag, "band": band}


__all__ = ["jitter_map", "jitter_vs_pde", "reconstructors_vs_distance", "seed_fig10_system", "tomography_vs_modes"]
