"""The system description an asterism evaluation needs (seed §2–5): telescope, atmosphere,
low-order WFS, the NGS spot after LGS correction, the tip/tilt loop, the reconstructor and the
high-order LTAO loop (``[ho]``, which the Fourier spot and the science PSFs are computed from).

    import skycov
    system = skycov.System.harmoni_ltao()
    system.to_toml("harmoni.toml"); skycov.System.from_toml("harmoni.toml")

Every value of :meth:`System.harmoni_ltao` is sourced in ``docs/system.md``; where no public
number exists the preset says so and gives the value chosen. Construction validates every
field and names the TOML key of a bad one. The Rust-side preparation (covariance table,
controller tables per axis, noise model) is built once, lazily, by :meth:`System.prepared`.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from .. import _core, photometry
from .._validate import bad, number
from ..atmosphere import Atmosphere
from ..telescope import Telescope
from ..wfs import slope_matrix
from . import physics, table_cache, toml_io
from .pickoff import Pickoff
from .prepared import Prepared
from .science import ScienceConfig
from .sections import HighOrderLoopConfig, LoopConfig, LowOrderWFS, NgsSpot, Reconstruction

#: the largest technical field accepted, arcsec (radius): 10′, the widest guide-star patrol field
#: proposed for any AO system (ground-layer AO over a 20′ field, e.g. Subaru ULTIMATE); the ELT's
#: whole field is 10′ across. Preparation grows with the radius squared, and 60 000 (mas typed
#: for arcsec) would never finish.
MAX_FIELD_RADIUS_ARCSEC = 600.0
_WHY_FIELD = "a technical field radius beyond 10′ is no AO guide-star field: mas typed for arcsec?"
#: controllers whose realisation needs a whole number of frames of delay (core: control/controller.rs,
#: control/loops.rs)
WHOLE_DELAY_CONTROLLERS = ("lqg_ar2", "lqg_ar1", "cascaded_3")
#: the residual floors of System.with_floor (docs/system.md "Residual floor")
FLOORS = ("default", "none")


class System:
    """Everything an asterism evaluation needs; validated on construction.

    Parameters: ``telescope`` (:class:`Telescope`), ``atmosphere`` (:class:`Atmosphere`, its
    zenith angle sets the airmass), ``lowfs`` (:class:`LowOrderWFS`), ``spot``
    (:class:`NgsSpot`), ``loop`` (:class:`LoopConfig`), ``reconstruction``
    (:class:`Reconstruction`), ``field_radius_arcsec`` (technical field: stars beyond it are
    refused), ``dm_pitch_m`` (LTAO DM actuator pitch on the pupil: frequencies above 1/(2·pitch)
    are uncorrected and alias into the slopes — the high-flux noise floor), ``name``, ``ho``
    (:class:`HighOrderLoopConfig`, the high-order LTAO loop; its ``pitch_m`` is ``dm_pitch_m``),
    ``science`` (:class:`~skycov.system.science.ScienceConfig`: the bands and spaxel of the science
    metrics a coverage run reports), ``pickoff`` (:class:`~skycov.system.pickoff.Pickoff`, the pick-off
    arms' hardware limits).
    """

    def __init__(self, telescope: Telescope | None = None, atmosphere: Atmosphere | None = None,
                 lowfs: LowOrderWFS | None = None, spot: NgsSpot | None = None, loop: LoopConfig | None = None,
                 reconstruction: Reconstruction | None = None, field_radius_arcsec: float = 60.0,
                 dm_pitch_m: float = 0.5, name: str = "custom", ho: HighOrderLoopConfig | None = None,
                 science: ScienceConfig | None = None, pickoff: Pickoff | None = None):
        self.telescope = telescope or Telescope.elt()
        self.atmosphere = atmosphere or Atmosphere.eso_median()
        self.lowfs = lowfs or LowOrderWFS()
        self.spot = spot or NgsSpot()
        self.loop = loop or LoopConfig()
        self.reconstruction = reconstruction or Reconstruction()
        self.field_radius_arcsec = number("field_radius_arcsec", field_radius_arcsec, lo=0.0, lo_open=True,
                                          hi=MAX_FIELD_RADIUS_ARCSEC, unit=f"arcsec ({_WHY_FIELD})")
        self.dm_pitch_m = number("dm_pitch_m", dm_pitch_m, lo=0.0, lo_open=True)
        self.name = str(name)
        self.lowfs.validate()
        self.spot.validate()
        self.loop.validate()
        self.reconstruction.validate()
        self._check_loop()
        self.ho = self._resolve_ho(ho)
        self.pickoff = pickoff or Pickoff()
        if not isinstance(self.pickoff, Pickoff):
            raise bad("pickoff", pickoff, "a Pickoff (the [pickoff] section)")
        self.pickoff.validate()
        self.pickoff.check_system(self.field_radius_arcsec)
        if self.spot.model == "table":
            for b in self.lowfs.sensed_bands:
                if not any(r["band"] == b for r in self.spot.table):
                    raise bad("spot.table", f"band {b}", f"give rows for the sensed band {b}")
        self._prepared = None
        self._spot_table = None
        if science is not None and not isinstance(science, ScienceConfig):
            raise bad("science", science, "a ScienceConfig (the [science] section)")
        self.science = science or ScienceConfig()
        self._science_tables: dict = {}
        self._on_axis_psd = None  # set by the Fourier spot table, taken by the on-axis science table

    def _resolve_ho(self, ho: HighOrderLoopConfig | None) -> HighOrderLoopConfig:
        """The [ho] section with its pitch resolved (one DM pitch: ``dm_pitch_m``) and its rules
        across the telescope and the atmosphere checked."""
        if ho is None:
            ho = HighOrderLoopConfig()
        elif not isinstance(ho, HighOrderLoopConfig):
            raise bad("ho", ho, "a HighOrderLoopConfig (the [ho] section)")
        if ho.pitch_m is None:
            ho = dataclasses.replace(ho, pitch_m=self.dm_pitch_m)
        elif not math.isclose(ho.pitch_m, self.dm_pitch_m, rel_tol=1e-12):
            raise bad("ho.pitch_m", ho.pitch_m, f"the DM pitch dm_pitch_m = {self.dm_pitch_m:g} m (one pitch: give "
                      "equal values or only one of them)")
        ho.check(self.telescope.diameter_m, float(max(self.atmosphere.heights_m)))
        return ho

    def _check_loop(self) -> None:
        """Rules across [lowfs] and [loop]: what the controllers can realise and what the
        disturbance grid (up to the fastest rate's Nyquist, system/prepared.py) can hold."""
        d = self.lowfs.delay_frames
        if not float(d).is_integer():
            who = [self.loop.controller] if self.loop.controller in WHOLE_DELAY_CONTROLLERS else []
            if self.loop.mirrors == "none":
                who.append("the plain discrete loop (loop.mirrors = 'none')")
            if who:
                # the LQG predicts u_k = C A^d x̂ (d whole frames); cascaded_3 repeats d − 1 frames
                # in a second computer; the discrete loop without mirrors is z^−d
                raise bad("lowfs.delay_frames", d, "a whole number of frames for the LQG/cascaded-3 controllers "
                          f"and the discrete loop (here: {', '.join(who)}); fractional delays work with "
                          "integrator, di_lead, double_stage, cascaded_1/2 on the ELT mirrors")
        nyquist = 0.5 * max(self.lowfs.frame_rates_hz)
        for i, v in enumerate(self.loop.vibrations):
            if v["f0_hz"] >= nyquist:
                # the disturbance PSDs are tabulated on (0, nyquist]: a peak beyond would silently
                # lose most of its power (a 10 mas peak at 450 Hz keeps 3.5 of its 100 mas²)
                raise bad(f"loop.vibrations[{i}].f0_hz", v["f0_hz"],
                          f"above the fastest frame rate's Nyquist ({nyquist:g} Hz = "
                          f"{max(self.lowfs.frame_rates_hz):g} Hz / 2), where the disturbance grid ends; "
                          "add a faster lowfs.frame_rates_hz or drop the peak")

    # -- presets and files ---------------------------------------------------------------------
    @classmethod
    def harmoni_ltao(cls, **overrides) -> System:
        """HARMONI LTAO at the ELT (sources and assumptions: docs/system.md). ``overrides``
        replace top-level arguments (e.g. ``atmosphere=Atmosphere.eso_median(L0_m=50)``)."""
        kw = dict(
            telescope=Telescope.elt(),
            atmosphere=Atmosphere.eso_median(L0_m=25.0),
            lowfs=LowOrderWFS(),
            spot=NgsSpot(model="fourier"),
            loop=LoopConfig(),
            reconstruction=Reconstruction(),
            field_radius_arcsec=60.0,
            dm_pitch_m=0.5,
            name="harmoni_ltao",
            ho=HighOrderLoopConfig(),
            science=ScienceConfig(),
            pickoff=Pickoff(),
        )
        kw.update(overrides)
        return cls(**kw)

    def with_(self, **changes) -> System:
        """A copy with top-level arguments replaced (e.g. ``loop=...``), every other section kept —
        ``[ho]`` included — and validated again (the :meth:`skycov.Atmosphere.with_` idiom)."""
        kw = dict(telescope=self.telescope, atmosphere=self.atmosphere, lowfs=self.lowfs, spot=self.spot,
                  loop=self.loop, reconstruction=self.reconstruction, field_radius_arcsec=self.field_radius_arcsec,
                  dm_pitch_m=self.dm_pitch_m, name=self.name, ho=self.ho, science=self.science,
                  pickoff=self.pickoff)
        unknown = sorted(set(changes) - set(kw))
        if unknown:
            raise bad(unknown[0], changes[unknown[0]], f"unknown System argument; allowed: {', '.join(kw)}")
        if "dm_pitch_m" in changes and "ho" not in changes:
            kw["ho"] = dataclasses.replace(self.ho, pitch_m=None)  # the one pitch follows dm_pitch_m
        kw.update(changes)
        return System(**kw)

    def with_floor(self, floor: str) -> System:
        """A copy with the residual floor ``floor`` (docs/system.md "Residual floor"):
        "default" — the HARMONI values: the bundled 8 m/s ELT wind shake, no vibrations (none
        public), the telescope jitter of TIPTOP's HARMONI_MCAO (2.53 mas FWHM per axis, added after
        the loop); "none" — the floor before issue #13: the bundled wind shake only (no telescope
        jitter, no vibrations), which reproduces the earlier numbers exactly. Other ``[loop]``
        keys (controller, margins, a wind-shake rescale) are kept."""
        if floor not in FLOORS:
            raise bad("floor", floor, "'default' (the HARMONI residual floor) or 'none' (wind shake only)")
        d = LoopConfig()
        lp = dataclasses.replace(self.loop, windshake=True, windshake_file=None, vibrations=[],
                                 telescope_jitter=d.telescope_jitter if floor == "default" else "none",
                                 telescope_jitter_fwhm_mas=d.telescope_jitter_fwhm_mas,
                                 telescope_jitter_band_hz=d.telescope_jitter_band_hz)
        return self.with_(loop=lp)

    def to_toml(self, path: str | Path | None = None) -> str:
        """TOML text (written to ``path`` when given) that :meth:`from_toml` reads back."""
        return toml_io.write(self, path)

    @classmethod
    def from_toml(cls, path: str | Path) -> System:
        """Read a system written by :meth:`to_toml` (or by hand: missing sections take the
        defaults of :meth:`harmoni_ltao`)."""
        return cls(**toml_io.read(path))

    @classmethod
    def from_dict(cls, doc: dict) -> System:
        """A system from a parsed TOML document (the layout of :meth:`to_toml`)."""
        return cls(**toml_io.arguments(doc))

    # -- derived quantities --------------------------------------------------------------------
    @property
    def collecting_area_m2(self) -> float:
        d, e = self.telescope.diameter_m, self.telescope.obstruction
        return math.pi / 4 * d * d * (1 - e * e)

    @property
    def airmass(self) -> float:
        return 1.0 / math.cos(math.radians(self.atmosphere.zenith_deg))

    @property
    def wavelength_m(self) -> float:
        return photometry.band_wavelength_m(self.lowfs.band)

    def sensor_geometry(self) -> tuple[int, np.ndarray]:
        """(number of valid sub-apertures, (D_uᵀD_u)⁻¹ of the tip/tilt columns): the core's
        least-squares tip/tilt noise per unit slope variance, (D/2)²(D_uᵀD_u)⁻¹
        (``tomography::least_squares_tilt``, seed §4.3), without its (D/2)²."""
        d = slope_matrix(self.telescope, self.lowfs.n_subapertures, (2, 3), self.lowfs.fill_threshold)
        _, shape = _core.least_squares_tilt(np.ascontiguousarray(d), self.telescope.diameter_m)
        return d.shape[0] // 2, shape / (0.5 * self.telescope.diameter_m) ** 2

    def subaperture_size_m(self) -> float:
        return self.telescope.diameter_m / self.lowfs.n_subapertures

    def star_flux(self, mags) -> np.ndarray:
        """Photo-electrons per second over the pupil in the sensing band from ``mags``, a dict
        {band: magnitude array}; raises ValueError naming a missing band or a NaN magnitude."""
        return physics.star_flux(self, mags)

    def spot_at(self, distance_arcsec, mags=None):
        """(Strehl, core FWHM rad, halo FWHM rad) arrays at off-axis distances. For the wide
        band the three are photon-weighted over I–K with the star's colours (``mags``)."""
        return physics.spot_at(self, distance_arcsec, mags)

    def background_e_per_s(self, n_valid: int) -> float:
        """Sky + dark photo-electrons per pixel per second."""
        return physics.background_e_per_s(self, n_valid)

    def aliasing_variance_rad2(self) -> float:
        """High-flux floor of the slope noise: per-axis variance (rad²) of a sub-aperture's
        average slope from the turbulence the LTAO DM leaves uncorrected (skycov.system.physics)."""
        return physics.aliasing_variance_rad2(self)

    # -- the high-order loop and the Fourier spot ------------------------------------------------
    def high_order_loop_kwargs(self) -> dict:
        """The keywords of :class:`skycov.fourier.HighOrderLoop` from ``[ho]`` (contract of issue
        #11): the LGS height is above the site — the Fourier model converts it to the line of
        sight with the atmosphere's zenith angle, so it is not divided by cos z here."""
        h = self.ho
        return {"n_lgs": h.n_lgs, "lgs_radius_arcsec": h.lgs_radius_arcsec, "lgs_height_m": h.lgs_height_m,
                "pitch_m": h.pitch_m, "frame_rate_hz": h.frame_rate_hz, "delay_frames": h.delay_frames,
                "gain": h.gain, "lgs_noise_mas": h.lgs_noise_mas, "optimisation_arcsec": h.optimisation_arcsec,
                # ho.cone only when it is not HighOrderLoop's own default ("stretched")
                **({} if h.cone == "stretched" else {"cone": h.cone})}

    def psd_grid(self) -> dict:
        """The Fourier grid keywords ``{n, dk}`` of :func:`skycov.fourier.residual_psd`."""
        return {"n": self.ho.psd_n, "dk": self.ho.psd_dk_per_m}

    def high_order_loop(self):
        """The :class:`skycov.fourier.HighOrderLoop` of ``[ho]``; with :attr:`atmosphere` (its zenith
        angle) and :attr:`telescope` it gives the residual PSDs across the field."""
        from .. import fourier

        return fourier.HighOrderLoop(**self.high_order_loop_kwargs())

    def spot_table(self) -> list[dict]:
        """The Fourier NGS spot (``spot.model = "fourier"``): rows {distance_arcsec, band,
        strehl, fwhm_mas} over the field and the sensed bands, computed once
        (:func:`skycov.system.fourier_spot.tabulate`) for every system of the same inputs
        (:mod:`skycov.system.table_cache`: a copy made by :meth:`with_` that leaves them alone
        shares it)."""
        if self.spot.model != "fourier":
            raise bad("spot.model", self.spot.model, "'fourier' for a tabulated Fourier spot")
        if self._spot_table is None:
            self._spot_table = table_cache.spot_table(self)  # shared by the systems of equal inputs
        return self._spot_table

    def science_table(self, direction=(0.0, 0.0)) -> dict:
        """{band: :class:`skycov.psf.JitterTable`} of the science PSF in ``direction`` (arcsec; the
        field centre by default, where a coverage run puts the target): the HO residual PSD with
        the tilt kept, tabulated over jitter ellipses once per direction
        (:func:`skycov.system.science.tabulate`; part of :meth:`prepared` on axis), shared by the
        systems of the same inputs (:mod:`skycov.system.table_cache`; its arrays are read-only)."""
        key = (float(direction[0]), float(direction[1]))
        if key not in self._science_tables:
            if len(self._science_tables) >= 8:  # ~2 MB a direction: keep the axis and the 7 latest
                del self._science_tables[next(k for k in self._science_tables if k != (0.0, 0.0))]
            self._science_tables[key] = table_cache.science_table(self, key)  # shared (read-only arrays)
        return self._science_tables[key]

    # -- Rust preparation ----------------------------------------------------------------------
    def disturbance(self, f_hz):
        """Per-axis disturbance PSDs (mas²/Hz) at ``f_hz``: {"x"/"y": (atmosphere, wind shake,
        vibrations)}."""
        return physics.disturbance(self, f_hz)

    def prepared(self):
        """The Rust kernel's prepared system (built once: ~ seconds)."""
        if self._prepared is None:
            if self.spot.model == "fourier":
                self.spot_table()  # the Fourier spot belongs to the preparation
            self.science_table()  # so does the on-axis science table (coverage metrics)
            self._prepared = self._with_floor_and_pickoff(Prepared(self))
        return self._prepared

    def _with_floor_and_pickoff(self, prep):
        """The prepared system with the telescope jitter (``loop.telescope_jitter``) and the
        pick-off arms' smallest separation (``pickoff.min_separation_arcsec``, the search's
        default) — left as prepared when there is none."""
        residual, jitter_psd, open_loop = physics.telescope_jitter(self, prep.f_hz)
        core = prep.core
        if jitter_psd is not None or any(residual):
            kw = {}
            if jitter_psd is not None:
                mir = self.loop.mirror_model()
                kw = dict(f_hz=prep.f_hz, psd_x=jitter_psd, psd_y=jitter_psd,
                          delay_frames=float(self.lowfs.delay_frames), mirrors=None if mir is None else mir._to_core())
            core = core.with_telescope_jitter(list(residual), list(open_loop), **kw)
        if self.pickoff.min_separation_arcsec > 0:
            core = core.with_min_separation(self.pickoff.min_separation_rad)
        prep.core = core
        return prep

    def __getstate__(self):
        # the Rust preparation is rebuilt where the system is unpickled (Dask workers); the Fourier
        # spot's table (small, seconds to compute) travels with the system
        state = dict(self.__dict__)
        state["_prepared"] = None
        state["_science_tables"] = {}  # ~2 MB a direction (its PSD): rebuilt where needed (~1 s)
        state["_on_axis_psd"] = None
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self.__dict__.setdefault("_spot_table", None)
        self.__dict__.setdefault("_science_tables", {})
        self.__dict__.setdefault("_on_axis_psd", None)
        self.__dict__.setdefault("science", ScienceConfig())

    def __repr__(self) -> str:
        w = self.lowfs
        return (f"System({self.name!r}: {self.telescope!r}, {self.atmosphere.name}, {w.n_subapertures}x"
                f"{w.n_subapertures} SH in {w.band}, {self.loop.controller}, {self.reconstruction.kind})")
