"""The Rust kernel's preparation of a system (built once per system: seconds): the covariance
table, the controller tables per axis split into [atmosphere, wind shake, vibrations], the
sensor geometry and noise model, and the virtual-DM layer, handed to ``_core.PreparedSystem``."""

from __future__ import annotations

import math

import numpy as np

from .. import _core, control, psd
from ..covariance import CovarianceTable
from ..units import RAD_TO_MAS
from ..wfs import slope_matrix
from . import physics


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


class Prepared:
    """Covariance table, controller tables (tip, tilt) split into [atmosphere, wind shake,
    vibrations], sensor geometry and noise model, handed to the Rust kernel."""

    @staticmethod
    def _wind(s) -> list[tuple[float, float]]:
        """Wind vector (vx, vy) per profile layer, m/s, towards where the layer moves."""
        a = s.atmosphere
        d = np.radians(a.wind_dir_deg)
        return [(float(v * math.cos(t)), float(v * math.sin(t))) for v, t in zip(a.wind_speed_mps, d, strict=True)]

    def __init__(self, system):
        s = system
        w = s.lowfs
        rates = list(w.frame_rates_hz)
        f = np.geomspace(1e-3, max(rates) / 2, 1500)
        dist = physics.disturbance(s, f)
        mir = s.loop.mirror_model()
        self.tables = {}
        self.open_loop = []
        for axis in ("x", "y"):
            comps = dist[axis]
            total = comps[0] + comps[1] + comps[2]
            # a lead frequency the slowest candidate rate can realise (below its Nyquist);
            # the tuning moves it per node
            lead = control.DoubleIntegratorLead(0.05, min(25.0, 0.2 * min(rates)), 5.0)
            if s.loop.controller == "integrator":
                tpl = control.Integrator(0.3)
            elif s.loop.controller == "di_lead":
                tpl = lead
            elif s.loop.controller == "double_stage":
                tpl = control.DoubleStage(0.4, 0.01)
            elif s.loop.controller.startswith("cascaded"):
                v = int(s.loop.controller[-1])
                inst = lead if v == 1 else control.Integrator(0.3)
                tpl = control.CascadedHandover(v, inst, s.loop.handover_gamma)
            else:
                order = 2 if s.loop.controller == "lqg_ar2" else 1
                tpl = control.LQG.fit(order, f, total, rates[0], 1.0)
            # multi-parameter controllers are tuned at every node: a coarser noise grid (≤ 24)
            n_noise = s.loop.n_noise if s.loop.controller in ("lqg_ar2", "lqg_ar1", "integrator") else \
                min(s.loop.n_noise, 24)
            t = control.ControllerTable(tpl, f, total, rates, noise_var_range=s.loop.noise_var_range_mas2,
                                        n_noise=n_noise, delay_frames=w.delay_frames, mirrors=mir,
                                        min_gain_margin_db=s.loop.min_gain_margin_db,
                                        min_phase_margin_deg=s.loop.min_phase_margin_deg)
            # component 0, the frozen-flow atmosphere, is booked at each node's loop horizon
            # (wind shake and vibrations are not frozen flow)
            t._core = t._core.with_components(f, [np.ascontiguousarray(c) for c in comps], w.delay_frames,
                                              None if mir is None else mir._to_core(), 0)
            check_table(s, axis, t)
            self.tables[axis] = t
            static = psd.turbulence_static_variance(s.atmosphere, s.telescope)
            self.open_loop.append([psd.rms(f, comps[0]) ** 2 + static, psd.rms(f, comps[1]) ** 2,
                                   psd.rms(f, comps[2]) ** 2])
        modes = tuple(range(2, s.reconstruction.n_modes + 1))
        self.covariance = CovarianceTable(s.atmosphere, s.telescope, modes,
                                          max_separation_arcsec=2.0 * s.field_radius_arcsec * 1.001)
        d_u = slope_matrix(s.telescope, w.n_subapertures, modes, w.fill_threshold)
        self.n_valid = d_u.shape[0] // 2
        self.background_e_per_s = physics.background_e_per_s(s, self.n_valid)
        self.aliasing_var = physics.aliasing_variance_rad2(s)
        #: the virtual DM's upper layer: altitude above the site and range along the line of sight
        #: (the core's reconstructor places the layer at the range)
        self.vdm_altitude_m, self.vdm_range_m = virtual_dm_layer(s)
        self.core = _core.PreparedSystem(
            s.telescope.diameter_m, self.covariance._core, self.tables["x"]._core, self.tables["y"]._core,
            w.centroider, int(w.window_px), w.pixel_scale_mas / RAD_TO_MAS, w.read_noise_e, w.excess_noise,
            self.aliasing_var, [float(v) for v in np.ravel(d_u)], self.background_e_per_s,
            w.snr_min, s.reconstruction.kind, float(self.vdm_range_m), [list(map(float, r)) for r in self.open_loop],
            self._wind(s), bool(s.reconstruction.prediction))
        self.frame_rates_hz = np.array(rates)
        self.f_hz = f
        #: per-axis disturbance components on f_hz (see System.disturbance)
        self.disturbance = dist
