"""Type stubs of the compiled core (crates/skycov-py). Angles are radians at this level."""

from typing import Any, Literal, final

import numpy as np
import numpy.typing as npt

__version__: str
__all__ = [
    "Atmosphere",
    "Centroider",
    "Controller",
    "ControllerTable",
    "CovarianceTable",
    "Loop",
    "LoopSpec",
    "Margins",
    "Mirrors",
    "PreparedSystem",
    "Reconstructor",
    "SensorSpec",
    "Telescope",
    "Tuned",
    "__version__",
    "ar_fit",
    "bessel_j",
    "check_psd",
    "loop_filtered_residual",
    "nm_to_noll",
    "noll_to_nm",
    "offload_transient",
    "psd_timeseries",
    "slope_matrix",
    "slope_noise",
    "solve_dare",
    "tilt_reconstructor",
    "tomography_terms",
    "tune",
    "turbulence_tilt",
    "vibration",
    "vk_constant",
    "zernike_covariance_displaced",
    "zernike_covariance_exact",
    "zernike_ft",
    "zernike_grid",
    "zernike_radial",
]

_FloatArray = npt.NDArray[np.float64]

@final
class Atmosphere:
    def __new__(
        cls,
        heights_m: list[float],
        weights: list[float],
        wind_speed_mps: list[float],
        wind_dir_deg: list[float],
        r0_m: float,
        L0_m: float,  # noqa: N803
        zenith_deg: float,
    ) -> Atmosphere: ...
    @property
    def heights_m(self) -> list[float]: ...
    @property
    def weights(self) -> list[float]: ...
    @property
    def wind_speed_mps(self) -> list[float]: ...
    @property
    def wind_dir_deg(self) -> list[float]: ...
    @property
    def r0_m(self) -> float: ...
    @property
    def L0_m(self) -> float: ...  # noqa: N802
    @property
    def zenith_deg(self) -> float: ...
    @property
    def renormalised_from(self) -> float | None: ...
    def r0_los_m(self) -> float: ...
    def r0_at(self, wavelength_m: float) -> float: ...
    def seeing_arcsec(self, wavelength_m: float) -> float: ...
    def seeing_kolmogorov_arcsec(self, wavelength_m: float) -> float: ...
    def theta0_arcsec(self, wavelength_m: float) -> float: ...
    def tau0_s(self, wavelength_m: float) -> float: ...
    def mean_range_m(self) -> float: ...
    def mean_wind_mps(self) -> float: ...
    def phase_psd(self, f: _FloatArray) -> _FloatArray: ...

@final
class Telescope:
    def __new__(cls, diameter_m: float, obstruction: float) -> Telescope: ...
    @property
    def diameter_m(self) -> float: ...
    @property
    def obstruction(self) -> float: ...

@final
class CovarianceTable:
    def __new__(
        cls,
        atm: Atmosphere,
        tel: Telescope,
        modes: list[int],
        max_separation_rad: float,
        source_height_m: float,
        source_height_b_m: float,
        n_nodes: int | None = None,
    ) -> CovarianceTable: ...
    @property
    def modes(self) -> list[int]: ...
    @property
    def max_separation_rad(self) -> float: ...
    @property
    def n_nodes(self) -> int: ...
    def matrix(self, directions_a: list[float], directions_b: list[float]) -> _FloatArray: ...
    def blocks(self, dx: _FloatArray, dy: _FloatArray) -> _FloatArray: ...

def zernike_covariance_exact(
    atm: Atmosphere,
    tel: Telescope,
    modes: list[int],
    directions_a: list[float],
    directions_b: list[float],
    source_height_m: float,
    source_height_b_m: float,
) -> _FloatArray: ...
def slope_matrix(
    n_subapertures: int, obstruction: float, fill_threshold: float, modes: list[int]
) -> tuple[_FloatArray, _FloatArray]: ...
def noll_to_nm(j: int) -> tuple[int, int]: ...
def nm_to_noll(n: int, m: int, sine: bool = False) -> int: ...
def zernike_radial(n: int, m: int, rho: _FloatArray) -> _FloatArray: ...
def zernike_grid(modes: list[int], n_pix: int, obstruction: float) -> _FloatArray: ...
def zernike_ft(j: int, f: _FloatArray, phi: _FloatArray, diameter_m: float) -> npt.NDArray[np.complex128]: ...
def bessel_j(n: int, x: _FloatArray) -> _FloatArray: ...
def vk_constant() -> float: ...

@final
class Controller:
    @staticmethod
    def integrator(gain: float, leak: float = 0.0) -> Controller: ...
    @staticmethod
    def double_integrator_lead(gain: float, nu0_hz: float, a: float) -> Controller: ...
    @staticmethod
    def lqg(ar_coefs: list[float], innovation_var: float, measurement_var: float) -> Controller: ...
    @staticmethod
    def double_stage(g4: float, g5: float) -> Controller: ...
    @staticmethod
    def cascaded(variant: int, instrument: Controller, gamma: float, g4: float, g5: float) -> Controller: ...
    @property
    def kind(self) -> Literal["integrator", "double_integrator_lead", "lqg", "double_stage", "cascaded"]: ...
    @property
    def name(self) -> str: ...
    @property
    def gain(self) -> float: ...
    @property
    def leak(self) -> float: ...
    @property
    def nu0_hz(self) -> float: ...
    @property
    def a(self) -> float: ...
    @property
    def ar_coefs(self) -> list[float]: ...
    @property
    def innovation_var(self) -> float: ...
    @property
    def measurement_var(self) -> float: ...
    @property
    def g4(self) -> float: ...
    @property
    def g5(self) -> float: ...
    @property
    def variant(self) -> int: ...
    @property
    def gamma(self) -> float: ...
    @property
    def instrument(self) -> Controller: ...
    def __eq__(self, other: object, /) -> bool: ...
    def __ne__(self, other: object, /) -> bool: ...

@final
class Mirrors:
    def __new__(cls, low_pass_hz: float, m4_hz: float, m4_damping: float, m5_hz: float) -> Mirrors: ...
    @property
    def low_pass_hz(self) -> float: ...
    @property
    def m4_hz(self) -> float: ...
    @property
    def m4_damping(self) -> float: ...
    @property
    def m5_hz(self) -> float: ...
    def __eq__(self, other: object, /) -> bool: ...
    def __ne__(self, other: object, /) -> bool: ...

@final
class Margins:
    @property
    def gain_db(self) -> float: ...
    @property
    def gain_hz(self) -> float: ...
    @property
    def phase_deg(self) -> float: ...
    @property
    def phase_hz(self) -> float: ...
    @property
    def modulus(self) -> float: ...
    @property
    def modulus_hz(self) -> float: ...
    def __eq__(self, other: object, /) -> bool: ...
    def __ne__(self, other: object, /) -> bool: ...

@final
class Tuned:
    @property
    def controller(self) -> Controller: ...
    @property
    def residual_var(self) -> float: ...
    @property
    def noise_propagation(self) -> float: ...
    @property
    def total_var(self) -> float: ...
    @property
    def margins(self) -> Margins: ...

@final
class Loop:
    def __new__(
        cls,
        controller: Controller,
        frame_rate_hz: float,
        delay_frames: float,
        mirrors: Mirrors | None = None,
    ) -> Loop: ...
    @property
    def controller(self) -> Controller: ...
    @property
    def name(self) -> str: ...
    def open_loop(self, f_hz: _FloatArray) -> npt.NDArray[np.complex128]: ...
    def rtf(self, f_hz: _FloatArray) -> npt.NDArray[np.complex128]: ...
    def tone_response(self, f_hz: _FloatArray) -> tuple[npt.NDArray[np.complex128], npt.NDArray[np.float64]]: ...
    def ntf(self, f_hz: _FloatArray) -> npt.NDArray[np.complex128]: ...
    def noise_propagation(self) -> float: ...
    def residual_variance(self, f_hz: _FloatArray, psd: _FloatArray, advance_frames: float = 0.0) -> float: ...
    def lag_frames(self) -> float: ...
    def horizon_frames(self, f_hz: _FloatArray, psd: _FloatArray, cap: float = 10.0) -> tuple[float, float]: ...
    def margins(self) -> Margins: ...
    def closed_loop_poles(self) -> npt.NDArray[np.complex128]: ...
    def is_stable(self) -> bool: ...
    def neutral_modes(self) -> int: ...
    def simulate(
        self, disturbance: _FloatArray, noise: _FloatArray, instants: int = 0
    ) -> tuple[_FloatArray, _FloatArray]: ...
    def noise_variance_at(self, theta: _FloatArray) -> _FloatArray: ...
    def state_space(self) -> tuple[_FloatArray, list[float], list[float], float]: ...

def ar_fit(f_hz: _FloatArray, psd: _FloatArray, period_s: float, order: int) -> tuple[list[float], float]: ...
def solve_dare(a: _FloatArray, b: _FloatArray, q: _FloatArray, r: _FloatArray) -> _FloatArray: ...
def loop_filtered_residual(
    atm: Atmosphere, tel: Telescope, lp: Loop, stars_rad: list[tuple[float, float]], rho: list[float], axis: int
) -> float: ...
def turbulence_tilt(
    atm: Atmosphere, tel: Telescope, f_hz: _FloatArray
) -> tuple[tuple[_FloatArray, _FloatArray], float]: ...
def vibration(f_hz: _FloatArray, f0_hz: float, rms_mas: float, damping: float) -> _FloatArray: ...
def check_psd(name: str, f_hz: _FloatArray, psd: _FloatArray) -> None: ...
def tune(
    controller: Controller,
    f_hz: _FloatArray,
    psd: _FloatArray,
    noise_var: float,
    frame_rate_hz: float,
    delay_frames: float,
    mirrors: Mirrors | None,
    min_gain_margin_db: float,
    min_phase_margin_deg: float,
) -> Tuned: ...
def offload_transient(
    n: int, frame_rate_hz: float, amplitude: float, rise_s: float, period_s: float, start_s: float
) -> _FloatArray: ...
def psd_timeseries(
    f_hz: _FloatArray, psd: _FloatArray, frame_rate_hz: float, n: int, seed: int, frame_average: bool
) -> _FloatArray: ...

@final
class ControllerTable:
    def __new__(
        cls,
        controller: Controller,
        f_hz: _FloatArray,
        psd: _FloatArray,
        frame_rates_hz: list[float],
        delay_frames: float,
        mirrors: Mirrors | None,
        min_gain_margin_db: float,
        min_phase_margin_deg: float,
        noise_min: float,
        noise_max: float,
        n_noise: int,
    ) -> ControllerTable: ...
    @property
    def frame_rates_hz(self) -> list[float]: ...
    @property
    def noise_nodes(self) -> list[float]: ...
    def lookup(self, rate: int, noise_var: float) -> tuple[float, float, float]: ...
    def lookup_many(
        self, rate: npt.NDArray[np.int64], noise_var: _FloatArray
    ) -> tuple[_FloatArray, _FloatArray, _FloatArray]: ...
    def controller(self, rate: int, noise_var: float) -> Controller | None: ...
    def with_components(
        self,
        f_hz: _FloatArray,
        components: list[_FloatArray],
        delay_frames: float,
        mirrors: Mirrors | None,
        turbulence: int | None = None,
    ) -> ControllerTable: ...

# x, y, flux, strehl, core_fwhm, halo_fwhm and optionally the measured window responses (n × 5)
_StarArrays = tuple[npt.NDArray[np.float64], ...]

@final
class Centroider:
    @staticmethod
    def quad_cell() -> Centroider: ...
    @staticmethod
    def cog(window_px: int) -> Centroider: ...
    @property
    def kind(self) -> Literal["quad_cell", "cog"]: ...
    @property
    def window_px(self) -> int | None: ...
    def __eq__(self, other: object, /) -> bool: ...
    def __ne__(self, other: object, /) -> bool: ...

@final
class Reconstructor:
    @staticmethod
    def mmse() -> Reconstructor: ...
    @staticmethod
    def glao() -> Reconstructor: ...
    @staticmethod
    def virtual_dm(range_m: float) -> Reconstructor: ...
    @property
    def kind(self) -> Literal["mmse", "glao", "virtual_dm"]: ...
    @property
    def range_m(self) -> float | None: ...
    def __eq__(self, other: object, /) -> bool: ...
    def __ne__(self, other: object, /) -> bool: ...

@final
class SensorSpec:
    def __new__(
        cls,
        centroider: Centroider,
        pixel_scale_rad: float,
        read_noise_e: float,
        excess_noise: float,
        aliasing_var: float,
        slope_matrix: npt.NDArray[np.float64],
        background_e_per_s: float,
        snr_min: float,
        snr_min_per_rate: list[float] | None = None,
    ) -> SensorSpec: ...

@final
class LoopSpec:
    def __new__(
        cls,
        frame_rates_hz: list[float],
        delay_frames: float,
        mirrors: Mirrors | None,
        min_gain_margin_db: float,
        min_phase_margin_deg: float,
        noise_min: float,
        noise_max: float,
        n_noise: int,
    ) -> LoopSpec: ...

_Components = tuple[_FloatArray, _FloatArray, _FloatArray]

@final
class PreparedSystem:
    def __new__(
        cls,
        atmosphere: Atmosphere,
        telescope: Telescope,
        modes: list[int],
        max_separation_rad: float,
        sensor: SensorSpec,
        reconstructor: Reconstructor,
        loop_spec: LoopSpec,
        controllers: tuple[Controller, Controller],
        f_hz: _FloatArray,
        disturbance: tuple[_Components, _Components],
        open_loop: list[list[float]],
        horizon: bool = True,
        predict: bool = False,
        tomography: str = "horizon",
        noise_model: str = "analytic",
    ) -> PreparedSystem: ...
    @property
    def tables(self) -> tuple[ControllerTable, ControllerTable]: ...
    @property
    def covariance(self) -> CovarianceTable: ...
    @property
    def n_valid(self) -> int: ...
    @property
    def open_loop(self) -> list[list[float]]: ...
    @property
    def reconstructor(self) -> Reconstructor: ...
    @property
    def horizon(self) -> bool: ...
    @property
    def predict(self) -> bool: ...
    @property
    def frame_rates_hz(self) -> list[float]: ...
    def evaluate(
        self, stars: _StarArrays, science: tuple[float, float]
    ) -> tuple[dict[str, npt.NDArray[Any]], tuple[list[float], list[float], list[float], list[bool]]]: ...
    def tilt_noise_blocks(self, stars: _StarArrays, rate_index: int = 0) -> npt.NDArray[np.float64]: ...
    def evaluate_batch(
        self,
        stars: _StarArrays,
        offsets: npt.NDArray[np.int64],
        indices: npt.NDArray[np.int64],
        science_x: _FloatArray,
        science_y: _FloatArray,
    ) -> dict[str, npt.NDArray[Any]]: ...
    def search_fields(
        self,
        stars: _StarArrays,
        offsets: npt.NDArray[np.int64],
        science: tuple[float, float],
        keepout_rad: float,
        max_stars: int,
        max_ngs: int,
        min_separation_rad: float | None = None,
    ) -> dict[str, npt.NDArray[Any]]: ...
    def node_controller(self, axis: int, node: int) -> Controller | None: ...
    def with_telescope_jitter(
        self,
        residual: tuple[float, float] | list[float],
        open_loop: tuple[float, float] | list[float],
        f_hz: _FloatArray | None = None,
        psd_x: _FloatArray | None = None,
        psd_y: _FloatArray | None = None,
        delay_frames: float = 1.0,
        mirrors: Mirrors | None = None,
    ) -> PreparedSystem: ...
    def with_noise_model(self, noise_model: str) -> PreparedSystem: ...
    def with_min_separation(self, min_separation_rad: float) -> PreparedSystem: ...
    @property
    def telescope_jitter(self) -> tuple[list[float], list[float], bool]: ...
    @property
    def min_separation_rad(self) -> float: ...

def tomography_terms(
    cxx: _FloatArray,
    cyx: _FloatArray,
    cyy: _FloatArray,
    noise: _FloatArray,
    h: _FloatArray | None = None,
    r: _FloatArray | None = None,
) -> tuple[tuple[tuple[float, float], tuple[float, float]], _FloatArray]: ...
def tilt_reconstructor(
    kind: str,
    directions: list[tuple[float, float]],
    tilt_noise: list[list[float]],
    science: tuple[float, float],
    pupil_radius_m: float,
    altitude_m: float,
) -> _FloatArray: ...
def slope_noise(
    centroider: str,
    window_px: int,
    pixel_scale_rad: float,
    read_noise_e: float,
    excess_noise: float,
    aliasing_var: float,
    n_ph: _FloatArray,
    background_e: float,
    strehl: float,
    core_fwhm_rad: float,
    halo_fwhm_rad: float,
    window_response: tuple[float, float, float, float, float, float, float, float, float] | None = None,
    per_axis: bool = False,
) -> tuple[_FloatArray, ...]: ...
def zernike_covariance_displaced(
    atm: Atmosphere, tel: Telescope, modes: list[int], displacements_m: list[tuple[float, float]]
) -> _FloatArray: ...

# --- the slope-space study problem (crates/skycov-py/src/study.rs) ---
def slope_space_error(
    cxx: _FloatArray,
    cyx: _FloatArray,
    cyy: _FloatArray,
    d_u: _FloatArray,
    diameter_m: float,
    stars: list[tuple[float, float]],
    science: tuple[float, float],
    slope_noise: list[float],
    n_est: int,
    reconstructor: str,
    altitude_m: float = 0.0,
) -> tuple[tuple[tuple[float, float], tuple[float, float]], _FloatArray]: ...
def least_squares_tilt(d_u: _FloatArray, diameter_m: float) -> tuple[_FloatArray, _FloatArray]: ...
def frozen_flow_displacements(
    atm: Atmosphere, star: tuple[float, float], science: tuple[float, float], dt_s: float
) -> list[tuple[float, float]]: ...

__all__ += ["frozen_flow_displacements", "least_squares_tilt", "slope_space_error"]

# --- the star fields' random numbers (crates/skycov-py/src/rng.rs) ---
def keyed_uniforms(
    seed: int, field_id: npt.NDArray[np.uint64], star: npt.NDArray[np.uint64], draw: int
) -> _FloatArray: ...

__all__ += ["keyed_uniforms"]
# --- long-exposure OTF/PSF and metrics (crates/skycov-py/src/psf.rs) ---
@final
class LongExposure:
    def __new__(
        cls,
        psd_nm2m2: _FloatArray,
        dk: float,
        wavelength_m: float,
        telescope: Telescope,
        jitter_rad: tuple[float, float] = ...,
        remove_tilt: bool = False,
        n_sub: int | None = None,
    ) -> LongExposure: ...
    @property
    def strehl(self) -> float: ...
    def fwhm_rad(self) -> tuple[float, float]: ...
    def energy_in(self, size_rad: float, shape: str) -> float: ...
    def psf(self, pixel_rad: float, n_pix: int, integrate: bool = False) -> _FloatArray: ...
    def jitter_grid(
        self, sigma_x_rad: _FloatArray, sigma_y_rad: _FloatArray, square_side_rad: float | None = None
    ) -> tuple[_FloatArray, _FloatArray]: ...
    @property
    def otf(self) -> _FloatArray: ...
    @property
    def dx_m(self) -> float: ...
    @property
    def wavelength_m(self) -> float: ...
    @property
    def field_rad(self) -> float: ...
    @property
    def tilt_variance_nm2(self) -> float: ...

def spot_table(
    psds_nm2m2: _FloatArray,
    dk: float,
    wavelengths_m: _FloatArray,
    telescope: Telescope,
    n_sub: int | None = None,
    remove_tilt: bool = True,
    jitter_rad: _FloatArray | None = None,
    window_rad: float | None = None,
    window_shape: str = "square",
) -> tuple[_FloatArray, _FloatArray, _FloatArray, _FloatArray]: ...

__all__ += ["LongExposure", "spot_table"]

# --- the Fourier model of the high-order LTAO loop (crates/skycov-py/src/fourier.rs) ---
@final
class HighOrderLoop:
    def __new__(
        cls,
        telescope: Telescope,
        lgs_rad: list[tuple[float, float]],
        lgs_range_m: float,
        pitch_m: float,
        frame_rate_hz: float,
        delay_frames: float,
        gain: float,
        slope_noise_rad2: float,
        optimisation_rad: list[tuple[float, float]],
        cone: str = "stretched",
    ) -> HighOrderLoop: ...
    @property
    def noise_propagation(self) -> float: ...
    @property
    def pitch_m(self) -> float: ...
    @property
    def lgs_range_m(self) -> float: ...

def fourier_field(
    ho: HighOrderLoop, atmosphere: Atmosphere, n: int, dk: float, directions_rad: list[tuple[float, float]]
) -> npt.NDArray[np.float64]: ...

__all__ += ["HighOrderLoop", "fourier_field"]

# --- the end-to-end Monte Carlo of the tip/tilt loop (crates/skycov-py/src/end_to_end.rs) ---
@final
class EndToEnd:
    def __new__(cls, prepared: PreparedSystem) -> EndToEnd: ...
    def simulate(
        self,
        stars: _StarArrays,
        science: tuple[float, float],
        duration_s: float,
        burn_in_s: float,
        seed: int,
        terms: tuple[bool, bool, bool, bool],
        sub_steps: int | None = None,
        pupil_px: int = 32,
        n_batches: int = 20,
        psds: list[npt.NDArray[np.float64]] | None = None,
        dk: float = 0.0,
        wavelength_m: float = 0.0,
        correlation_s: float = 0.0,
    ) -> dict[str, Any] | None: ...

__all__ += ["EndToEnd"]

# --- the physical-optics LO sensor (crates/skycov-py/src/physical_wfs.rs, issue #12) ---
def noise_curve(
    psd_nm2m2: npt.NDArray[np.float64],
    dk: float,
    telescope: Telescope,
    n_sub: int,
    wavelength_m: float,
    pixel_scale_rad: float,
    window_px: int,
    centroider: str,
    background_e: float,
    read_noise_e: float,
    excess_variance: float,
    photons: npt.NDArray[np.float64],
    frames: int,
    seed: int,
    threshold: float = 0.0,
    remove_tilt: bool = True,
    oversample: int | None = None,
    calibration_screens: int | None = None,
) -> dict[str, Any]: ...
def window_response(
    psd_nm2m2: npt.NDArray[np.float64],
    dk: float,
    telescope: Telescope,
    n_sub: int,
    wavelength_m: float,
    pixel_scale_rad: float,
    window_px: int,
    centroider: str,
    frames: int,
    seed: int,
    remove_tilt: bool = True,
    oversample: int | None = None,
    calibration_screens: int | None = None,
    floor_rel_se: float | None = None,
    floor_abs_se: float = 0.0,
    max_frames: int | None = None,
) -> dict[str, Any]: ...
@final
class PixelSensor:
    def __new__(
        cls,
        psd_nm2m2: npt.NDArray[np.float64],
        dk: float,
        telescope: Telescope,
        n_sub: int,
        wavelength_m: float,
        pixel_scale_rad: float,
        window_px: int,
        centroider: str,
        background_e: float,
        read_noise_e: float,
        excess_variance: float,
        seed: int,
        threshold: float = 0.0,
        remove_tilt: bool = True,
    ) -> PixelSensor: ...
    def measure(self, tilt_x_rad: float, tilt_y_rad: float, photons: float) -> tuple[float, float]: ...
    @property
    def gain(self) -> tuple[float, float]: ...

__all__ += ["PixelSensor", "noise_curve", "window_response"]
