"""End-to-end Monte Carlo of the tip/tilt loop (issue 12 item 3; core ``end_to_end``), beside the
analytic budget of the same asterism.

    import skycov
    from skycov.simulate import simulate_asterism
    system = skycov.System.harmoni_ltao()
    r = simulate_asterism(system, [(20.0, 0.0, {"H": 15.0})], duration_s=10, seed=1)
    print(r)            # measured jitter per axis ± 2σ, its terms, the budget beside

The loop runs on the budget's own design (frame rate, used stars, reconstructor, controller per
axis); the tilt is measured on frozen-flow von Kármán layer screens, the noise drawn from the
budget's noise model (``sensor="gaussian"``) or the loop closed on simulated images of the
physical-optics sensor (``sensor="pixel"``: short-exposure residual screens of the HO loop at each
star, pixels, photon/background/read/excess noise, the calibrated CoG — skycov.noise_curves'
sensor), the wind shake and vibrations added as time series (docs/validation.md, "End-to-end
Monte Carlo of the tip/tilt loop"). Variances in mas² per axis; each term is a run with only that
input on (same seed: the same screens and draws).
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass

import numpy as np

from . import _core
from .asterism import _check_duplicates, _science, evaluate_asterism, kernel_stars, stars_from
from .units import RAD_TO_ARCSEC

#: inputs of the loop that can be switched on alone (turbulence, noise, wind shake, vibrations)
TERMS = ("turbulence", "noise", "windshake", "vibration")
#: the loop's low-order sensor: the budget's Gaussian noise, or simulated images
SENSORS = ("gaussian", "pixel")
#: the pixel sensor's residual PSDs are cropped to this side (skycov.noise_curves.residual_psd:
#: the fitting residual beyond it falls outside the LO window; 4× faster screens than 512²)
PIXEL_PSD_N = 256
#: the budget's terms each simulated input is compared with
BUDGET_OF = {"turbulence": ("tomography", "temporal"), "noise": ("noise",), "windshake": ("windshake",),
             "vibration": ("vibration",)}


@dataclass(frozen=True)
class Measured:
    """Mean-square residual per axis (mas²) and its batch-means standard error."""

    x: float
    y: float
    se_x: float
    se_y: float

    @property
    def jitter_mas(self) -> float:
        """One-axis rms √((σx² + σy²)/2) (docs/conventions.md)."""
        return math.sqrt(0.5 * (self.x + self.y))


@dataclass(frozen=True)
class SimulationResult:
    #: every input on (None when not run)
    total: Measured | None
    #: each input alone ({term: Measured}); only the terms asked for
    terms: dict
    #: the budget's terms per axis (mas²) {"x": {term: v}, "y": ...} and its total per axis
    budget_x: dict
    budget_y: dict
    budget: object  # the skycov.AsterismResult of evaluate_asterism
    frame_rate_hz: float
    n_frames: int
    #: instants per frame the runs sampled (the turbulence and wind shake, the science residual)
    sub_steps: int
    used: list
    #: science disturbance and reconstruction error φ_sci − R φ_stars (mas², [x, y]) of the
    #: turbulence-only run when there is one (else of the first run)
    open_loop: tuple
    reconstruction: tuple
    #: per-frame noise of the reconstructed tilt R (m − m_true) (mas², [x, y]): σ²_n
    estimate_noise: tuple
    #: the reconstructor's gain G on a tilt common to all stars (wind shake, vibrations):
    #: ((G_xx, G_xy), (G_yx, G_yy)); the budget assumes the identity
    common_gain: tuple

    def budget_total(self, axis: str) -> float:
        return sum((self.budget_x if axis == "x" else self.budget_y).values())

    def __str__(self) -> str:
        lines = [f"{self.frame_rate_hz:g} Hz, {len(self.used)} star(s) used, {self.n_frames} frames "
                 f"({self.sub_steps} instants each)",
                 f"{'':<12}{'MC x ± 2σ':>20}{'budget x':>10}{'MC y ± 2σ':>20}{'budget y':>10}   [mas²]"]

        def row(name, m, bx, by):
            return (f"{name:<12}{m.x:>11.3g} ± {2 * m.se_x:<7.2g}{bx:>10.3g}"
                    f"{m.y:>11.3g} ± {2 * m.se_y:<7.2g}{by:>10.3g}")

        if self.total is not None:
            lines.append(row("total", self.total, self.budget_total("x"), self.budget_total("y")))
        for t, m in self.terms.items():
            keys = BUDGET_OF[t]
            lines.append(row(t, m, sum(self.budget_x[k] for k in keys), sum(self.budget_y[k] for k in keys)))
        b = self.budget
        (gxx, gxy), (gyx, gyy) = self.common_gain
        lines.append(f"common-mode gain of the reconstructor (what the loop sees of the wind shake): "
                     f"[[{gxx:.4f}, {gxy:.2e}], [{gyx:.2e}, {gyy:.4f}]]")
        if self.total is not None:
            loop = math.sqrt(0.5 * (self.budget_total("x") + self.budget_total("y")))
            lines.append(f"jitter: MC {self.total.jitter_mas:.2f} mas, budget {loop:.2f} mas (one axis, the loop's "
                         "terms)")
        tj = 0.5 * (b.terms_x.get("telescope_jitter", 0.0) + b.terms_y.get("telescope_jitter", 0.0))
        if tj > 0:
            lines.append(f"not simulated: the telescope jitter of the residual floor, {tj:.3g} mas² per axis added "
                         f"after the loop (budget with it: {b.jitter_mas:.2f} mas)")
        return "\n".join(lines)


#: one loop per system object (its preparation is the system's own), released with the system
_PREPARED: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _end_to_end(system) -> _core.EndToEnd:
    """The loop on the system's own ``_core.PreparedSystem`` (:meth:`skycov.System.prepared`:
    the budget's design, telescope jitter and pick-off included), so that the simulated loop is
    the budget's."""
    e = _PREPARED.get(system)
    if e is None:
        e = _PREPARED[system] = _core.EndToEnd(system.prepared().core)
    return e


def _pixel_optics(system, x_arcsec, y_arcsec, correlation_s) -> dict:
    """The pixel sensor's keywords of ``_core.EndToEnd.simulate``: the HO residual PSD at each
    star's position (the Fourier spot's PSDs, skycov.noise_curves.residual_psd, cropped to
    :data:`PIXEL_PSD_N`), the sensing band's wavelength and the speckle's correlation time."""
    from . import photometry
    from .noise_curves import residual_psd

    if system.spot.model != "fourier":
        raise ValueError(f"invalid spot.model = {system.spot.model!r} for sensor = 'pixel': the pixel sensor images "
                         "the HO loop's residual screens, which the budget's noise sees only with the Fourier spot "
                         "(spot.model = 'fourier')")
    w = system.lowfs
    if w.n_subapertures != 1:
        raise ValueError(f"invalid lowfs.n_subapertures = {w.n_subapertures} for sensor = 'pixel': the pixel sensor "
                         "of the loop images the whole pupil (1×1)")
    if len(w.sensed_bands) != 1:
        raise ValueError(f"invalid lowfs.band = {w.band!r} for sensor = 'pixel': one band (the images are "
                         "monochromatic; not the wide band IK)")
    c = float(correlation_s)
    if not (math.isfinite(c) and c >= 0.0):
        raise ValueError(f"invalid speckle_correlation_s = {correlation_s!r}: finite and ≥ 0 s (0: white)")
    crop = PIXEL_PSD_N if system.ho.psd_n > PIXEL_PSD_N else None
    psds = []
    for x, y in zip(np.atleast_1d(x_arcsec), np.atleast_1d(y_arcsec), strict=True):
        # at the star's own position: the residual halo is elongated along its direction
        p, dk = residual_psd(system, math.hypot(x, y), crop_n=crop, position_angle_rad=math.atan2(y, x))
        psds.append(p)
    return {"psds": psds, "dk": dk, "wavelength_m": photometry.band_wavelength_m(w.sensed_bands[0]),
            "correlation_s": c}


def _measured(d) -> Measured:
    (x, y), (sx, sy) = d["mean_square"], d["std_error"]
    return Measured(float(x), float(y), float(sx), float(sy))


def simulate_asterism(system, stars, science=(0.0, 0.0), duration_s: float = 10.0, seed: int = 1,
                      terms=TERMS, burn_in_s: float = 0.2, sub_steps: int | None = None, pupil_px: int = 32,
                      n_batches: int = 20, total: bool = True, progress=None, sensor: str = "gaussian",
                      speckle_correlation_s: float = 0.0) -> SimulationResult:
    """Simulate the closed loop of one asterism (``stars`` and ``science`` as in
    :func:`skycov.evaluate_asterism`, arcsec) for ``duration_s`` after a ``burn_in_s`` burn-in:
    the total with every input on (unless ``total=False``), then each of ``terms`` alone (a
    subset of :data:`TERMS`).
    ``sensor``: "gaussian" (the budget's noise model) or "pixel" (simulated images; needs the
    Fourier spot and a 1×1 sensor in one band), its residual screen drawn afresh every frame
    (white speckle) or, with ``speckle_correlation_s`` = τ > 0, evolved as an AR(1) of time
    constant τ (core ``end_to_end::pixel_sensor``); it is acquired during the burn-in (its
    measurement is the true tilt there: from no correction the open-loop tilt lies outside the
    CoG window, so keep ``burn_in_s`` > 0 with it).
    ``sub_steps``: instants per frame (4 … 64) at which the turbulence and wind shake are
    sampled and the science residual is integrated; None: ≈ 12 800 per second, at most 64 (16
    at 800 Hz, 64 from 200 Hz down; fewer leave a bias where a slow disturbance is rejected deeply, core
    ``end_to_end::loop_sim::INSTANTS_PER_SECOND``).
    ``progress(message)`` (e.g. ``print``) is told of every run. Raises ValueError when no star
    is usable (the budget has no loop to close)."""
    bad = [t for t in terms if t not in TERMS]
    if bad:
        raise ValueError(f"invalid terms = {bad[0]!r}: choose from {', '.join(TERMS)}")
    if sensor not in SENSORS:
        raise ValueError(f"invalid sensor = {sensor!r}: choose from {', '.join(SENSORS)}")
    x, y, mags = stars_from(stars)
    # the pixel sensor's inputs (and refusals) before the budget's preparation
    optics = _pixel_optics(system, x, y, speckle_correlation_s) if sensor == "pixel" else {}
    budget = evaluate_asterism(system, stars, science)
    if not budget.valid:
        raise ValueError("invalid stars: no star is usable at any frame rate (the budget has no loop to close)")
    _check_duplicates(x, y, np.arange(x.size))
    arrays = kernel_stars(system, x, y, mags)
    sx, sy = _science(science)
    sci = (sx / RAD_TO_ARCSEC, sy / RAD_TO_ARCSEC)
    e2e = _end_to_end(system)
    runs = ([("total", TERMS)] if total else []) + [(t, (t,)) for t in terms]
    if not runs:
        raise ValueError("invalid terms = (): with total=False at least one term to simulate")
    out = {}
    for i, (name, on) in enumerate(runs):
        if progress is not None:
            progress(f"run {i + 1}/{len(runs)}: {name} ({duration_s:g} s)")
        flags = tuple(t in on for t in TERMS)
        d = e2e.simulate(arrays, sci, float(duration_s), float(burn_in_s), seed, flags, sub_steps=sub_steps,
                         pupil_px=pupil_px, n_batches=n_batches, **optics)
        if d is None:  # the budget found a loop above: the same preparation cannot differ
            raise ValueError("invalid stars: no star is usable at any frame rate")
        out[name] = d
    d = out["total"] if total else out[runs[0][0]]
    bx = {k: float(d[f"budget_{k}"][0]) for k in ("tomography", "noise", "temporal", "windshake", "vibration")}
    by = {k: float(d[f"budget_{k}"][1]) for k in bx}
    return SimulationResult(
        total=_measured(d) if total else None, terms={t: _measured(out[t]) for t in terms}, budget_x=bx,
        budget_y=by, budget=budget,
        frame_rate_hz=float(d["rate_hz"]), n_frames=int(d["n_frames"]), sub_steps=int(d["sub_steps"]),
        used=list(d["used"]),
        open_loop=tuple(out.get("turbulence", d)["open_loop"]),
        reconstruction=tuple(out.get("turbulence", d)["reconstruction"]),
        estimate_noise=tuple(out.get("noise", d)["estimate_noise"]),
        common_gain=(tuple(d["common_gain"][:2]), tuple(d["common_gain"][2:])))
