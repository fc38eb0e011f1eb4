"""Tip/tilt loops and controllers (seed §2.1, §3; formulas and sources in
crates/skycov-core/src/control.rs and docs/controllers.md).

A :class:`Loop` joins a controller, a frame rate and a total loop delay (frames), and either
the plain **discrete** loop (h_ol = z^-d C(z); the textbook closed forms hold) or the
**hybrid** loop with ELT mirror dynamics (``mirrors=EltM4M5()``; WFS integration, DAC hold,
latency (d − 1) frames, M4, M5 and the M5/M4 low-pass split of seed eq. 1).

    from skycov import control
    loop = control.Loop(control.Integrator(gain=0.4), frame_rate_hz=500.0, delay_frames=2)
    loop.noise_propagation(), loop.margins().gain_db

Signals are in any consistent unit (mas for tilt); PSDs one-sided in units²/Hz.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from . import _core


def _f(f_hz) -> np.ndarray:
    f = np.ascontiguousarray(np.ravel(f_hz), dtype=float)
    if not np.all(np.isfinite(f)) or np.any(f < 0):
        raise ValueError("invalid f_hz: frequencies must be finite and ≥ 0 Hz")
    return f


@dataclass(frozen=True)
class Integrator:
    """u_k = (1 − leak) u_{k−1} + gain·e_k."""

    gain: float
    leak: float = 0.0

    def _to_core(self) -> _core.Controller:
        return _core.Controller.integrator(float(self.gain), float(self.leak))


@dataclass(frozen=True)
class DoubleIntegratorLead:
    """g/(1 − z⁻¹)² × lead (1 + a T s)/(1 + T s), T = 1/(2π ν0 √a), Tustin pre-warped at ν0
    (seed eq. 4; maximum phase lead asin((a − 1)/(a + 1)) at ν0)."""

    gain: float
    nu0_hz: float
    a: float

    def _to_core(self) -> _core.Controller:
        return _core.Controller.double_integrator_lead(float(self.gain), float(self.nu0_hz), float(self.a))


def _measurement_var(measurement_var, noise_var, where: str) -> float:
    """The LQG's measurement-noise variance from ``measurement_var`` or the deprecated
    ``noise_var`` keyword (its name before issue #10: it also named the AR innovation)."""
    if noise_var is not None:
        if measurement_var is not None:
            raise TypeError(f"{where}: give measurement_var only (noise_var is its deprecated name)")
        warnings.warn(f"{where}: the keyword noise_var is deprecated, use measurement_var (the sensor-noise "
                      "variance of the LQG's model; innovation_var is the AR driving noise)",
                      DeprecationWarning, stacklevel=3)
        measurement_var = noise_var
    if measurement_var is None:
        raise TypeError(f"{where}: missing measurement_var (the sensor-noise variance of the LQG's model)")
    return float(measurement_var)


@dataclass(frozen=True)
class LQG:
    """Steady-state LQG for an AR disturbance φ_{k+1} = Σ a_i φ_{k+1−i} + v (Var v =
    ``innovation_var``, the AR model's driving noise) and white measurement noise of variance
    ``measurement_var`` (the model's sensor noise: :func:`tune` scales it, so it is a design
    parameter, not the measured noise); Kalman gain from the discrete algebraic Riccati
    equation (seed eqs. 5–6). Build it from a PSD with :meth:`ar1` / :meth:`ar2`."""

    ar_coefs: tuple[float, ...]
    innovation_var: float
    measurement_var: float
    identified_from: str = field(default="given", compare=False)

    @property
    def noise_var(self) -> float:
        """Deprecated name of :attr:`measurement_var`."""
        warnings.warn("LQG.noise_var is deprecated, use LQG.measurement_var", DeprecationWarning, stacklevel=2)
        return self.measurement_var

    @classmethod
    def fit(cls, order: int, f_hz, psd, frame_rate_hz: float, measurement_var: float | None = None, *,
            noise_var: float | None = None) -> LQG:
        """LQG with an AR model of ``order`` (1 or 2) identified (Yule–Walker) from the PSD at
        ``frame_rate_hz``; ``noise_var`` is the deprecated name of ``measurement_var``."""
        measurement_var = _measurement_var(measurement_var, noise_var, "LQG.fit")
        f = _f(f_hz)
        p = np.ascontiguousarray(np.ravel(psd), dtype=float)
        if not (math.isfinite(frame_rate_hz) and frame_rate_hz > 0):
            raise ValueError(f"invalid frame_rate_hz = {frame_rate_hz}: must be > 0")
        coefs, var = _core.ar_fit(f, p, 1.0 / frame_rate_hz, int(order))
        origin = f"AR{order} Yule-Walker at {frame_rate_hz:g} Hz"
        return cls(tuple(coefs), var, measurement_var, identified_from=origin)

    @classmethod
    def ar1(cls, f_hz, psd, frame_rate_hz: float, measurement_var: float | None = None, *,
            noise_var: float | None = None) -> LQG:
        """LQG with an AR1 model identified (Yule–Walker) from the disturbance PSD."""
        return cls.fit(1, f_hz, psd, frame_rate_hz, _measurement_var(measurement_var, noise_var, "LQG.ar1"))

    @classmethod
    def ar2(cls, f_hz, psd, frame_rate_hz: float, measurement_var: float | None = None, *,
            noise_var: float | None = None) -> LQG:
        """LQG with an AR2 model identified (Yule–Walker) from the disturbance PSD."""
        return cls.fit(2, f_hz, psd, frame_rate_hz, _measurement_var(measurement_var, noise_var, "LQG.ar2"))

    def _to_core(self) -> _core.Controller:
        return _core.Controller.lqg([float(c) for c in self.ar_coefs], float(self.innovation_var),
                                    float(self.measurement_var))


@dataclass(frozen=True)
class DoubleStage:
    """ESO double stage (seed Fig. 5): integrator g4/(1 − z⁻¹) drives M4 from the WFS;
    integrator g5/(1 − z⁻¹) drives M5 from M4's position sensor (off-load). Needs
    ``mirrors=EltM4M5()`` (its low-pass split is not used: the off-load loop replaces it)."""

    g4: float = 0.4
    g5: float = 0.01

    @classmethod
    def eso_like(cls) -> DoubleStage:
        """Gains (g4 = 0.175, g5 = 0.093 at 500 Hz, 2 frames, ELT M4/M5) chosen here to
        reproduce the seed's Table 1 margins of ESO's design (16 dB @ 73 Hz, 44.5° @ 13.1 Hz;
        we get 15.2 dB @ 78 Hz, 45.3° @ 9.3 Hz): ESO's own gains are not public."""
        return cls(0.175, 0.093)

    def _to_core(self) -> _core.Controller:
        return _core.Controller.double_stage(float(self.g4), float(self.g5))


@dataclass(frozen=True)
class CascadedHandover:
    """Cascaded handover (seed §3.5, Fig. 9): the instrument's LOWFS signal, filtered by
    ``instrument`` (:class:`Integrator`, :class:`DoubleIntegratorLead` or :class:`LQG`), and the
    telescope's tilt signal, weighted by ``gamma`` ∈ [0, 1], drive M4/M5 together with the
    telescope's integrators g4/(1 − z⁻¹) (M4) and g5/(1 − z⁻¹) (M5, off-loading M4). Variants:

    1. the instrument command goes through the low-pass split (M4 high-pass, M5 low-pass);
       u4 = γ C4 s, u5 = C5 (γ s + p4);
    2. the instrument signal is added in series: s' = [γ + (1 − γ) C] s, u4 = C4 s',
       u5 = C5 (s' + p4);
    3. as 2, with the telescope's real-time computer adding the loop latency (d − 1 frames)
       once more.

    Both signals are the same measured residual (the seed's model; the telescope's off-axis
    sensors would add their own noise and anisoplanatism). The seed's "−γ" is read as its
    sign convention for the telescope signal (docs/controllers.md). Needs ``mirrors=EltM4M5()``.
    Variant 1 has a neutral mode: the instrument's low-pass path and C5 both integrate into M5,
    so their split drifts under noise (``Loop.neutral_modes()``); the residual is unaffected.
    """

    variant: int
    instrument: object
    gamma: float = 0.5
    g4: float = 0.3
    g5: float = 0.03

    def __post_init__(self):
        if self.variant not in (1, 2, 3):
            raise ValueError(f"invalid variant = {self.variant!r}: cascaded handover variants are 1, 2, 3")
        if not isinstance(self.instrument, (Integrator, DoubleIntegratorLead, LQG)):
            raise ValueError(f"invalid instrument = {self.instrument!r}: an Integrator, DoubleIntegratorLead or LQG")

    def _to_core(self) -> _core.Controller:
        return _core.Controller.cascaded(self.variant, self.instrument._to_core(), float(self.gamma), float(self.g4),
                                         float(self.g5))


@dataclass(frozen=True)
class EltM4M5:
    """ELT tip/tilt actuators (seed eqs. 2–3): M4 second order (500 Hz, ξ = 0.35), M5 first
    order (10 Hz); an order-1 low-pass at ``low_pass_hz`` sends the low frequencies to M5 and
    its complement to M4."""

    low_pass_hz: float = 10.0
    m4_hz: float = 500.0
    m4_damping: float = 0.35
    m5_hz: float = 10.0

    def _to_core(self) -> _core.Mirrors:
        return _core.Mirrors(float(self.low_pass_hz), float(self.m4_hz), float(self.m4_damping), float(self.m5_hz))


@dataclass(frozen=True)
class Margins:
    gain_db: float
    gain_hz: float
    phase_deg: float
    phase_hz: float
    modulus: float
    modulus_hz: float

    @classmethod
    def _from_core(cls, m: _core.Margins) -> Margins:
        return cls(m.gain_db, m.gain_hz, m.phase_deg, m.phase_hz, m.modulus, m.modulus_hz)

    def __str__(self) -> str:
        return (f"GM {self.gain_db:.1f} dB @ {self.gain_hz:.1f} Hz, PM {self.phase_deg:.1f} deg @ "
                f"{self.phase_hz:.1f} Hz, modulus margin {self.modulus:.2f}")


class Loop:
    """A closed tip/tilt loop.

    Parameters
    ----------
    controller : Integrator, DoubleIntegratorLead, LQG, DoubleStage or CascadedHandover.
    frame_rate_hz : sampling rate of the sensor and controller.
    delay_frames : total loop delay in frames (WFS integration + read-out/compute + hold);
        an integer ≥ 1 for the discrete loop and for LQG, any value ≥ 1 for the hybrid loop
        (latency = delay_frames − 1 frames, the WFS and DAC holds giving the other frame).
    mirrors : None for the plain discrete loop, or :class:`EltM4M5`.
    latency_s : alternatively, the pure latency in seconds (read-out + compute + DAC), giving
        ``delay_frames = 1 + latency_s · frame_rate_hz``.
    """

    def __init__(self, controller, frame_rate_hz: float = 500.0, delay_frames: float | None = 2.0, mirrors=None,
                 *, latency_s: float | None = None):
        if latency_s is not None:
            # latency given in seconds: WFS integration + DAC hold make the first frame
            if not (math.isfinite(latency_s) and latency_s >= 0):
                raise ValueError(f"invalid latency_s = {latency_s}: a latency ≥ 0 s")
            delay_frames = 1.0 + float(latency_s) * float(frame_rate_hz)
        self.controller = controller
        self.mirrors = mirrors
        self._core = _core.Loop(controller._to_core(), float(frame_rate_hz), float(delay_frames), _mirrors(mirrors))
        self.frame_rate_hz = float(frame_rate_hz)
        self.delay_frames = float(delay_frames)

    @property
    def name(self) -> str:
        return self._core.name

    def open_loop(self, f_hz) -> np.ndarray:
        """h_ol at f (complex)."""
        return self._core.open_loop(_f(f_hz))

    def rtf(self, f_hz) -> np.ndarray:
        """Rejection transfer function 1/(1 + h_ol) (complex) [seed eq. 1]. With M4/M5 it misses
        the exactly sampled loop and the intersample ripple: the budget integrates
        `rejection2` (docs/controllers.md §The disturbances); discrete loop: |rtf|² is it."""
        return self._core.rtf(_f(f_hz))

    def tone_response(self, f_hz) -> tuple[np.ndarray, np.ndarray]:
        """(A_0, ripple): a tone at f gives the continuous correction Σ_m A_m e^{i2π(f + m f_s)t};
        A_0 its component at f (complex; 1 − rtf for the discrete loop) and ripple = Σ_{m≠0}|A_m|²
        the intersample ripple's power (0 for the discrete loop), per unit tone."""
        return self._core.tone_response(_f(f_hz))

    def rejection2(self, f_hz) -> np.ndarray:
        """The disturbance rejection the budget integrates: |1 − A_0|² + ripple (|rtf|² for the
        discrete loop)."""
        a0, ripple = self.tone_response(f_hz)
        return np.abs(1.0 - a0) ** 2 + ripple

    def ntf(self, f_hz) -> np.ndarray:
        """Noise transfer function h_sys/(1 + h_ol), h_sys = h_ol/h_wfs (complex)."""
        return self._core.ntf(_f(f_hz))

    def noise_propagation(self) -> float:
        """Propagated noise variance per unit per-frame measurement-noise variance, in the
        continuous residual the science camera integrates: T ∫ |N_c|² df over all frequencies
        (the images above Nyquist included; 2T ∫_0^{1/2T} |NTF|² dν for the discrete loop).
        Raises ValueError for an unstable loop (docs/controllers.md §Noise propagation)."""
        return self._core.noise_propagation()

    def residual_variance(self, f_hz, psd, advance_frames: float = 0.0) -> float:
        """∫ |RTF|² PSD dν on the PSD's grid (trapezoid). Raises ValueError if unstable.

        ``advance_frames`` = k ≠ 0: the loop's input is the disturbance k frames ahead
        (negative: behind), the loop itself unchanged: ∫ |1 − e^{i2πνkT}(1 − RTF)|² PSD dν, the
        budget's atmosphere term at the loop horizon (docs/system.md §Loop horizon)."""
        return self._core.residual_variance(_f(f_hz), np.ascontiguousarray(np.ravel(psd), dtype=float),
                                            float(advance_frames))

    def lag_frames(self) -> float:
        """Low-frequency lag of the correction, frames: T = 1 − RTF ≈ e^{−i2πν τ} as ν → 0
        (1/g for an integrator of gain g, → 0 for a double integrator). The budget assesses
        the tomography at this horizon (docs/system.md §Loop horizon)."""
        return self._core.lag_frames()

    def horizon_frames(self, f_hz, psd, cap: float = 10.0) -> tuple[float, float]:
        """(τ*, residual): the pure delay τ* ∈ [−cap, cap] frames that best fits the correction
        against ``psd``, argmin ∫ |1 − e^{i2πντ}(1 − RTF)|² PSD dν, and that minimum. The budget
        books the tomography at τ* (docs/system.md §Loop horizon); τ* → :meth:`lag_frames` for
        an integrator-like loop."""
        return self._core.horizon_frames(_f(f_hz), np.ascontiguousarray(np.ravel(psd), dtype=float), float(cap))

    def margins(self) -> Margins:
        """Gain margin (dB @ Hz), phase margin (deg @ Hz) and modulus margin min |1 + h_ol|."""
        return Margins._from_core(self._core.margins())

    def closed_loop_poles(self) -> np.ndarray:
        """Poles of the sampled closed loop (z-plane); for the hybrid loop from the exact
        discretisation of the mirrors with the held, delayed command."""
        return self._core.closed_loop_poles()

    def is_stable(self) -> bool:
        """All closed-loop poles inside the unit circle, except neutral modes (see
        :meth:`neutral_modes`), which leave the residual bounded."""
        return self._core.is_stable()

    def neutral_modes(self) -> int:
        """Closed-loop poles at z = 1 that the residual cannot see (PBH test): two integrators
        driving one actuator with nothing fixing their split (cascaded handover 1). The split
        drifts as a random walk under noise: an actuator-stroke concern, not a residual one."""
        return self._core.neutral_modes()

    def simulate(self, disturbance, noise=None, instants: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """Run the loop on frame-averaged disturbance samples (and measurement noise, default
        zero), starting at rest: returns (residual, command). With ``instants=0`` the residual
        is averaged over each frame (what the sensor sees), one value per frame; with
        ``instants=m`` it is the residual at the m midpoints of each frame, the disturbance
        held over the frame minus the mirrors' continuous correction (frame-major, m values
        per frame): what the science camera integrates (docs/controllers.md).
        """
        d = np.ascontiguousarray(np.ravel(disturbance), dtype=float)
        n = np.zeros_like(d) if noise is None else np.ascontiguousarray(np.ravel(noise), dtype=float)
        return self._core.simulate(d, n, int(instants))

    def noise_variance_at(self, theta) -> np.ndarray:
        """Var c(θT) per unit per-frame noise variance at fractions θ ∈ [0, 1] of the frame
        (stationary): its mean over the frame is ``noise_propagation()``."""
        return self._core.noise_variance_at(np.ascontiguousarray(np.ravel(theta), dtype=float))

    def state_space(self):
        """Controller realisation (A, B, C, D) from measured residual to command."""
        a, b, c, d = self._core.state_space()
        return a, np.array(b), np.array(c), d

    def __repr__(self) -> str:
        m = "discrete" if self.mirrors is None else "ELT M4/M5"
        return f"Loop({self.controller!r}, {self.frame_rate_hz:g} Hz, delay {self.delay_frames:g} frames, {m})"


def _mirrors(mirrors) -> _core.Mirrors | None:
    return None if mirrors is None else mirrors._to_core()


def _from_core(c: _core.Controller, template=None):
    """The dataclass of a core controller; ``template`` (the controller it was tuned from)
    keeps what the core does not carry (an LQG's ``identified_from``)."""
    if c.kind == "integrator":
        return Integrator(c.gain, c.leak)
    if c.kind == "double_integrator_lead":
        return DoubleIntegratorLead(c.gain, c.nu0_hz, c.a)
    if c.kind == "lqg":
        return LQG(tuple(c.ar_coefs), c.innovation_var, c.measurement_var,
                   identified_from=getattr(template, "identified_from", "given"))
    if c.kind == "double_stage":
        return DoubleStage(c.g4, c.g5)
    if c.kind == "cascaded":
        inner = _from_core(c.instrument, getattr(template, "instrument", None))
        return CascadedHandover(c.variant, inner, c.gamma, c.g4, c.g5)
    raise AssertionError(f"unreachable: core controller kind {c.kind!r}")


@dataclass(frozen=True)
class Tuned:
    """A tuned controller with the budget it achieves (variances in signal units²)."""

    controller: object
    loop: Loop
    residual_var: float
    noise_propagation: float
    total_var: float
    margins: Margins


def tune(controller, f_hz, psd, noise_var: float, frame_rate_hz: float = 500.0, delay_frames: float = 2.0,
         mirrors=None, min_gain_margin_db: float = 6.0, min_phase_margin_deg: float = 30.0) -> Tuned:
    """Tune ``controller``'s free parameters (its values are the starting kind/model) to
    minimise ∫|RTF|²·PSD + noise_var·NPC (``noise_var``: the sensor's measurement-noise
    variance per frame, not an LQG's ``measurement_var``, which is tuned) subject to stability,
    GM ≥ ``min_gain_margin_db`` and PM ≥ ``min_phase_margin_deg``: integrator gain; double
    integrator + lead (g, ν0, a); LQG measurement-noise scale; double stage (g4, g5); cascaded
    handover: the instrument controller's parameters with g4 and g5 jointly, at the given γ.
    Raises ValueError when no setting is feasible."""
    t = _core.tune(controller._to_core(), _f(f_hz), np.ascontiguousarray(np.ravel(psd), dtype=float),
                   float(noise_var), float(frame_rate_hz), float(delay_frames), _mirrors(mirrors),
                   float(min_gain_margin_db), float(min_phase_margin_deg))
    c = _from_core(t.controller, controller)
    return Tuned(c, Loop(c, frame_rate_hz, delay_frames, mirrors), t.residual_var, t.noise_propagation, t.total_var,
                 Margins._from_core(t.margins))


class ControllerTable:
    """Prepared tables for the sky-coverage engine: for each candidate frame rate, the tuned
    controller's temporal residual and noise propagation as functions of the per-frame noise
    variance (log grid of ``n_noise`` nodes over ``noise_var_range``), so that a look-up costs
    nanoseconds.

    ``controller`` is an :class:`Integrator` (gain varies) or an :class:`LQG` (its AR order is
    kept; the model is identified from ``psd`` at each frame rate and its noise variance
    varies) — one-parameter families scanned once per rate — or any other controller
    (:class:`DoubleIntegratorLead`, :class:`DoubleStage`, :class:`CascadedHandover`), tuned
    with :func:`tune` at every node (slower to build). Tuning obeys the margins as in
    :func:`tune`. A look-up returns the better of the two neighbouring nodes' controllers at
    the requested noise — an achievable budget, exact at the
    nodes and an upper bound of the direct tuning in between (docs/performance.md states the
    measured difference)."""

    def __init__(self, controller, f_hz, psd, frame_rates_hz, noise_var_range=(1e-4, 1e4), n_noise: int = 64,
                 delay_frames: float = 2.0, mirrors=None, min_gain_margin_db: float = 6.0,
                 min_phase_margin_deg: float = 30.0):
        lo, hi = map(float, noise_var_range)
        self.controller_kind = type(controller).__name__
        self._template = controller
        self.delay_frames = float(delay_frames)
        self.mirrors = mirrors
        self._core = _core.ControllerTable(
            controller._to_core(), _f(f_hz), np.ascontiguousarray(np.ravel(psd), dtype=float),
            [float(r) for r in np.ravel(frame_rates_hz)], self.delay_frames,
            _mirrors(mirrors), float(min_gain_margin_db), float(min_phase_margin_deg),
            lo, hi, int(n_noise))

    @property
    def frame_rates_hz(self) -> np.ndarray:
        return np.array(self._core.frame_rates_hz)

    @property
    def noise_nodes(self) -> np.ndarray:
        return np.array(self._core.noise_nodes)

    def lookup(self, rate_index: int, noise_var: float) -> tuple[float, float, float]:
        """(total, residual, noise propagation) at a frame-rate index and noise variance; NaN if
        no controller meets the margins there."""
        return self._core.lookup(int(rate_index), float(noise_var))

    def lookup_many(self, rate_index, noise_var):
        """Vectorised :meth:`lookup` over arrays (rate indices, noise variances)."""
        r = np.ascontiguousarray(np.ravel(rate_index), dtype=np.int64)
        n = np.ascontiguousarray(np.ravel(noise_var), dtype=float)
        return self._core.lookup_many(r, n)

    def controller(self, rate_index: int, noise_var: float):
        """The controller the table uses at (rate, noise), or None if infeasible."""
        c = self._core.controller(int(rate_index), float(noise_var))
        return None if c is None else _from_core(c, self._template)


def solve_dare(a, b, q, r) -> np.ndarray:
    """Stabilising solution of X = AᵀXA − AᵀXB(R + BᵀXB)⁻¹BᵀXA + Q (Rust, doubling algorithm);
    same convention as scipy.linalg.solve_discrete_are."""
    arrs = [np.ascontiguousarray(np.atleast_2d(x), dtype=float) for x in (a, b, q, r)]
    return _core.solve_dare(*arrs)
