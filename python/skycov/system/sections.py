"""The sections of a system description (seed §2–5), validated, each naming the TOML key of a bad
value: the low-order WFS, the NGS spot after LGS correction, the tip/tilt loop, the
tomographic reconstruction and the high-order LTAO loop. Every default is sourced in
``docs/system.md``."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import control, photometry
from .._validate import bad, boolean, number, number_list, pair, table, table_list, whole
from . import physics, snr_thresholds

# Dark-sky surface brightness at Paranal, mag/arcsec² (Vega), zenith, new moon: V, R, I from
# Patat 2008 (A&A 481, 575, Table 2: 21.6, 20.9, 19.7); J, H, Ks from Cuby et al. 2000 (ISAAC
# commissioning, Messenger 101: 16.5, 14.4, 13.0). Used for Armazones too; approximate.
PARANAL_SKY_MAG = {"V": 21.6, "R": 20.9, "I": 19.7, "J": 16.5, "H": 14.4, "K": 13.0}

CONTROLLERS = ("lqg_ar2", "lqg_ar1", "integrator", "di_lead", "double_stage", "cascaded_1", "cascaded_2",
               "cascaded_3")
RECONSTRUCTORS = ("mmse", "glao", "virtual_dm")
CENTROIDERS = ("cog", "quad_cell")
# TIPTOP HarmoniLTAO [sensor_LO] ExcessNoiseFactor = 1.3 is a variance multiplier (MASTSEL's
# σ_e² = F·(f_k + b) + σ_RON²; default 2.0 = high-gain EMCCD): F = √1.3 (docs/system.md)
HARMONI_EXCESS_NOISE_F = 1.3**0.5
SPOT_MODELS = ("ltao", "table", "fourier")
TELESCOPE_JITTER = ("residual", "white", "none")
#: a Gaussian's FWHM per σ, 2√(2 ln 2)
FWHM_PER_SIGMA = 2.0 * float(np.sqrt(2.0 * np.log(2.0)))


def band_table(key: str, value, bands) -> dict[str, float]:
    """A per-band value: a number (all bands) or a {band: number} table."""
    if isinstance(value, dict):
        out = {}
        for b, v in value.items():
            name = photometry.band_name(b)
            out[name] = number(f"{key}.{b}", v, lo=0.0, lo_open=True, hi=1.0)
        missing = [b for b in bands if b not in out]
        if missing:
            raise bad(key, value, f"give a value for the sensed band(s) {', '.join(missing)}")
        return out
    v = number(key, value, lo=0.0, lo_open=True, hi=1.0)
    return {b: v for b in photometry.BANDS}


#: the budget's centroid-noise models (``[lowfs] noise_model``)
NOISE_MODELS = ("physical", "analytic")


@dataclass
class LowOrderWFS:
    """Low-order (tip/tilt) Shack-Hartmann sensor of the NGS loop.

    ``band``: V, R, I, J, H, K or "IK" (I to K summed with the star's colours);
    ``n_subapertures``: N for N×N lenslets (1: full-aperture tilt sensor);
    ``pixel_scale_mas``, ``window_px`` (CoG window, pixels per side), ``centroider``
    ("cog" or "quad_cell"); detector ``read_noise_e`` (e⁻ rms/pixel/frame),
    ``dark_e_per_s`` (per pixel), ``excess_noise`` (F, ≥ 1: the photon variance is multiplied by
    F²; √2 for a high-gain EMCCD. TIPTOP's ``ExcessNoiseFactor`` and MAOS's ``skyc.excess`` are
    F², so the HARMONI value 1.3 enters as F = √1.3, docs/system.md), ``qe`` and ``throughput`` (a number
    or a per-band table, telescope + instrument); ``sky_mag_per_arcsec2`` per band;
    ``frame_rates_hz`` the candidate rates; ``delay_frames`` the total loop delay;
    ``snr_min`` the SNR below which a star is unusable; ``snr_min_per_rate`` an optional
    {frame rate Hz: SNR threshold} table overriding ``snr_min`` at the rates it lists
    (:mod:`skycov.system.snr_thresholds`); ``mag_system`` "vega" or "ab" for the stars'
    magnitudes; ``noise_model`` the budget's centroid noise: "physical" (the window's
    response measured on the physical-optics images of the Fourier spot, tabulated at
    preparation; needs ``spot.model = "fourier"``) or "analytic" (the Gaussian core + halo spot of
    noise.rs); None (the default): "physical" for the Fourier spot, "analytic" for the others
    (skycov.system.physics.noise_model).
    """

    band: str = "H"
    n_subapertures: int = 1
    pixel_scale_mas: float = 5.0
    # 4 × 4 px = 20 mas: TIPTOP HarmoniLTAO_3.ini [sensor_LO] WindowRadiusWCoG = 2 (a radius in
    # pixels; MASTSEL sizes N_W = 2R = 4 px; a disc of 12 pixels there, a square here: docs/system.md)
    window_px: int = 4
    centroider: str = "cog"
    read_noise_e: float = 1.0
    dark_e_per_s: float = 30.0
    excess_noise: float = HARMONI_EXCESS_NOISE_F
    qe: float | dict = 0.8
    throughput: float | dict = 0.3
    sky_mag_per_arcsec2: dict = field(default_factory=lambda: dict(PARANAL_SKY_MAG))
    frame_rates_hz: tuple = (50.0, 100.0, 150.0, 200.0, 300.0, 400.0, 500.0, 800.0)
    delay_frames: float = 2.0
    snr_min: float = 3.0
    snr_min_per_rate: dict | None = None
    fill_threshold: float = 0.5
    mag_system: str = "vega"
    noise_model: str | None = None

    def validate(self, prefix: str = "lowfs") -> None:
        try:
            self.band = photometry.band_name(self.band)
        except ValueError:
            raise bad(f"{prefix}.band", self.band, "one of V, R, I, J, H, K, Ks, IK") from None
        self.n_subapertures = number(f"{prefix}.n_subapertures", self.n_subapertures, lo=1, integer=True)
        self.pixel_scale_mas = number(f"{prefix}.pixel_scale_mas", self.pixel_scale_mas, lo=0.0, lo_open=True)
        self.window_px = number(f"{prefix}.window_px", self.window_px, lo=2, integer=True)
        if self.centroider not in CENTROIDERS:
            raise bad(f"{prefix}.centroider", self.centroider, "'cog' (windowed centre of gravity) or 'quad_cell'")
        self.read_noise_e = number(f"{prefix}.read_noise_e", self.read_noise_e, lo=0.0)
        self.dark_e_per_s = number(f"{prefix}.dark_e_per_s", self.dark_e_per_s, lo=0.0)
        self.excess_noise = number(f"{prefix}.excess_noise", self.excess_noise, lo=1.0)  # F, not F²
        bands = self.sensed_bands
        self.qe = band_table(f"{prefix}.qe", self.qe, bands)
        self.throughput = band_table(f"{prefix}.throughput", self.throughput, bands)
        table(f"{prefix}.sky_mag_per_arcsec2", self.sky_mag_per_arcsec2, "a {band: mag/arcsec²} table")
        sky = {}
        for b, v in self.sky_mag_per_arcsec2.items():
            sky[photometry.band_name(b)] = number(f"{prefix}.sky_mag_per_arcsec2.{b}", v)
        missing = [b for b in bands if b not in sky]
        if missing:
            raise bad(f"{prefix}.sky_mag_per_arcsec2", self.sky_mag_per_arcsec2,
                       f"give the sky brightness of the sensed band(s) {', '.join(missing)}")
        self.sky_mag_per_arcsec2 = sky
        allowed_rates = "a non-empty, strictly increasing list of rates > 0 Hz"
        rates = np.array(number_list(f"{prefix}.frame_rates_hz", self.frame_rates_hz), dtype=float)
        if rates.size == 0 or np.any(rates <= 0) or np.any(np.diff(rates) <= 0):
            raise bad(f"{prefix}.frame_rates_hz", rates.tolist(), allowed_rates)
        self.frame_rates_hz = tuple(float(r) for r in rates)
        self.delay_frames = number(f"{prefix}.delay_frames", self.delay_frames, lo=1.0)
        self.snr_min = number(f"{prefix}.snr_min", self.snr_min, lo=0.0)
        if self.snr_min_per_rate is not None:
            self.snr_min_per_rate = snr_thresholds.per_rate_table(f"{prefix}.snr_min_per_rate",
                                                                  self.snr_min_per_rate, self.frame_rates_hz)
        self.fill_threshold = number(f"{prefix}.fill_threshold", self.fill_threshold, lo=0.0, lo_open=True, hi=1.0)
        if str(self.mag_system).lower() not in photometry.MAG_SYSTEMS:
            raise bad(f"{prefix}.mag_system", self.mag_system, "'vega' or 'ab'")
        self.mag_system = str(self.mag_system).lower()
        if self.noise_model is not None and self.noise_model not in NOISE_MODELS:
            raise bad(f"{prefix}.noise_model", self.noise_model,
                      "'physical' (measured on the physical-optics images of the Fourier spot) or 'analytic' "
                      "(the Gaussian core + halo spot)")

    @property
    def sensed_bands(self) -> tuple[str, ...]:
        return photometry.WIDE_BAND_MEMBERS if self.band == photometry.WIDE_BAND else (self.band,)

    @property
    def snr_min_at_rates(self) -> list[float] | None:
        """The SNR threshold at each of ``frame_rates_hz`` (None without a per-rate table)."""
        return snr_thresholds.thresholds(self.snr_min, self.snr_min_per_rate, self.frame_rates_hz)


@dataclass
class NgsSpot:
    """The NGS image after LGS correction (seed §2.3): Strehl and FWHM versus off-axis distance
    and wavelength.

    ``model="ltao"`` (the class default, the parametric spot; the HARMONI preset uses
    ``"fourier"``): residual wavefront σ²(θ) = σ0² +
    (θ/θ_iso)^{5/3} (λ0/2π)², λ0 = 500 nm — an on-axis LTAO residual ``onaxis_residual_nm``
    plus an anisoplanatic growth with the effective isoplanatic angle ``iso_angle_arcsec`` of
    the LTAO correction — giving S = exp(−(2π σ/λ)²) (extended Maréchal); the core FWHM is the
    sub-aperture's diffraction
    λ/d, the halo FWHM the seeing at λ (von Kármán). ``model="table"``: ``table`` lists rows
    {distance_arcsec, band, strehl, fwhm_mas} (FWHM of the core), interpolated linearly in
    distance (clamped at the ends). ``model="fourier"``: the same table, computed when the
    system is prepared from the residual PSDs of the ``[ho]`` loop across the field
    (:mod:`skycov.system.fourier_spot`: tilt removed, one sub-aperture of the LO sensor).
    """

    model: str = "ltao"
    onaxis_residual_nm: float = 250.0
    iso_angle_arcsec: float = 15.0
    table: list = field(default_factory=list)

    def validate(self, prefix: str = "spot") -> None:
        if self.model not in SPOT_MODELS:
            raise bad(f"{prefix}.model", self.model,
                      "'ltao' (parametric), 'table' or 'fourier' (from the [ho] loop's residual PSDs)")
        self.onaxis_residual_nm = number(f"{prefix}.onaxis_residual_nm", self.onaxis_residual_nm, lo=0.0)
        self.iso_angle_arcsec = number(f"{prefix}.iso_angle_arcsec", self.iso_angle_arcsec, lo=0.0, lo_open=True)
        if self.model == "table":
            if not self.table:
                raise bad(f"{prefix}.table", self.table, "rows {distance_arcsec, band, strehl, fwhm_mas}")
            rows = []
            for i, row in enumerate(table_list(f"{prefix}.table", self.table,
                                               "{distance_arcsec, band, strehl, fwhm_mas}")):
                k = f"{prefix}.table[{i}]"
                try:
                    rows.append({
                        "distance_arcsec": number(f"{k}.distance_arcsec", row["distance_arcsec"], lo=0.0),
                        "band": photometry.band_name(row["band"]),
                        "strehl": number(f"{k}.strehl", row["strehl"], lo=0.0, hi=1.0),
                        "fwhm_mas": number(f"{k}.fwhm_mas", row["fwhm_mas"], lo=0.0, lo_open=True),
                    })
                except KeyError as exc:
                    raise bad(k, row, f"missing key {exc}") from None
            self.table = rows

    def strehl_fwhm(self, distance_arcsec, band: str, wavelength_m: float, core_fwhm_rad: float, rows=None):
        """(Strehl, core FWHM rad) arrays at the distances for one single band (skycov.system.physics);
        ``rows``: the tabulated Fourier spot (``model="fourier"``, :meth:`skycov.System.spot_table`)."""
        return physics.spot_strehl_fwhm(self, distance_arcsec, band, wavelength_m, core_fwhm_rad, rows)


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
    tilt, mas²).

    The residual floor (docs/system.md "Residual floor"): ``windshake_file`` replaces the
    bundled 8 m/s wind-shake PSD with a CSV in its convention (freq_Hz, psd_tip_nm2_per_Hz,
    psd_tilt_nm2_per_Hz; Zernike nm² at D = 38.5 m unless a ``# diameter_m = …`` line says
    otherwise; ``windshake_rms_mas`` rescales it too). ``telescope_jitter``: the unmodelled
    telescope jitter of TIPTOP's ``jitter_FWHM`` (a Gaussian of FWHM
    ``telescope_jitter_fwhm_mas`` per axis, σ = FWHM/(2√(2 ln 2))): "residual" adds σ² per axis
    after the loop (as TIPTOP does), "white" feeds a flat PSD of variance σ² over
    (0, ``telescope_jitter_band_hz``] through the loop (rejected inside its band, amplified
    above), "none" leaves it out. HARMONI default: "residual", 2.53 mas (TIPTOP HARMONI_MCAO.ini).
    """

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
    windshake_file: str | None = None
    telescope_jitter: str = "residual"
    telescope_jitter_fwhm_mas: float = 2.53
    telescope_jitter_band_hz: float = 100.0

    def validate(self, prefix: str = "loop") -> None:
        if self.controller not in CONTROLLERS:
            raise bad(f"{prefix}.controller", self.controller, ", ".join(CONTROLLERS))
        if self.mirrors not in ("elt", "none"):
            raise bad(f"{prefix}.mirrors", self.mirrors, "'elt' (M4/M5 with low-pass split) or 'none'")
        two_mirrors = self.controller == "double_stage" or self.controller.startswith("cascaded")
        if two_mirrors and self.mirrors == "none":
            raise bad(f"{prefix}.mirrors", self.mirrors,
                       f"the {self.controller} controller drives M4 and M5: use 'elt'")
        self.handover_gamma = number(f"{prefix}.handover_gamma", self.handover_gamma, lo=0.0, hi=1.0)
        self.low_pass_hz = number(f"{prefix}.low_pass_hz", self.low_pass_hz, lo=0.0, lo_open=True)
        self.windshake = boolean(f"{prefix}.windshake", self.windshake)
        if self.windshake_rms_mas is not None:
            self.windshake_rms_mas = number(f"{prefix}.windshake_rms_mas", self.windshake_rms_mas, lo=0.0)
        vib = []
        for i, v in enumerate(table_list(f"{prefix}.vibrations", self.vibrations,
                                         "{axis, f0_hz, rms_mas, damping}")):
            k = f"{prefix}.vibrations[{i}]"
            axis = v.get("axis", "both")
            if axis not in ("x", "y", "both"):
                raise bad(f"{k}.axis", axis, "'x', 'y' or 'both'")
            vib.append({"axis": axis, "f0_hz": number(f"{k}.f0_hz", v.get("f0_hz"), lo=0.0, lo_open=True),
                        "rms_mas": number(f"{k}.rms_mas", v.get("rms_mas"), lo=0.0),
                        "damping": number(f"{k}.damping", v.get("damping", 0.05), lo=0.0, lo_open=True)})
        self.vibrations = vib
        self.min_gain_margin_db = number(f"{prefix}.min_gain_margin_db", self.min_gain_margin_db)
        self.min_phase_margin_deg = number(f"{prefix}.min_phase_margin_deg", self.min_phase_margin_deg)
        key = f"{prefix}.noise_var_range_mas2"
        lo, hi = pair(key, self.noise_var_range_mas2, "(low, high) per-frame noise variances in mas², 0 < low < high")
        lo, hi = (number(key, v, lo=0.0, lo_open=True) for v in (lo, hi))
        if hi <= lo:
            raise bad(f"{prefix}.noise_var_range_mas2", self.noise_var_range_mas2, "(low, high) with high > low")
        self.noise_var_range_mas2 = (lo, hi)
        self.n_noise = number(f"{prefix}.n_noise", self.n_noise, lo=2, integer=True)
        if self.windshake_file is not None:
            from .. import psd

            self.windshake_file = str(self.windshake_file)
            psd.read_windshake_file(self.windshake_file, f"{prefix}.windshake_file")  # refused here, by row
        if self.telescope_jitter not in TELESCOPE_JITTER:
            raise bad(f"{prefix}.telescope_jitter", self.telescope_jitter,
                      "'residual' (added after the loop), 'white' (a flat PSD through the loop) or 'none'")
        self.telescope_jitter_fwhm_mas = number(f"{prefix}.telescope_jitter_fwhm_mas",
                                                self.telescope_jitter_fwhm_mas, lo=0.0, hi=1000.0, unit="mas")
        self.telescope_jitter_band_hz = number(f"{prefix}.telescope_jitter_band_hz", self.telescope_jitter_band_hz,
                                               lo=0.0, lo_open=True, unit="Hz")

    @property
    def telescope_jitter_var_mas2(self) -> float:
        """One-axis variance (mas²) of the telescope jitter: σ = FWHM/(2√(2 ln 2)) [TIPTOP's
        jitter_FWHM is a Gaussian kernel's FWHM per axis]; 0 when ``telescope_jitter`` is "none"."""
        if self.telescope_jitter == "none":
            return 0.0
        return (self.telescope_jitter_fwhm_mas / FWHM_PER_SIGMA) ** 2

    def mirror_model(self):
        return None if self.mirrors == "none" else control.EltM4M5(low_pass_hz=self.low_pass_hz)


#: reconstruction.tomography: the exact loop-filtered residual, the loop-horizon bookkeeping, or
#: the horizon for the asterism search's ranking and the exact residual for its chosen asterism
TOMOGRAPHY_BOOKINGS = ("exact", "horizon", "exact_chosen")


@dataclass
class Reconstruction:
    """Tomographic tilt estimate (seed §4.2): ``kind`` "mmse" (spatio-angular, default),
    "glao" (average of the stars' tilts) or "virtual_dm" (two-layer noise-weighted least
    squares, the upper layer at ``vdm_altitude_m`` above the site, default the profile's
    turbulence-weighted mean height h̄ = (Σ w h^{5/3})^{3/5}; the reconstructor places it at
    the range h/cos z along the line of sight). ``n_modes``: the estimator models Noll modes 2 … n_modes at every star
    (3: tip and tilt; more for N×N sensors, seed Fig. 8): each star's least-squares modal
    estimate when its sensor resolves them, its slopes otherwise (a 1×1 sensor and coma).

    ``prediction`` (MMSE only): estimate the science tilt at the loop's horizon instead of now
    [seed §4.2, "adjusting the angles over which the correlations are computed"; Correia et
    al. 2015]: the science–star covariances use the frozen-flow displacements h_l θ + v_l τ
    per layer, τ the chosen controller's loop horizon (the pure delay best fitting its
    correction; 1/g frames for an integrator of gain g). Every budget, predicting or not,
    assesses its tomography at that horizon (docs/system.md §Loop horizon), so the
    prediction's gain is the MMSE's own.

    ``tomography``: how the budget books the atmosphere's tomography and loop lag. "horizon"
    (default) books the tomography at the node's loop horizon plus the advanced temporal term,
    dropping their cross term (exact for integrators, up to tens of % high for slow LQG loops;
    within 0.1 % on HARMONI's chosen nodes); "exact" is the exact frozen-flow closed-loop
    residual through each controller node's impulse response, C_ββ − 2ρ·X_T + ρᵀY_Tρ (tip and
    tilt only: n_modes = 3; a slower kernel). "exact_chosen": the asterism search (coverage)
    ranks a field's asterisms with "horizon" and reports its chosen asterism's budget booked
    with "exact" (its frame rate chosen again); single asterisms (``evaluate_asterism``, the
    batch kernel) book the horizon (tip and tilt only). docs/system.md §Loop horizon,
    docs/validation.md "Loop horizon".
    """

    kind: str = "mmse"
    vdm_altitude_m: float | None = None
    n_modes: int = 3
    prediction: bool = False
    tomography: str = "horizon"

    def validate(self, prefix: str = "reconstruction") -> None:
        if self.kind not in RECONSTRUCTORS:
            raise bad(f"{prefix}.kind", self.kind, ", ".join(RECONSTRUCTORS))
        if self.vdm_altitude_m is not None:
            self.vdm_altitude_m = number(f"{prefix}.vdm_altitude_m", self.vdm_altitude_m, lo=0.0)
        self.n_modes = number(f"{prefix}.n_modes", self.n_modes, lo=3, integer=True)
        if self.n_modes > 66:
            raise bad(f"{prefix}.n_modes", self.n_modes, "at most 66 (radial order 10)")
        self.prediction = boolean(f"{prefix}.prediction", self.prediction)
        if self.tomography not in TOMOGRAPHY_BOOKINGS:
            raise bad(f"{prefix}.tomography", self.tomography, ", ".join(TOMOGRAPHY_BOOKINGS))
        if self.tomography in ("exact", "exact_chosen") and self.n_modes != 3:
            raise bad(f"{prefix}.tomography", self.tomography,
                      f"\"horizon\" with n_modes = {self.n_modes}: the exact form covers tip and tilt only")
        if self.prediction and self.kind != "mmse":
            raise bad(f"{prefix}.prediction", self.prediction,
                       f"false with kind = {self.kind!r}: temporal prediction needs the MMSE reconstructor")


#: HARMONI's LGS slope noise, mas rms per sub-aperture, one axis, one frame: the centre of gravity
#: of TIPTOP HarmoniLTAO_1.ini's LGS WFS (500 photons per sub-aperture per frame, 3 e⁻ read noise,
#: 1.214″ pixels) on an assumed 1.2″ spot in a 4 × 4-pixel window (docs/system.md, High-order loop)
HARMONI_LGS_NOISE_MAS = round(physics.cog_slope_noise_mas(500.0, 1.2, 1.214, 3.0, 4), 1)
#: the largest Fourier grid (the core's bound on sizes from user input, contract of issue #11)
MAX_PSD_N = 4096
MAX_LGS = 64


@dataclass(frozen=True)
class HighOrderLoopConfig:
    """The high-order LTAO loop (``[ho]``), validated on construction (key ``ho.<field>``).

    ``n_lgs`` laser guide stars on a circle of ``lgs_radius_arcsec``, at ``lgs_height_m`` **above
    the site** (the Fourier model converts it to the range h/cos z along the line of sight with
    the atmosphere's zenith angle); an ``n_subapertures`` × ``n_subapertures`` LGS Shack-Hartmann;
    the DM ``pitch_m`` projected on M1 (None: the system's ``dm_pitch_m``; the two are one
    pitch); an integrator of ``gain`` at ``frame_rate_hz`` with ``delay_frames`` of total delay
    (whole frames: h_ol = g z^{−d}/(1 − z^{−1}), the :class:`skycov.control.Loop` convention); the
    LGS slope noise ``lgs_noise_mas`` (rms per sub-aperture, one axis, one frame; see
    :func:`skycov.system.physics.cog_slope_noise_mas` for photon counts); the PSD grid
    ``psd_n`` × ``psd_n`` at ``psd_dk_per_m`` (1/m); the DM optimisation direction(s)
    ``optimisation_arcsec`` ((x, y) pairs); the tomography's cone-effect model ``cone``
    (:data:`skycov.fourier.CONE_MODELS`: ``"stretched"``, the default, optimistic, or
    ``"pupil_correlation"``, pessimistic for an LGS ring; docs/conventions.md). Rules needing the
    telescope, the atmosphere or the pitch (sub-aperture, grid, LGS above the turbulence) are
    checked by :class:`skycov.System`.
    """

    n_lgs: int = 6
    lgs_radius_arcsec: float = 34.0
    lgs_height_m: float = 90e3
    n_subapertures: int = 74
    pitch_m: float | None = None
    frame_rate_hz: float = 500.0
    delay_frames: float = 2.0
    gain: float = 0.5
    lgs_noise_mas: float = HARMONI_LGS_NOISE_MAS
    psd_n: int = 512
    psd_dk_per_m: float = 0.0125
    optimisation_arcsec: tuple = ((0.0, 0.0),)
    cone: str = "stretched"

    def __post_init__(self):
        p = "ho"
        put = object.__setattr__  # frozen: normalise the validated values once, here
        put(self, "n_lgs", whole(f"{p}.n_lgs", self.n_lgs, lo=1, hi=MAX_LGS,
                                 what=f"at least one laser guide star (a whole number 1 … {MAX_LGS})"))
        put(self, "lgs_radius_arcsec", number(f"{p}.lgs_radius_arcsec", self.lgs_radius_arcsec, lo=0.0, hi=600.0,
                                              unit="arcsec"))
        put(self, "lgs_height_m", number(f"{p}.lgs_height_m", self.lgs_height_m, lo=0.0, lo_open=True, hi=1e6,
                                         unit="m above the site"))
        put(self, "n_subapertures", whole(f"{p}.n_subapertures", self.n_subapertures, lo=2, hi=1024,
                                          what="a whole number of sub-apertures across the pupil, 2 … 1024"))
        if self.pitch_m is not None:
            put(self, "pitch_m", number(f"{p}.pitch_m", self.pitch_m, lo=0.0, lo_open=True, unit="m"))
        put(self, "frame_rate_hz", number(f"{p}.frame_rate_hz", self.frame_rate_hz, lo=0.0, lo_open=True, hi=1e5,
                                          unit="Hz"))
        # whole frames: the HO loop is the discrete integrator loop of skycov.control (z^−d)
        put(self, "delay_frames", float(whole(f"{p}.delay_frames", self.delay_frames, lo=1, hi=50,
                                              what="a whole number of frames 1 … 50 (total loop delay, WFS "
                                              "integration included)")))
        g = number(f"{p}.gain", self.gain)
        g_max = physics.integrator_max_gain(self.delay_frames)
        if not 0.0 < g < g_max:
            raise bad(f"{p}.gain", self.gain, f"an integrator gain in (0, {g_max:.4g}), the stable range for "
                      f"ho.delay_frames = {self.delay_frames:g} (2 sin(π/(2(2d − 1))))")
        put(self, "gain", g)
        put(self, "lgs_noise_mas", number(f"{p}.lgs_noise_mas", self.lgs_noise_mas, lo=0.0,
                                          unit="mas rms per sub-aperture, one axis, one frame"))
        n = whole(f"{p}.psd_n", self.psd_n, lo=16, hi=MAX_PSD_N, what=f"an even whole number 16 … {MAX_PSD_N}")
        if n % 2:
            raise bad(f"{p}.psd_n", self.psd_n, f"an even whole number 16 … {MAX_PSD_N} (zero frequency at n/2)")
        put(self, "psd_n", n)
        put(self, "psd_dk_per_m", number(f"{p}.psd_dk_per_m", self.psd_dk_per_m, lo=0.0, lo_open=True, unit="1/m"))
        put(self, "optimisation_arcsec", _directions(f"{p}.optimisation_arcsec", self.optimisation_arcsec))
        from ..fourier import CONE_MODELS  # the Fourier model's list is the one list

        if not isinstance(self.cone, str) or self.cone not in CONE_MODELS:
            raise bad(f"{p}.cone", self.cone, f"one of {', '.join(repr(c) for c in CONE_MODELS)}")

    def check(self, diameter_m: float, highest_layer_m: float) -> None:
        """The rules across sections: the pitch no larger than the LGS sub-aperture D/n (the DM
        must resolve what the sensor measures), a grid reaching beyond the DM cut-off
        (n·dk/2 > 1/(2·pitch), so the fitting error is on the grid) whose period 1/dk holds the
        2D support of the pupil's OTF, and the LGS above the turbulence."""
        sub = diameter_m / self.n_subapertures
        if self.pitch_m > sub * (1 + 1e-12):
            raise bad("ho.pitch_m", self.pitch_m, f"at most the LGS sub-aperture D/n_subapertures = {diameter_m:g}/"
                      f"{self.n_subapertures} = {sub:.4g} m")
        k_max = self.psd_n * self.psd_dk_per_m / 2
        k_dm = 1.0 / (2.0 * self.pitch_m)
        if k_max <= k_dm:
            n_min = 2 * k_dm / self.psd_dk_per_m
            raise bad("ho.psd_n", self.psd_n, f"a grid reaching beyond the DM cut-off: psd_n·psd_dk_per_m/2 = "
                      f"{k_max:.4g} 1/m must exceed 1/(2·pitch) = {k_dm:.4g} 1/m (psd_n > {n_min:.0f})")
        if self.psd_dk_per_m > 1.0 / (2.0 * diameter_m) * (1 + 1e-12):
            raise bad("ho.psd_dk_per_m", self.psd_dk_per_m, f"at most 1/(2D) = {1 / (2 * diameter_m):.4g} 1/m: the "
                      f"grid's period 1/dk must hold the pupil OTF's support 2D = {2 * diameter_m:g} m")
        if self.lgs_height_m <= highest_layer_m:
            raise bad("ho.lgs_height_m", self.lgs_height_m, f"above the highest turbulent layer ({highest_layer_m:g} m "
                      "above the site)")


def _directions(key: str, value) -> tuple[tuple[float, float], ...]:
    """A non-empty list of (x, y) directions in arcsec."""
    allowed = "a list of [x, y] directions in arcsec, e.g. [[0.0, 0.0]] (on axis)"
    if isinstance(value, str | bytes | dict) or not hasattr(value, "__len__") or not 1 <= len(value) <= MAX_LGS:
        raise bad(key, value, f"{allowed}, 1 … {MAX_LGS} of them")
    out = []
    for i, v in enumerate(value):
        x, y = pair(f"{key}[{i}]", v, allowed)
        out.append((number(f"{key}[{i}]", x, lo=-600.0, hi=600.0, unit="arcsec"),
                    number(f"{key}[{i}]", y, lo=-600.0, hi=600.0, unit="arcsec")))
    return tuple(out)
