"""The prepared system: a :class:`skycov.System` description turned into the Rust kernel's
inputs and prepared by the core in one call (``_core.PreparedSystem``: covariance table,
controller tables per axis split into [atmosphere, wind shake, vibrations], the sensor's
measurement model, the loop-horizon table from the profile's winds). What stays here is what
the description alone knows: the TOML vocabulary (controller kind, centroider, reconstructor)
mapped to the core's typed classes, and the photometry and PSDs of skycov.system.physics."""

from __future__ import annotations

import math

import numpy as np

from .. import _core, control, psd
from ..units import RAD_TO_ARCSEC, RAD_TO_MAS
from ..wfs import slope_matrix
from . import physics

__all__ = ["Prepared", "PreparedSystem", "check_table", "virtual_dm_layer"]

#: controllers whose tables scan a one-parameter family (cheap at every node); the others are
#: tuned at every node, on a coarser noise grid (≤ 24 nodes)
_FAMILIES = ("lqg_ar2", "lqg_ar1", "integrator")


def virtual_dm_layer(system) -> tuple[float, float]:
    """(altitude above the site, range along the line of sight) of the virtual DM's upper layer,
    m: ``reconstruction.vdm_altitude_m`` or, by default, the turbulence-weighted mean height
    h̄ = (Σ w h^{5/3})^{3/5}; the range is h/cos z [docs/conventions.md: layer ranges h/cos z].
    The default range is the profile's mean range itself (no second division by cos z)."""
    cos_z = math.cos(math.radians(system.atmosphere.zenith_deg))
    altitude = system.reconstruction.vdm_altitude_m
    if altitude is None:
        mean_range = system.atmosphere.mean_range_m
        return mean_range * cos_z, mean_range
    return float(altitude), float(altitude) / cos_z


def check_table(system, axis: str, table) -> None:
    """A controller table a loop can use: some rate with a finite budget at some noise node
    (the core refuses a non-finite feasible node; a table with nothing feasible anywhere would
    report every field invalid, 0 % coverage, instead of an error)."""
    rates = table.frame_rates_hz
    nodes = table.noise_nodes
    r = np.repeat(np.arange(rates.size), nodes.size)
    n = np.tile(nodes, rates.size)
    total = np.asarray(table.lookup_many(r, n)[0], dtype=float)
    if not np.isfinite(total).any():
        lp = system.loop
        raise ValueError(
            f"invalid system: no {lp.controller} loop on axis {axis} meets the margins (gain ≥ "
            f"{lp.min_gain_margin_db:g} dB, phase ≥ {lp.min_phase_margin_deg:g}°) at any of lowfs.frame_rates_hz = "
            f"{[float(v) for v in rates]} with lowfs.delay_frames = {system.lowfs.delay_frames:g}; relax "
            "loop.min_gain_margin_db / loop.min_phase_margin_deg, or shorten the delay")


def _template(system, f, total, rates):
    """The controller a table tunes, from ``loop.controller`` (the LQG's AR model identified on
    the axis's total disturbance at the slowest rate)."""
    kind = system.loop.controller
    # a lead frequency the slowest candidate rate can realise (below its Nyquist); the tuning
    # moves it per node
    lead = control.DoubleIntegratorLead(0.05, min(25.0, 0.2 * min(rates)), 5.0)
    if kind == "integrator":
        return control.Integrator(0.3)
    if kind == "di_lead":
        return lead
    if kind == "double_stage":
        return control.DoubleStage(0.4, 0.01)
    if kind.startswith("cascaded"):
        v = int(kind[-1])
        return control.CascadedHandover(v, lead if v == 1 else control.Integrator(0.3), system.loop.handover_gamma)
    return control.LQG.fit(2 if kind == "lqg_ar2" else 1, f, total, rates[0], 1.0)


def _centroider(lowfs) -> _core.Centroider:
    return _core.Centroider.quad_cell() if lowfs.centroider == "quad_cell" else _core.Centroider.cog(
        int(lowfs.window_px))


def _reconstructor(system, range_m: float) -> _core.Reconstructor:
    kind = system.reconstruction.kind
    if kind == "mmse":
        return _core.Reconstructor.mmse()
    if kind == "glao":
        return _core.Reconstructor.glao()
    return _core.Reconstructor.virtual_dm(float(range_m))


def _table(core_table, template, delay_frames: float, mirrors) -> control.ControllerTable:
    """A skycov.control.ControllerTable around a table the core prepared (no rebuild)."""
    t = control.ControllerTable.__new__(control.ControllerTable)
    t.controller_kind = type(template).__name__
    t._template = template
    t.delay_frames = float(delay_frames)
    t.mirrors = mirrors
    t._core = core_table
    return t


class PreparedSystem:
    """A system prepared for the Rust kernel (built once per system: seconds). ``core`` is the
    ``_core.PreparedSystem``; ``tables`` the controller tables per axis ("x", "y") split into
    [atmosphere, wind shake, vibrations]; ``open_loop`` the uncorrected variance per axis
    (mas², split alike); ``f_hz`` and ``disturbance`` the PSDs the tables were built on
    (:meth:`skycov.System.disturbance`); ``n_valid``, ``background_e_per_s``,
    ``aliasing_var`` the sensor's; ``vdm_altitude_m``/``vdm_range_m`` the virtual DM's layer."""

    def __init__(self, system):
        s = system
        w = s.lowfs
        rates = list(w.frame_rates_hz)
        f = np.geomspace(1e-3, max(rates) / 2, 1500)
        dist = physics.disturbance(s, f)
        mir = s.loop.mirror_model()
        static = psd.turbulence_static_variance(s.atmosphere, s.telescope)
        templates, self.open_loop = {}, []
        for axis in ("x", "y"):
            comps = dist[axis]
            templates[axis] = _template(s, f, comps[0] + comps[1] + comps[2], rates)
            # the numpy trapezoid of psd.rms (its summation order: the reported variance of
            # invalid asterisms stays bit for bit)
            self.open_loop.append([psd.rms(f, comps[0]) ** 2 + static, psd.rms(f, comps[1]) ** 2,
                                   psd.rms(f, comps[2]) ** 2])
        modes = tuple(range(2, s.reconstruction.n_modes + 1))
        d_u = slope_matrix(s.telescope, w.n_subapertures, modes, w.fill_threshold)
        self.n_valid = d_u.shape[0] // 2
        self.background_e_per_s = physics.background_e_per_s(s, self.n_valid)
        self.aliasing_var = physics.aliasing_variance_rad2(s)
        #: the virtual DM's upper layer: altitude above the site and range along the line of sight
        #: (the core's reconstructor places the layer at the range)
        self.vdm_altitude_m, self.vdm_range_m = virtual_dm_layer(s)
        # multi-parameter controllers are tuned at every node: a coarser noise grid (≤ 24)
        n_noise = s.loop.n_noise if s.loop.controller in _FAMILIES else min(s.loop.n_noise, 24)
        lo, hi = map(float, s.loop.noise_var_range_mas2)
        sensor = _core.SensorSpec(_centroider(w), w.pixel_scale_mas / RAD_TO_MAS, w.read_noise_e, w.excess_noise,
                                  self.aliasing_var, np.ascontiguousarray(d_u, dtype=float), self.background_e_per_s,
                                  w.snr_min, w.snr_min_at_rates)
        loop_spec = _core.LoopSpec([float(r) for r in rates], float(w.delay_frames),
                                   None if mir is None else mir._to_core(), float(s.loop.min_gain_margin_db),
                                   float(s.loop.min_phase_margin_deg), lo, hi, int(n_noise))
        # the field's largest star–star separation (the diameter), with a margin
        max_sep_rad = float(2.0 * s.field_radius_arcsec * 1.001) / RAD_TO_ARCSEC
        #: the arguments of the one core call: skycov.simulate prepares its _core.EndToEnd from the
        #: same, so that the simulated loop is the budget's
        self.core_args = (
            s.atmosphere._core, s.telescope._core, list(modes), max_sep_rad, sensor,
            _reconstructor(s, self.vdm_range_m), loop_spec, (templates["x"]._to_core(), templates["y"]._to_core()),
            f, tuple(tuple(np.ascontiguousarray(c, dtype=float) for c in dist[a]) for a in ("x", "y")),
            [list(map(float, r)) for r in self.open_loop])
        self.core_kwargs = {"horizon": True, "predict": bool(s.reconstruction.prediction),
                            "tomography": s.reconstruction.tomography,
                            # the kernel then refuses star arrays without the window responses
                            "noise_model": physics.noise_model(s)}
        self.core = _core.PreparedSystem(*self.core_args, **self.core_kwargs)
        tx, ty = self.core.tables
        self.tables = {"x": _table(tx, templates["x"], w.delay_frames, mir),
                       "y": _table(ty, templates["y"], w.delay_frames, mir)}
        for axis, t in self.tables.items():
            check_table(s, axis, t)
        self.frame_rates_hz = np.array(rates)
        self.f_hz = f
        #: per-axis disturbance components on f_hz (see System.disturbance)
        self.disturbance = dist


#: the old name (skycov.system.schema imports it)
Prepared = PreparedSystem
