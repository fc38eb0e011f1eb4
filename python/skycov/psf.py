"""Long-exposure OTF/PSF of any residual phase PSD and its metrics (issue 11; core ``psf``).

The PSD is a plain n×n ndarray of **wavefront** PSD in nm²·m² on a spatial-frequency grid of
spacing ``dk`` (1/m), zero frequency at index (n/2, n/2) (the contract of issue 11), so any PSD
works — the Fourier model's, a von Kármán one, a test's. Angles are mas at this edge.

- :class:`LongExposure` — the OTF T_pupil · exp(−D_φ/2) · jitter at one wavelength, of the
  telescope's annular pupil or of one lenslet of an N×N LO Shack-Hartmann (``subaperture=N``),
  optionally without the global Z-tilt (Noll 1976); ``.strehl``, ``.fwhm_mas``,
  ``.encircled_energy``, ``.psf``, ``.otf``.
- :func:`spot_table` — the same metrics for many PSDs × wavelengths at once (parallel).
- :class:`JitterTable` — Strehl and energy in a square of one OTF tabulated over jitter
  ellipses (σx, σy) and interpolated for many fields (the science metrics of a coverage run).

Definitions (docs/conventions.md, "Long-exposure PSF and its metrics"): Strehl = ∫OTF/∫OTF_dl;
FWHM = mean of the full widths at half maximum of the x and y cuts through the peak; the
energy in a window is computed from the OTF (J₁ kernel for a circle, sinc for a square), the
window's size being the circle's diameter or the square's side.
"""

from __future__ import annotations

import numpy as np

from . import _core
from ._validate import bad, boolean, number, pair, positive, whole
from .telescope import Telescope
from .units import mas_to_rad, rad_to_mas

__all__ = ["JitterTable", "LongExposure", "spot_table"]

_SHAPES = ("circle", "square")


def _psd(key: str, psd, ndim: int) -> np.ndarray:
    a = np.ascontiguousarray(psd, dtype=float)
    if a.ndim != ndim:
        raise bad(key, f"an array of shape {a.shape}", f"must be {ndim}-D ({'n×n' if ndim == 2 else 'm×n×n'})")
    return a


def _n_sub(subaperture) -> int | None:
    if subaperture is None:
        return None
    return whole("subaperture", subaperture, lo=1, hi=256, what="the N of an N×N LO sensor, 1 … 256, or None")


def _shape(shape) -> str:
    if shape not in _SHAPES:
        raise bad("shape", shape, "'circle' or 'square'")
    return shape


class LongExposure:
    """Long-exposure OTF and PSF of a residual PSD at one wavelength.

    ``psd_nm2m2``: n×n wavefront PSD (nm²·m²), ``dk`` its step (1/m); ``wavelength_m``;
    ``telescope``: :class:`~skycov.telescope.Telescope`; ``jitter_mas``: (σx, σy) one-axis rms
    of a Gaussian jitter ellipse; ``remove_tilt``: drop the global Z-tilt of the full pupil
    (the NGS loop's correction); ``subaperture``: N for the spot of one lenslet of an N×N LO
    Shack-Hartmann (d = D/N), None for the telescope's annular pupil. The grid must hold the
    OTF: 1/dk ≥ 2D (or 2d), and at least 8 samples across the pupil (errors name ``dk``/``n``).
    """

    def __init__(
        self,
        psd_nm2m2,
        dk: float,
        wavelength_m: float,
        telescope: Telescope,
        *,
        jitter_mas=(0.0, 0.0),
        remove_tilt: bool = False,
        subaperture: int | None = None,
    ):
        if not isinstance(telescope, Telescope):
            raise bad("telescope", type(telescope).__name__, "a skycov.Telescope")
        jx, jy = pair("jitter_mas", jitter_mas, "(σx, σy) in mas")
        for key, v in (("jitter_mas[0]", jx), ("jitter_mas[1]", jy)):
            number(key, v, lo=0.0, unit="mas")
        self._core = _core.LongExposure(
            _psd("psd_nm2m2", psd_nm2m2, 2),
            positive("dk", dk, "1/m"),
            positive("wavelength_m", wavelength_m, "m"),
            telescope._core,
            (mas_to_rad(jx), mas_to_rad(jy)),
            boolean("remove_tilt", remove_tilt),
            _n_sub(subaperture),
        )

    @property
    def strehl(self) -> float:
        """∫OTF / ∫OTF_diffraction (exact on the grid)."""
        return self._core.strehl

    @property
    def fwhm_xy_mas(self) -> tuple[float, float]:
        """FWHM of the cuts along x and along y through the peak (mas)."""
        x, y = self._core.fwhm_rad()
        return rad_to_mas(x), rad_to_mas(y)

    @property
    def fwhm_mas(self) -> float:
        """Mean of the x and y cut FWHMs (mas)."""
        x, y = self.fwhm_xy_mas
        return 0.5 * (x + y)

    def encircled_energy(self, size_mas: float, shape: str = "circle") -> float:
        """Energy fraction in a centred circle of diameter ``size_mas`` or square of side ``size_mas``."""
        return self._core.energy_in(mas_to_rad(positive("size_mas", size_mas, "mas")), _shape(shape))

    def psf(self, pixel_mas: float, n_pix: int, *, integrate: bool = False) -> np.ndarray:
        """n_pix×n_pix image (row = y, centre at n_pix // 2) of the energy fraction per pixel:
        the PSF at the pixel centres × pixel area, or with ``integrate`` the exact energy in each
        pixel. The image must fit in the grid's field λ·n·dk."""
        n = whole("n_pix", n_pix, lo=1, hi=4096)
        return self._core.psf(mas_to_rad(positive("pixel_mas", pixel_mas, "mas")), n, boolean("integrate", integrate))

    def jitter_grid(
        self, sigma_x_mas, sigma_y_mas, *, square_mas: float | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Strehl and energy in a centred square of side ``square_mas`` for every jitter pair
        (σx[a], σy[b]) in mas (added to this OTF's jitter), as len(σy) × len(σx) tables (energy
        NaN without a square). Exact, by two matrix products: tabulate, then interpolate for
        many fields."""
        sx = np.atleast_1d(np.asarray(sigma_x_mas, dtype=float))
        sy = np.atleast_1d(np.asarray(sigma_y_mas, dtype=float))
        side = None if square_mas is None else mas_to_rad(positive("square_mas", square_mas, "mas"))
        return self._core.jitter_grid(mas_to_rad(sx), mas_to_rad(sy), side)

    @property
    def otf(self) -> np.ndarray:
        """The OTF on the n×n spatial grid, spacing :attr:`dx_m`, ρ = 0 at (n/2, n/2)."""
        return self._core.otf

    @property
    def dx_m(self) -> float:
        return self._core.dx_m

    @property
    def field_mas(self) -> float:
        """The PSF's period on the sky, λ/dx (mas)."""
        return rad_to_mas(self._core.field_rad)

    @property
    def tilt_variance_nm2(self) -> float:
        """The removed global Z-tilt variance, two axes (nm² of wavefront; 0 if kept)."""
        return self._core.tilt_variance_nm2


def spot_table(
    psds_nm2m2,
    dk: float,
    wavelengths_m,
    telescope: Telescope,
    *,
    subaperture: int | None = None,
    remove_tilt: bool = True,
    jitter_mas=None,
    window_mas: float | None = None,
    window_shape: str = "square",
) -> dict[str, np.ndarray]:
    """Strehl, FWHM and window energy for m PSDs (m×n×n) × the wavelengths, in parallel.

    Returns arrays of shape (m, n_bands): ``strehl``, ``fwhm_x_mas``, ``fwhm_y_mas``,
    ``fwhm_mas`` (their mean) and ``energy`` (NaN without ``window_mas``). ``jitter_mas``: an
    (m, 2) array of (σx, σy) or None. Defaults suit the NGS spot (tilt removed)."""
    if not isinstance(telescope, Telescope):
        raise bad("telescope", type(telescope).__name__, "a skycov.Telescope")
    psds = _psd("psds_nm2m2", psds_nm2m2, 3)
    bands = np.atleast_1d(np.asarray(wavelengths_m, dtype=float))
    for i, b in enumerate(bands):
        positive(f"wavelengths_m[{i}]", b, "m")
    jit = None
    if jitter_mas is not None:
        jit = np.ascontiguousarray(jitter_mas, dtype=float)
        if jit.shape != (psds.shape[0], 2):
            raise bad("jitter_mas", f"an array of shape {jit.shape}", f"must be ({psds.shape[0]}, 2)")
        jit = mas_to_rad(jit)
    win = None if window_mas is None else mas_to_rad(positive("window_mas", window_mas, "mas"))
    s, fx, fy, e = _core.spot_table(
        psds,
        positive("dk", dk, "1/m"),
        bands,
        telescope._core,
        _n_sub(subaperture),
        boolean("remove_tilt", remove_tilt),
        jit,
        win,
        _shape(window_shape),
    )
    fx, fy = rad_to_mas(fx), rad_to_mas(fy)
    return {"strehl": s, "fwhm_x_mas": fx, "fwhm_y_mas": fy, "fwhm_mas": 0.5 * (fx + fy), "energy": e}


#: the jitter table's nodes, mas per axis: 0 and 63 nodes geometric from 0.25 to 200 mas (dense
#: where the metrics vary fastest, the PSF core's scale λ/D ≈ 9–12 mas in H–K)
JITTER_NODES_MAS = np.concatenate([[0.0], np.geomspace(0.25, 200.0, 63)])


class JitterTable:
    """Strehl and energy in a centred square of side ``square_mas`` of a long exposure
    (:class:`LongExposure`) convolved with Gaussian jitter ellipses (σx, σy), tabulated once
    exactly (:meth:`LongExposure.jitter_grid`) on :data:`JITTER_NODES_MAS` × the same, and
    interpolated: bilinearly in (σx², σy²) of 1/metric². For a Gaussian core of rms s the Strehl
    is S₀/√((1 + σx²/s²)(1 + σy²/s²)) (the convolution of two Gaussians), whose 1/S² is exactly
    bilinear in (σx², σy²); measured on the HARMONI on-axis PSD this keeps the interpolation
    within 6e-5 in Strehl and 3e-5 in energy at H and K (linear interpolation in σ on the same
    nodes: 5e-4; tests/test_coverage_science.py pins it).

    Beyond the last node σ_m (200 mas, ≫ λ/D and any HARMONI spaxel), each axis is scaled by
    σ_m/σ: for σ ≫ the PSF's core and the window, only the OTF's zero frequency along that axis
    contributes and both metrics fall as 1/σ per axis (∫ exp(−2π²σ²f²) df = 1/(√(2π) σ)) — the
    asymptote, continuous at σ_m; no NaN. At σ_m the exact metrics are still 1–2 % below the
    asymptote (the Airy halo's second moment: 2.0 % in K, 1.5 % in H for the ELT), so far beyond
    the rule is low by that much — 1e-6 in absolute Strehl. (The OTF grid itself cannot hold jitters much
    beyond λ/(2π·dx), ~300 mas in H for HARMONI's grid: the Gaussian's Fourier transform would be
    sampled too coarsely, hence the rule rather than a longer grid.)
    """

    def __init__(self, exposure: LongExposure, *, square_mas: float, nodes_mas=None):
        if not isinstance(exposure, LongExposure):
            raise bad("exposure", type(exposure).__name__, "a skycov.psf.LongExposure")
        nodes = JITTER_NODES_MAS if nodes_mas is None else np.asarray(nodes_mas, dtype=float)
        if nodes.ndim != 1 or nodes.size < 2 or nodes[0] != 0.0 or np.any(np.diff(nodes) <= 0):
            raise bad("nodes_mas", nodes_mas, "an increasing list of at least 2 jitters starting at 0 mas")
        self.square_mas = positive("square_mas", square_mas, "mas")
        self.nodes_mas = nodes
        s, e = exposure.jitter_grid(nodes, nodes, square_mas=self.square_mas)
        #: exact tables [σy index, σx index]
        self.strehl_table, self.energy_table = np.asarray(s), np.asarray(e)
        if not (np.all(self.strehl_table > 0) and np.all(self.energy_table > 0)):
            raise ValueError("invalid exposure: a jitter table with a Strehl or energy ≤ 0 (PSF grid too coarse?)")
        self._u = nodes * nodes
        self._inv2 = (1.0 / self.strehl_table ** 2, 1.0 / self.energy_table ** 2)

    @property
    def sigma_max_mas(self) -> float:
        return float(self.nodes_mas[-1])

    def __call__(self, sigma_x_mas, sigma_y_mas) -> tuple[np.ndarray, np.ndarray]:
        """(Strehl, energy) for per-axis jitters (arrays, mas, finite ≥ 0)."""
        return self.evaluate(self.weights(sigma_x_mas, sigma_y_mas))

    def weights(self, sigma_x_mas, sigma_y_mas) -> tuple:
        """The interpolation weights of per-axis jitters (mas, finite ≥ 0) on this table's nodes:
        computed once, they serve every table on the same nodes (:meth:`evaluate`)."""
        sx = np.asarray(sigma_x_mas, dtype=float)
        sy = np.asarray(sigma_y_mas, dtype=float)
        if sx.shape != sy.shape:
            raise bad("sigma_y_mas", f"shape {sy.shape}", f"the shape of sigma_x_mas {sx.shape}")
        for key, v in (("sigma_x_mas", sx), ("sigma_y_mas", sy)):
            ok = np.isfinite(v) & (v >= 0)
            if not ok.all():
                i = int(np.argmax(~ok))
                raise bad(f"{key}[{i}]", v.flat[i], "a finite jitter ≥ 0 (mas)")
        m = self.sigma_max_mas
        cx, cy = np.minimum(sx, m), np.minimum(sy, m)
        # the 1/σ asymptote per axis beyond the last node (1 inside the grid)
        scale = (cx / np.maximum(sx, 1e-300)) * (cy / np.maximum(sy, 1e-300))
        scale = np.where((sx > m) | (sy > m), scale, 1.0)
        u = self._u
        ux, uy = cx * cx, cy * cy
        i = np.clip(np.searchsorted(u, ux, side="right") - 1, 0, u.size - 2)
        j = np.clip(np.searchsorted(u, uy, side="right") - 1, 0, u.size - 2)
        tx = (ux - u[i]) / (u[i + 1] - u[i])
        ty = (uy - u[j]) / (u[j + 1] - u[j])
        return self.nodes_mas, i, j, tx, ty, scale

    def evaluate(self, weights) -> tuple[np.ndarray, np.ndarray]:
        """(Strehl, energy) from :meth:`weights` of a table on the same nodes."""
        nodes, i, j, tx, ty, scale = weights
        if nodes is not self.nodes_mas and not np.array_equal(nodes, self.nodes_mas):
            raise bad("weights", "weights of other nodes", "weights of a table on the same jitter nodes")
        k = j * self._u.size + i  # flat index of the lower-left node
        n = self._u.size
        w00, w01, w10, w11 = (1 - ty) * (1 - tx), (1 - ty) * tx, ty * (1 - tx), ty * tx
        out = []
        for f in self._inv2:
            f = f.ravel()
            v = w00 * f[k] + w01 * f[k + 1] + w10 * f[k + n] + w11 * f[k + n + 1]
            out.append(scale / np.sqrt(v))
        return out[0], out[1]
