"""Type stubs of the compiled core (crates/skycov-py). Angles are radians at this level."""

from typing import Any

import numpy as np
import numpy.typing as npt

__version__: str

FloatArray = npt.NDArray[np.float64]

class Atmosphere:
    def __init__(
        self,
        heights_m: list[float],
        weights: list[float],
        wind_speed_mps: list[float],
        wind_dir_deg: list[float],
        r0_m: float,
        L0_m: float,  # noqa: N803
        zenith_deg: float,
    ) -> None: ...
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
    def phase_psd(self, f: FloatArray) -> FloatArray: ...

class Telescope:
    def __init__(self, diameter_m: float, obstruction: float) -> None: ...
    @property
    def diameter_m(self) -> float: ...
    @property
    def obstruction(self) -> float: ...

class CovarianceTable:
    def __init__(
        self,
        atm: Atmosphere,
        tel: Telescope,
        modes: list[int],
        max_separation_rad: float,
        source_height_m: float,
        source_height_b_m: float,
        n_nodes: int | None = None,
    ) -> None: ...
    @property
    def modes(self) -> list[int]: ...
    @property
    def max_separation_rad(self) -> float: ...
    @property
    def n_nodes(self) -> int: ...
    def matrix(self, directions_a: list[float], directions_b: list[float]) -> FloatArray: ...
    def blocks(self, dx: FloatArray, dy: FloatArray) -> FloatArray: ...

def zernike_covariance_exact(
    atm: Atmosphere,
    tel: Telescope,
    modes: list[int],
    directions_a: list[float],
    directions_b: list[float],
    source_height_m: float,
    source_height_b_m: float,
) -> FloatArray: ...
def slope_matrix(
    n_subapertures: int, obstruction: float, fill_threshold: float, modes: list[int]
) -> tuple[FloatArray, FloatArray]: ...
def noll_to_nm(j: int) -> tuple[int, int]: ...
def nm_to_noll(n: int, m: int, sine: bool = False) -> int: ...
def zernike_radial(n: int, m: int, rho: FloatArray) -> FloatArray: ...
def zernike_grid(modes: list[int], n_pix: int, obstruction: float) -> FloatArray: ...
def zernike_ft(j: int, f: FloatArray, phi: FloatArray, diameter_m: float) -> npt.NDArray[np.complex128]: ...
def bessel_j(n: int, x: FloatArray) -> FloatArray: ...
def vk_constant() -> float: ...

class Loop:
    def __init__(
        self,
        kind: str,
        params: list[float],
        frame_rate_hz: float,
        delay_frames: float,
        mirrors: tuple[float, float, float, float] | None = None,
    ) -> None: ...
    @property
    def name(self) -> str: ...
    def open_loop(self, f_hz: FloatArray) -> npt.NDArray[np.complex128]: ...
    def rtf(self, f_hz: FloatArray) -> npt.NDArray[np.complex128]: ...
    def ntf(self, f_hz: FloatArray) -> npt.NDArray[np.complex128]: ...
    def noise_propagation(self) -> float: ...
    def residual_variance(self, f_hz: FloatArray, psd: FloatArray, advance_frames: float = 0.0) -> float: ...
    def lag_frames(self) -> float: ...
    def horizon_frames(self, f_hz: FloatArray, psd: FloatArray, cap: float = 10.0) -> tuple[float, float]: ...
    def margins(self) -> tuple[float, float, float, float, float, float]: ...
    def closed_loop_poles(self) -> npt.NDArray[np.complex128]: ...
    def is_stable(self) -> bool: ...
    def neutral_modes(self) -> int: ...
    def simulate(self, disturbance: FloatArray, noise: FloatArray) -> tuple[FloatArray, FloatArray]: ...
    def state_space(self) -> tuple[FloatArray, list[float], list[float], float]: ...

def ar_fit(f_hz: FloatArray, psd: FloatArray, period_s: float, order: int) -> tuple[list[float], float]: ...
def solve_dare(a: FloatArray, b: FloatArray, q: FloatArray, r: FloatArray) -> FloatArray: ...
def turbulence_tilt(
    atm: Atmosphere, tel: Telescope, f_hz: FloatArray
) -> tuple[tuple[FloatArray, FloatArray], float]: ...
def vibration(f_hz: FloatArray, f0_hz: float, rms_mas: float, damping: float) -> FloatArray: ...
def check_psd(name: str, f_hz: FloatArray, psd: FloatArray) -> None: ...
def tune(
    kind: str,
    params: list[float],
    f_hz: FloatArray,
    psd: FloatArray,
    noise_var: float,
    frame_rate_hz: float,
    delay_frames: float,
    mirrors: tuple[float, float, float, float] | None,
    min_gain_margin_db: float,
    min_phase_margin_deg: float,
) -> tuple[tuple[str, list[float]], tuple[float, float, float], tuple[float, float, float, float, float, float]]: ...
def offload_transient(
    n: int, frame_rate_hz: float, amplitude: float, rise_s: float, period_s: float, start_s: float
) -> FloatArray: ...
def psd_timeseries(
    f_hz: FloatArray, psd: FloatArray, frame_rate_hz: float, n: int, seed: int, frame_average: bool
) -> FloatArray: ...

class ControllerTable:
    def __init__(
        self,
        kind: str,
        params: list[float],
        f_hz: FloatArray,
        psd: FloatArray,
        frame_rates_hz: list[float],
        delay_frames: float,
        mirrors: tuple[float, float, float, float] | None,
        min_gain_margin_db: float,
        min_phase_margin_deg: float,
        noise_min: float,
        noise_max: float,
        n_noise: int,
    ) -> None: ...
    @property
    def frame_rates_hz(self) -> list[float]: ...
    @property
    def noise_nodes(self) -> list[float]: ...
    def lookup(self, rate: int, noise_var: float) -> tuple[float, float, float]: ...
    def lookup_many(
        self, rate: npt.NDArray[np.int64], noise_var: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray]: ...
    def controller(self, rate: int, noise_var: float) -> tuple[str, list[float]] | None: ...
    def with_components(
        self,
        f_hz: FloatArray,
        components: list[FloatArray],
        delay_frames: float,
        mirrors: tuple[float, float, float, float] | None,
        turbulence: int | None = None,
    ) -> ControllerTable: ...

StarArrays = tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]

class PreparedSystem:
    def __init__(
        self,
        diameter_m: float,
        covariance: CovarianceTable,
        table_x: ControllerTable,
        table_y: ControllerTable,
        centroider: str,
        window_px: int,
        pixel_scale_rad: float,
        read_noise_e: float,
        excess_noise: float,
        aliasing_var: float,
        slope_matrix: list[float],
        background_e_per_s: float,
        snr_min: float,
        reconstructor: str,
        vdm_altitude_m: float,
        open_loop: list[list[float]],
        wind: list[tuple[float, float]] | None = None,
        predict: bool = False,
    ) -> None: ...
    @property
    def frame_rates_hz(self) -> list[float]: ...
    def evaluate(
        self, stars: StarArrays, science: tuple[float, float]
    ) -> tuple[dict[str, npt.NDArray[Any]], tuple[list[float], list[float], list[float], list[bool]]]: ...
    def evaluate_batch(
        self,
        stars: StarArrays,
        offsets: npt.NDArray[np.int64],
        indices: npt.NDArray[np.int64],
        science_x: FloatArray,
        science_y: FloatArray,
    ) -> dict[str, npt.NDArray[Any]]: ...
    def node_controller(self, axis: int, node: int) -> tuple[str, list[float]] | None: ...

def tomography_terms(
    cxx: FloatArray,
    cyx: FloatArray,
    cyy: FloatArray,
    noise: FloatArray,
    h: FloatArray | None = None,
    r: FloatArray | None = None,
) -> tuple[tuple[tuple[float, float], tuple[float, float]], FloatArray]: ...
def tilt_reconstructor(
    kind: str,
    directions: list[tuple[float, float]],
    tilt_noise: list[list[float]],
    science: tuple[float, float],
    pupil_radius_m: float,
    altitude_m: float,
) -> FloatArray: ...
def slope_noise(
    centroider: str,
    window_px: int,
    pixel_scale_rad: float,
    read_noise_e: float,
    excess_noise: float,
    aliasing_var: float,
    n_ph: FloatArray,
    background_e: float,
    strehl: float,
    core_fwhm_rad: float,
    halo_fwhm_rad: float,
) -> tuple[FloatArray, FloatArray]: ...
def zernike_covariance_displaced(
    atm: Atmosphere, tel: Telescope, modes: list[int], displacements_m: list[tuple[float, float]]
) -> FloatArray: ...
