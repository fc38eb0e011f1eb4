"""The system description an asterism evaluation needs (seed §2–5): telescope, atmosphere,
low-order WFS, the NGS spot after LGS correction, the tip/tilt loop and the reconstructor.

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
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import tomllib

from . import _core, control, photometry, psd
from .atmosphere import RAD_TO_ARCSEC, RAD_TO_MAS, Atmosphere, Telescope
from .covariance import CovarianceTable

# Dark-sky surface brightness at Paranal, mag/arcsec² (Vega), zenith, new moon: V, R, I from
# Patat 2008 (A&A 481, 575, Table 2: 21.6, 20.9, 19.7); J, H, Ks from Cuby et al. 2000 (ISAAC
# commissioning, Messenger 101: 16.5, 14.4, 13.0). Used for Armazones too; approximate.
PARANAL_SKY_MAG = {"V": 21.6, "R": 20.9, "I": 19.7, "J": 16.5, "H": 14.4, "K": 13.0}

CONTROLLERS = ("lqg_ar2", "lqg_ar1", "integrator", "di_lead", "double_stage", "cascaded_1", "cascaded_2",
               "cascaded_3")
RECONSTRUCTORS = ("mmse", "glao", "virtual_dm")
CENTROIDERS = ("cog", "quad_cell")


def _bad(key: str, value, allowed: str) -> ValueError:
    return ValueError(f"invalid {key} = {value!r}: {allowed}")


def _num(key: str, value, *, lo=None, hi=None, lo_open=False, integer=False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise _bad(key, value, "a number") from None
    if not math.isfinite(v):
        raise _bad(key, value, "a finite number")
    if integer and not v.is_integer():
        raise _bad(key, value, "a whole number")
    if lo is not None and (v < lo or (lo_open and v == lo)):
        raise _bad(key, value, f"must be {'>' if lo_open else '≥'} {lo}")
    if hi is not None and v > hi:
        raise _bad(key, value, f"must be ≤ {hi}")
    return int(v) if integer else v


def _band_dict(key: str, value, bands) -> dict[str, float]:
    """A per-band value: a number (all bands) or a {band: number} table."""
    if isinstance(value, dict):
        out = {}
        for b, v in value.items():
            name = photometry._band(b)
            out[name] = _num(f"{key}.{b}", v, lo=0.0, lo_open=True, hi=1.0)
        missing = [b for b in bands if b not in out]
        if missing:
            raise _bad(key, value, f"give a value for the sensed band(s) {', '.join(missing)}")
        return out
    v = _num(key, value, lo=0.0, lo_open=True, hi=1.0)
    return {b: v for b in photometry.BANDS}


@dataclass
class LowOrderWFS:
    """Low-order (tip/tilt) Shack-Hartmann sensor of the NGS loop.

    ``band``: V, R, I, J, H, K or "IK" (I to K summed with the star's colours);
    ``n_subapertures``: N for N×N lenslets (1: full-aperture tilt sensor);
    ``pixel_scale_mas``, ``window_px`` (CoG window, pixels per side), ``centroider``
    ("cog" or "quad_cell"); detector ``read_noise_e`` (e⁻ rms/pixel/frame),
    ``dark_e_per_s`` (per pixel), ``excess_noise`` (F, ≥ 1), ``qe`` and ``throughput`` (a number
    or a per-band table, telescope + instrument); ``sky_mag_per_arcsec2`` per band;
    ``frame_rates_hz`` the candidate rates; ``delay_frames`` the total loop delay;
    ``snr_min`` the SNR below which a star is unusable; ``mag_system`` "vega" or "ab" for the
    stars' magnitudes.
    """

    band: str = "H"
    n_subapertures: int = 1
    pixel_scale_mas: float = 5.0
    window_px: int = 6
    centroider: str = "cog"
    read_noise_e: float = 1.0
    dark_e_per_s: float = 30.0
    excess_noise: float = 1.3
    qe: float | dict = 0.8
    throughput: float | dict = 0.3
    sky_mag_per_arcsec2: dict = field(default_factory=lambda: dict(PARANAL_SKY_MAG))
    frame_rates_hz: tuple = (50.0, 100.0, 150.0, 200.0, 300.0, 400.0, 500.0, 800.0)
    delay_frames: float = 2.0
    snr_min: float = 3.0
    fill_threshold: float = 0.5
    mag_system: str = "vega"

    def validate(self, prefix: str = "lowfs") -> None:
        try:
            self.band = photometry._band(self.band)
        except ValueError:
            raise _bad(f"{prefix}.band", self.band, "one of V, R, I, J, H, K, Ks, IK") from None
        self.n_subapertures = _num(f"{prefix}.n_subapertures", self.n_subapertures, lo=1, integer=True)
        self.pixel_scale_mas = _num(f"{prefix}.pixel_scale_mas", self.pixel_scale_mas, lo=0.0, lo_open=True)
        self.window_px = _num(f"{prefix}.window_px", self.window_px, lo=2, integer=True)
        if self.centroider not in CENTROIDERS:
            raise _bad(f"{prefix}.centroider", self.centroider, "'cog' (windowed centre of gravity) or 'quad_cell'")
        self.read_noise_e = _num(f"{prefix}.read_noise_e", self.read_noise_e, lo=0.0)
        self.dark_e_per_s = _num(f"{prefix}.dark_e_per_s", self.dark_e_per_s, lo=0.0)
        self.excess_noise = _num(f"{prefix}.excess_noise", self.excess_noise, lo=1.0)
        bands = self.sensed_bands
        self.qe = _band_dict(f"{prefix}.qe", self.qe, bands)
        self.throughput = _band_dict(f"{prefix}.throughput", self.throughput, bands)
        if not isinstance(self.sky_mag_per_arcsec2, dict):
            raise _bad(f"{prefix}.sky_mag_per_arcsec2", self.sky_mag_per_arcsec2, "a {band: mag/arcsec²} table")
        sky = {}
        for b, v in self.sky_mag_per_arcsec2.items():
            sky[photometry._band(b)] = _num(f"{prefix}.sky_mag_per_arcsec2.{b}", v)
        missing = [b for b in bands if b not in sky]
        if missing:
            raise _bad(f"{prefix}.sky_mag_per_arcsec2", self.sky_mag_per_arcsec2,
                       f"give the sky brightness of the sensed band(s) {', '.join(missing)}")
        self.sky_mag_per_arcsec2 = sky
        rates = np.atleast_1d(np.asarray(self.frame_rates_hz, dtype=float))
        if rates.size == 0 or not np.all(np.isfinite(rates)) or np.any(rates <= 0) or np.any(np.diff(rates) <= 0):
            raise _bad(f"{prefix}.frame_rates_hz", list(self.frame_rates_hz),
                       "a non-empty, strictly increasing list of rates > 0 Hz")
        self.frame_rates_hz = tuple(float(r) for r in rates)
        self.delay_frames = _num(f"{prefix}.delay_frames", self.delay_frames, lo=1.0)
        self.snr_min = _num(f"{prefix}.snr_min", self.snr_min, lo=0.0)
        self.fill_threshold = _num(f"{prefix}.fill_threshold", self.fill_threshold, lo=0.0, lo_open=True, hi=1.0)
        if str(self.mag_system).lower() not in photometry.MAG_SYSTEMS:
            raise _bad(f"{prefix}.mag_system", self.mag_system, "'vega' or 'ab'")
        self.mag_system = str(self.mag_system).lower()

    @property
    def sensed_bands(self) -> tuple[str, ...]:
        return photometry.WIDE_BAND_MEMBERS if self.band == photometry.WIDE_BAND else (self.band,)


@dataclass
class NgsSpot:
    """The NGS image after LGS correction (seed §2.3): Strehl and FWHM versus off-axis distance
    and wavelength.

    ``model="ltao"`` (default): residual wavefront σ²(θ) = σ0² + (θ/θ_iso)^{5/3} (λ0/2π)², λ0 =
    500 nm — an on-axis LTAO residual ``onaxis_residual_nm`` plus an anisoplanatic growth with
    the effective isoplanatic angle ``iso_angle_arcsec`` of the LTAO correction — giving
    S = exp(−(2π σ/λ)²) (extended Maréchal); the core FWHM is the sub-aperture's diffraction
    λ/d, the halo FWHM the seeing at λ (von Kármán). ``model="table"``: ``table`` lists rows
    {distance_arcsec, band, strehl, fwhm_mas} (FWHM of the core), interpolated linearly in
    distance (clamped at the ends).
    """

    model: str = "ltao"
    onaxis_residual_nm: float = 250.0
    iso_angle_arcsec: float = 15.0
    table: list = field(default_factory=list)

    def validate(self, prefix: str = "spot") -> None:
        if self.model not in ("ltao", "table"):
            raise _bad(f"{prefix}.model", self.model, "'ltao' (parametric) or 'table'")
        self.onaxis_residual_nm = _num(f"{prefix}.onaxis_residual_nm", self.onaxis_residual_nm, lo=0.0)
        self.iso_angle_arcsec = _num(f"{prefix}.iso_angle_arcsec", self.iso_angle_arcsec, lo=0.0, lo_open=True)
        if self.model == "table":
            if not self.table:
                raise _bad(f"{prefix}.table", self.table, "rows {distance_arcsec, band, strehl, fwhm_mas}")
            rows = []
            for i, row in enumerate(self.table):
                k = f"{prefix}.table[{i}]"
                try:
                    rows.append({
                        "distance_arcsec": _num(f"{k}.distance_arcsec", row["distance_arcsec"], lo=0.0),
                        "band": photometry._band(row["band"]),
                        "strehl": _num(f"{k}.strehl", row["strehl"], lo=0.0, hi=1.0),
                        "fwhm_mas": _num(f"{k}.fwhm_mas", row["fwhm_mas"], lo=0.0, lo_open=True),
                    })
                except KeyError as exc:
                    raise _bad(k, row, f"missing key {exc}") from None
            self.table = rows

    def strehl_fwhm(self, distance_arcsec, band: str, wavelength_m: float, core_fwhm_rad: float):
        """(Strehl, core FWHM rad) arrays at the distances for one single band."""
        d = np.asarray(distance_arcsec, dtype=float)
        if self.model == "ltao":
            s2 = (self.onaxis_residual_nm * 1e-9) ** 2 + (d / self.iso_angle_arcsec) ** (5.0 / 3.0) * (
                500e-9 / (2 * math.pi)) ** 2
            return np.exp(-((2 * math.pi / wavelength_m) ** 2) * s2), np.full_like(d, core_fwhm_rad)
        rows = sorted((r for r in self.table if r["band"] == band), key=lambda r: r["distance_arcsec"])
        if not rows:
            raise _bad("spot.table", f"band {band}", f"no rows for the sensed band {band}")
        x = np.array([r["distance_arcsec"] for r in rows])
        s = np.interp(d, x, [r["strehl"] for r in rows])
        fw = np.interp(d, x, [r["fwhm_mas"] for r in rows]) / RAD_TO_MAS
        return s, fw


@dataclass
class LoopConfig:
    """Tip/tilt loop: ``controller`` ("lqg_ar2" as in seed §5, "lqg_ar1", "integrator",
    "di_lead" — the optimised double integrator + lead —, "double_stage" — ESO's, gains
    tuned —, "cascaded_1/2/3" — the seed §3.5 handover variants with weight
    ``handover_gamma``, instrument controller the lead (1) or an integrator (2, 3) as in the
    seed's Fig. 9; these are tuned at every table node: seconds to a minute per axis), ELT
    M4/M5 dynamics with the low-pass split (``mirrors="elt"``) or the plain discrete loop
    ("none"), the wind shake (public ELT PSD, optionally rescaled to ``windshake_rms_mas`` on
    its larger axis), damped ``vibrations`` [{axis: "x"|"y"|"both", f0_hz, rms_mas, damping}],
    margins, and the controller tables' noise grid (per-frame variance of the reconstructed
    tilt, mas²)."""

    controller: str = "lqg_ar2"
    handover_gamma: float = 0.5
    mirrors: str = "elt"
    low_pass_hz: float = 10.0
    windshake: bool = True
    windshake_rms_mas: float | None = None
    vibrations: list = field(default_factory=list)
    min_gain_margin_db: float = 6.0
    min_phase_margin_deg: float = 30.0
    noise_var_range_mas2: tuple = (1e-4, 1e5)
    n_noise: int = 64

    def validate(self, prefix: str = "loop") -> None:
        if self.controller not in CONTROLLERS:
            raise _bad(f"{prefix}.controller", self.controller, ", ".join(CONTROLLERS))
        if self.mirrors not in ("elt", "none"):
            raise _bad(f"{prefix}.mirrors", self.mirrors, "'elt' (M4/M5 with low-pass split) or 'none'")
        two_mirrors = self.controller == "double_stage" or self.controller.startswith("cascaded")
        if two_mirrors and self.mirrors == "none":
            raise _bad(f"{prefix}.mirrors", self.mirrors,
                       f"the {self.controller} controller drives M4 and M5: use 'elt'")
        self.handover_gamma = _num(f"{prefix}.handover_gamma", self.handover_gamma, lo=0.0, hi=1.0)
        self.low_pass_hz = _num(f"{prefix}.low_pass_hz", self.low_pass_hz, lo=0.0, lo_open=True)
        if self.windshake_rms_mas is not None:
            self.windshake_rms_mas = _num(f"{prefix}.windshake_rms_mas", self.windshake_rms_mas, lo=0.0)
        vib = []
        for i, v in enumerate(self.vibrations):
            k = f"{prefix}.vibrations[{i}]"
            axis = v.get("axis", "both")
            if axis not in ("x", "y", "both"):
                raise _bad(f"{k}.axis", axis, "'x', 'y' or 'both'")
            vib.append({"axis": axis, "f0_hz": _num(f"{k}.f0_hz", v.get("f0_hz"), lo=0.0, lo_open=True),
                        "rms_mas": _num(f"{k}.rms_mas", v.get("rms_mas"), lo=0.0),
                        "damping": _num(f"{k}.damping", v.get("damping", 0.05), lo=0.0, lo_open=True)})
        self.vibrations = vib
        self.min_gain_margin_db = _num(f"{prefix}.min_gain_margin_db", self.min_gain_margin_db)
        self.min_phase_margin_deg = _num(f"{prefix}.min_phase_margin_deg", self.min_phase_margin_deg)
        lo, hi = (_num(f"{prefix}.noise_var_range_mas2", v, lo=0.0, lo_open=True) for v in self.noise_var_range_mas2)
        if hi <= lo:
            raise _bad(f"{prefix}.noise_var_range_mas2", self.noise_var_range_mas2, "(low, high) with high > low")
        self.noise_var_range_mas2 = (lo, hi)
        self.n_noise = _num(f"{prefix}.n_noise", self.n_noise, lo=2, integer=True)

    def mirror_model(self):
        return None if self.mirrors == "none" else control.EltM4M5(low_pass_hz=self.low_pass_hz)


@dataclass
class Reconstruction:
    """Tomographic tilt estimate (seed §4.2): ``kind`` "mmse" (spatio-angular, default),
    "glao" (average of the stars' tilts) or "virtual_dm" (two-layer noise-weighted least
    squares, the upper layer at ``vdm_altitude_m``, default the profile's turbulence-weighted
    mean range). ``n_modes``: the estimator models Noll modes 2 … n_modes at every star
    (3: tip and tilt; more for N×N sensors, seed Fig. 8): each star's least-squares modal
    estimate when its sensor resolves them, its slopes otherwise (a 1×1 sensor and coma).

    ``prediction`` (MMSE only): estimate the science tilt at the loop's horizon instead of now
    [seed §4.2, "adjusting the angles over which the correlations are computed"; Correia et
    al. 2015]: the science–star covariances use the frozen-flow displacements h_l θ + v_l τ
    per layer, τ the chosen controller's loop horizon (the pure delay best fitting its
    correction; 1/g frames for an integrator of gain g). Every budget, predicting or not,
    assesses its tomography at that horizon (docs/system.md §Loop horizon), so the
    prediction's gain is the MMSE's own.
    """

    kind: str = "mmse"
    vdm_altitude_m: float | None = None
    n_modes: int = 3
    prediction: bool = False

    def validate(self, prefix: str = "reconstruction") -> None:
        if self.kind not in RECONSTRUCTORS:
            raise _bad(f"{prefix}.kind", self.kind, ", ".join(RECONSTRUCTORS))
        if self.vdm_altitude_m is not None:
            self.vdm_altitude_m = _num(f"{prefix}.vdm_altitude_m", self.vdm_altitude_m, lo=0.0)
        self.n_modes = _num(f"{prefix}.n_modes", self.n_modes, lo=3, integer=True)
        if self.n_modes > 66:
            raise _bad(f"{prefix}.n_modes", self.n_modes, "at most 66 (radial order 10)")
        if not isinstance(self.prediction, bool):
            raise _bad(f"{prefix}.prediction", self.prediction, "true or false")
        if self.prediction and self.kind != "mmse":
            raise _bad(f"{prefix}.prediction", self.prediction,
                       f"false with kind = {self.kind!r}: temporal prediction needs the MMSE reconstructor")


class System:
    """Everything an asterism evaluation needs; validated on construction.

    Parameters: ``telescope`` (:class:`Telescope`), ``atmosphere`` (:class:`Atmosphere`, its
    zenith angle sets the airmass), ``lowfs`` (:class:`LowOrderWFS`), ``spot``
    (:class:`NgsSpot`), ``loop`` (:class:`LoopConfig`), ``reconstruction``
    (:class:`Reconstruction`), ``field_radius_arcsec`` (technical field: stars beyond it are
    refused), ``dm_pitch_m`` (LTAO DM actuator pitch on the pupil: frequencies above 1/(2·pitch)
    are uncorrected and alias into the slopes — the high-flux noise floor), ``name``.
    """

    def __init__(self, telescope: Telescope | None = None, atmosphere: Atmosphere | None = None,
                 lowfs: LowOrderWFS | None = None, spot: NgsSpot | None = None, loop: LoopConfig | None = None,
                 reconstruction: Reconstruction | None = None, field_radius_arcsec: float = 60.0,
                 dm_pitch_m: float = 0.5, name: str = "custom"):
        self.telescope = telescope or Telescope.elt()
        self.atmosphere = atmosphere or Atmosphere.eso_median()
        self.lowfs = lowfs or LowOrderWFS()
        self.spot = spot or NgsSpot()
        self.loop = loop or LoopConfig()
        self.reconstruction = reconstruction or Reconstruction()
        self.field_radius_arcsec = _num("field_radius_arcsec", field_radius_arcsec, lo=0.0, lo_open=True)
        self.dm_pitch_m = _num("dm_pitch_m", dm_pitch_m, lo=0.0, lo_open=True)
        self.name = str(name)
        self.lowfs.validate()
        self.spot.validate()
        self.loop.validate()
        self.reconstruction.validate()
        if self.spot.model == "table":
            for b in self.lowfs.sensed_bands:
                if not any(r["band"] == b for r in self.spot.table):
                    raise _bad("spot.table", f"band {b}", f"give rows for the sensed band {b}")
        self._prepared = None

    # -- presets and files ---------------------------------------------------------------------
    @classmethod
    def harmoni_ltao(cls, **overrides) -> System:
        """HARMONI LTAO at the ELT (sources and assumptions: docs/system.md). ``overrides``
        replace top-level arguments (e.g. ``atmosphere=Atmosphere.eso_median(L0_m=50)``)."""
        kw = dict(
            telescope=Telescope.elt(),
            atmosphere=Atmosphere.eso_median(L0_m=25.0),
            lowfs=LowOrderWFS(),
            spot=NgsSpot(),
            loop=LoopConfig(),
            reconstruction=Reconstruction(),
            field_radius_arcsec=60.0,
            dm_pitch_m=0.5,
            name="harmoni_ltao",
        )
        kw.update(overrides)
        return cls(**kw)

    def to_toml(self, path: str | Path | None = None) -> str:
        """TOML text (written to ``path`` when given) that :meth:`from_toml` reads back."""

        def val(v):
            if isinstance(v, bool):
                return "true" if v else "false"
            if isinstance(v, str):
                return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
            if isinstance(v, int | float):
                return "inf" if math.isinf(v) else repr(float(v)) if isinstance(v, float) else str(v)
            if isinstance(v, list | tuple):
                return "[" + ", ".join(val(x) for x in v) + "]"
            if isinstance(v, dict):
                return "{ " + ", ".join(f"{k} = {val(x)}" for k, x in v.items()) + " }"
            raise TypeError(v)

        def section(name, obj):
            lines = [f"[{name}]"]
            for f in dataclasses.fields(obj):
                v = getattr(obj, f.name)
                if v is None:
                    continue
                lines.append(f"{f.name} = {val(v)}")
            return "\n".join(lines)

        atm = self.atmosphere.to_toml().replace("[layers]", "[atmosphere.layers]")
        text = "\n\n".join([
            f'name = "{self.name}"\nfield_radius_arcsec = {val(self.field_radius_arcsec)}\n'
            f"dm_pitch_m = {val(self.dm_pitch_m)}",
            f"[telescope]\ndiameter_m = {val(self.telescope.diameter_m)}\n"
            f"obstruction = {val(self.telescope.obstruction)}",
            "[atmosphere]\n" + atm,
            section("lowfs", self.lowfs),
            section("spot", self.spot),
            section("loop", self.loop),
            section("reconstruction", self.reconstruction),
        ]) + "\n"
        if path is not None:
            Path(path).write_text(text)
        return text

    @classmethod
    def from_toml(cls, path: str | Path) -> System:
        """Read a system written by :meth:`to_toml` (or by hand: missing sections take the
        defaults of :meth:`harmoni_ltao`)."""
        p = Path(path)
        try:
            doc = tomllib.loads(p.read_text())
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"invalid TOML in {p}: {exc}") from None
        return cls.from_dict(doc)

    @classmethod
    def from_dict(cls, doc: dict) -> System:
        known = {"name", "field_radius_arcsec", "dm_pitch_m", "telescope", "atmosphere", "lowfs", "spot", "loop",
                 "reconstruction"}
        for k in doc:
            if k not in known:
                raise _bad(k, doc[k], f"unknown key; the system keys are {', '.join(sorted(known))}")

        def sub(key, klass):
            d = doc.get(key, {})
            names = {f.name for f in dataclasses.fields(klass)}
            for k in d:
                if k not in names:
                    raise _bad(f"{key}.{k}", d[k], f"unknown key; allowed: {', '.join(sorted(names))}")
            return klass(**d)

        tel = doc.get("telescope", {})
        telescope = Telescope(_num("telescope.diameter_m", tel.get("diameter_m", 39.0), lo=0.0, lo_open=True),
                              _num("telescope.obstruction", tel.get("obstruction", 0.28), lo=0.0, hi=0.99))
        if "atmosphere" in doc:
            atmosphere = Atmosphere.from_dict(doc["atmosphere"], source="[atmosphere] section")
        else:
            atmosphere = Atmosphere.eso_median(L0_m=25.0)
        return cls(telescope=telescope, atmosphere=atmosphere, lowfs=sub("lowfs", LowOrderWFS),
                   spot=sub("spot", NgsSpot), loop=sub("loop", LoopConfig),
                   reconstruction=sub("reconstruction", Reconstruction),
                   field_radius_arcsec=doc.get("field_radius_arcsec", 60.0), dm_pitch_m=doc.get("dm_pitch_m", 0.5),
                   name=doc.get("name", "custom"))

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
        """(number of valid sub-apertures, (D_uᵀD_u)⁻¹ of the tip/tilt columns)."""
        from .wfs import slope_matrix

        d = slope_matrix(self.telescope, self.lowfs.n_subapertures, (2, 3), self.lowfs.fill_threshold)
        return d.shape[0] // 2, np.linalg.inv(d.T @ d)

    def subaperture_size_m(self) -> float:
        return self.telescope.diameter_m / self.lowfs.n_subapertures

    def star_flux(self, mags) -> np.ndarray:
        """Photo-electrons per second over the pupil in the sensing band from ``mags``, a dict
        {band: magnitude array}; raises ValueError naming a missing band or a NaN magnitude."""
        w = self.lowfs
        if w.band == photometry.WIDE_BAND:
            missing = [b for b in photometry.WIDE_BAND_MEMBERS if b not in mags]
            if missing:
                raise ValueError(f"invalid star magnitudes: the wide band IK needs {', '.join(missing)} as well")
            return photometry.photons_per_second({b: mags[b] for b in photometry.WIDE_BAND_MEMBERS}, "IK",
                                                 area_m2=self.collecting_area_m2, throughput=w.throughput, qe=w.qe,
                                                 airmass=self.airmass, mag_system=w.mag_system)
        if w.band not in mags:
            raise ValueError(f"invalid star magnitudes: the sensor works in {w.band}; give mag_{w.band}")
        return photometry.photons_per_second(mags[w.band], w.band, area_m2=self.collecting_area_m2,
                                             throughput=w.throughput[w.band], qe=w.qe[w.band], airmass=self.airmass,
                                             mag_system=w.mag_system)

    def spot_at(self, distance_arcsec, mags=None):
        """(Strehl, core FWHM rad, halo FWHM rad) arrays at off-axis distances. For the wide
        band the three are photon-weighted over I–K with the star's colours (``mags``)."""
        d = np.atleast_1d(np.asarray(distance_arcsec, dtype=float))
        n = self.lowfs.n_subapertures
        sub = self.subaperture_size_m()
        bands = self.lowfs.sensed_bands
        if len(bands) == 1:
            weights = {bands[0]: np.ones_like(d)}
        else:
            w = self.lowfs
            weights = {b: photometry.photons_per_second(mags[b], b, area_m2=1.0, throughput=w.throughput[b],
                                                        qe=w.qe[b], airmass=self.airmass, mag_system=w.mag_system)
                       for b in bands}
        total = sum(weights.values())
        s_acc = np.zeros_like(d)
        core_acc = np.zeros_like(d)
        halo_acc = np.zeros_like(d)
        for b in bands:
            lam = photometry.band_wavelength_m(b)
            core = lam / sub
            s, c = self.spot.strehl_fwhm(d, b, lam, core)
            halo = self.atmosphere.seeing_arcsec(lam) / RAD_TO_ARCSEC
            # a seeing halo can never be narrower than the sub-aperture's diffraction
            halo = max(halo, core) if n > 1 else halo
            s_acc += weights[b] * s
            core_acc += weights[b] * c
            halo_acc += weights[b] * halo
        return s_acc / total, core_acc / total, halo_acc / total

    def background_e_per_s(self, n_valid: int) -> float:
        """Sky + dark photo-electrons per pixel per second."""
        w = self.lowfs
        pix = w.pixel_scale_mas / 1e3
        area = self.collecting_area_m2 / n_valid
        sky = sum(photometry.sky_photons_per_second(w.sky_mag_per_arcsec2[b], b, pixel_area_arcsec2=pix * pix,
                                                     area_m2=area, throughput=w.throughput[b], qe=w.qe[b])
                  for b in w.sensed_bands)
        return float(sky) + w.dark_e_per_s

    def aliasing_variance_rad2(self) -> float:
        """High-flux floor of the slope noise: per-axis variance (rad²) of a sub-aperture's
        average slope due to the turbulence the LTAO loop leaves uncorrected — spatial
        frequencies outside the DM's square |fx|, |fy| ≤ f_c = 1/(2·pitch) [the fitting-error
        spectrum; Rigaut, Véran & Lai 1998]:
        σ² = ∫∫_{max(|fx|,|fy|) > f_c} (2π fx)² W_OPD(f) sinc²(fx d) sinc²(fy d) d²f,
        W_OPD = (λ0/2π)² W_φ(λ0) the OPD spectrum, sinc(u) = sin(πu)/(πu), d the sub-aperture.
        Log-polar quadrature; where sinc² oscillates faster than the grid (|u| > 8) it is
        replaced by its mean 1/(2π²u²)."""
        d = self.subaperture_size_m()
        fc = 1.0 / (2.0 * self.dm_pitch_m)
        f = np.geomspace(fc, 2000.0 * fc, 1200)
        th = (np.arange(720) + 0.5) * (2 * math.pi / 720)
        fx = f[:, None] * np.cos(th)[None, :]
        fy = f[:, None] * np.sin(th)[None, :]
        outside = np.maximum(np.abs(fx), np.abs(fy)) > fc

        def sinc2(u):
            u = np.abs(u)
            return np.where(u < 8.0, np.sinc(u) ** 2, 1.0 / (2 * math.pi**2 * np.maximum(u, 1e-300) ** 2))

        w_opd = self.atmosphere.phase_psd(f) * (500e-9 / (2 * math.pi)) ** 2
        integrand = (2 * math.pi * fx) ** 2 * w_opd[:, None] * sinc2(fx * d) * sinc2(fy * d) * outside
        ring = integrand.sum(axis=1) * (2 * math.pi / th.size)  # ∫ dθ
        return float(np.trapezoid(ring * f, f))  # ∫ f df

    # -- Rust preparation ----------------------------------------------------------------------
    def disturbance(self, f_hz):
        """Per-axis disturbance PSDs (mas²/Hz) at ``f_hz``: {"x"/"y": (atmosphere, wind shake,
        vibrations)}."""
        tip, tilt = psd.turbulence_tilt(self.atmosphere, self.telescope, f_hz)
        if self.loop.windshake:
            wx, wy = psd.windshake_elt(f_hz, rms_mas=self.loop.windshake_rms_mas)
        else:
            wx = wy = np.zeros_like(f_hz)
        vx, vy = np.zeros_like(f_hz), np.zeros_like(f_hz)
        for v in self.loop.vibrations:
            p = psd.vibration(f_hz, v["f0_hz"], v["rms_mas"], v["damping"])
            if v["axis"] in ("x", "both"):
                vx = vx + p
            if v["axis"] in ("y", "both"):
                vy = vy + p
        return {"x": (tip, wx, vx), "y": (tilt, wy, vy)}

    def prepared(self):
        """The Rust kernel's prepared system (built once: ~ seconds)."""
        if self._prepared is None:
            self._prepared = _Prepared(self)
        return self._prepared

    def __getstate__(self):
        # the Rust preparation is rebuilt where the system is unpickled (Dask workers)
        state = dict(self.__dict__)
        state["_prepared"] = None
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)

    def __repr__(self) -> str:
        w = self.lowfs
        return (f"System({self.name!r}: {self.telescope!r}, {self.atmosphere.name}, {w.n_subapertures}x"
                f"{w.n_subapertures} SH in {w.band}, {self.loop.controller}, {self.reconstruction.kind})")


class _Prepared:
    """Covariance table, controller tables (tip, tilt) split into [atmosphere, wind shake,
    vibrations], sensor geometry and noise model, handed to the Rust kernel."""

    @staticmethod
    def _wind(s: System) -> list[tuple[float, float]]:
        """Wind vector (vx, vy) per profile layer, m/s, towards where the layer moves."""
        a = s.atmosphere
        d = np.radians(a.wind_dir_deg)
        return [(float(v * math.cos(t)), float(v * math.sin(t))) for v, t in zip(a.wind_speed_mps, d, strict=True)]

    def __init__(self, system: System):
        s = system
        w = s.lowfs
        rates = list(w.frame_rates_hz)
        f = np.geomspace(1e-3, max(rates) / 2, 1500)
        dist = s.disturbance(f)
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
                                              None if mir is None else mir._spec(), 0)
            self.tables[axis] = t
            static = psd.turbulence_static_variance(s.atmosphere, s.telescope)
            self.open_loop.append([psd.rms(f, comps[0]) ** 2 + static, psd.rms(f, comps[1]) ** 2,
                                   psd.rms(f, comps[2]) ** 2])
        modes = tuple(range(2, s.reconstruction.n_modes + 1))
        self.covariance = CovarianceTable(s.atmosphere, s.telescope, modes,
                                          max_separation_arcsec=2.0 * s.field_radius_arcsec * 1.001)
        from .wfs import slope_matrix

        d_u = slope_matrix(s.telescope, w.n_subapertures, modes, w.fill_threshold)
        self.n_valid = d_u.shape[0] // 2
        self.background_e_per_s = s.background_e_per_s(self.n_valid)
        self.aliasing_var = s.aliasing_variance_rad2()
        vdm = s.reconstruction.vdm_altitude_m
        if vdm is None:
            vdm = s.atmosphere.mean_height_m / math.cos(math.radians(s.atmosphere.zenith_deg))
        self.vdm_altitude_m = vdm
        self.core = _core.PreparedSystem(
            s.telescope.diameter_m, self.covariance._core, self.tables["x"]._core, self.tables["y"]._core,
            w.centroider, int(w.window_px), w.pixel_scale_mas / RAD_TO_MAS, w.read_noise_e, w.excess_noise,
            self.aliasing_var, [float(v) for v in np.ravel(d_u)], self.background_e_per_s,
            w.snr_min, s.reconstruction.kind, float(vdm), [list(map(float, r)) for r in self.open_loop],
            self._wind(s), bool(s.reconstruction.prediction))
        self.frame_rates_hz = np.array(rates)
        self.f_hz = f
        #: per-axis disturbance components on f_hz (see System.disturbance)
        self.disturbance = dist
