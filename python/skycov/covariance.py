"""Spatio-angular covariance of Zernike coefficients (metres² of OPD).

One definition, two evaluators (docs/conventions.md, crates/skycov-core/src/covariance.rs):
``method="exact"`` integrates the radial functions by quadrature for every separation
(relative accuracy ≲ 1e-7 of √(C_ii C_jj)); :class:`CovarianceTable` samples them once per
system over separations and interpolates (error ≤ 1e-4 of √(C_ii C_jj), measured in
docs/validation.md) for the millions of look-ups of a coverage run.

Layout: rows are direction-major over ``directions_a`` and mode-minor, columns likewise over
``directions_b``; directions are (x, y) in arcsec. Convert a coefficient to phase at λ with
2π/λ, a tilt coefficient to an angle with 4a/D.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING

import numpy as np

from . import _core
from ._validate import noll_modes
from .units import RAD_TO_ARCSEC, tilt_mas_per_m

if TYPE_CHECKING:  # the atmosphere uses this module for its Z-tilt: no import at run time
    from .atmosphere import Atmosphere
    from .telescope import Telescope

INF = float("inf")


def _directions(name: str, dirs) -> list[float]:
    arr = np.asarray(dirs, dtype=float)
    if arr.ndim == 1 and arr.size == 2:
        arr = arr.reshape(1, 2)
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] == 0:
        raise ValueError(f"invalid {name}: expected a non-empty list of (x, y) pairs in arcsec, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"invalid {name}: directions must be finite numbers (arcsec)")
    return (arr / RAD_TO_ARCSEC).ravel().tolist()


def _height(name: str, h) -> float:
    h = float(h)
    if math.isnan(h) or h <= 0:
        raise ValueError(f"invalid {name} = {h}: a source height > 0 m, or inf for natural stars")
    return h


def zernike_covariance(
    atm: Atmosphere,
    tel: Telescope,
    modes: Iterable[int],
    directions_a: Sequence,
    directions_b: Sequence,
    source_height_m: float = INF,
    source_height_b_m: float | None = None,
    *,
    method: str = "exact",
) -> np.ndarray:
    """Covariance ⟨a_i(α) a_j(β)⟩ (m² OPD) of Zernike coefficients between directions.

    ``source_height_m`` is the height of the sources on side a (inf: stars; e.g. 90e3 for a
    sodium LGS); ``source_height_b_m`` that of side b (default: the same). ``method`` is
    ``"exact"`` (quadrature) or ``"table"`` (builds a :class:`CovarianceTable` spanning the
    largest separation asked for).
    """
    modes = noll_modes(modes)
    da = _directions("directions_a", directions_a)
    db = _directions("directions_b", directions_b)
    ha = _height("source_height_m", source_height_m)
    hb = ha if source_height_b_m is None else _height("source_height_b_m", source_height_b_m)
    if method == "exact":
        return _core.zernike_covariance_exact(atm._core, tel._core, modes, da, db, ha, hb)
    if method == "table":
        a = np.reshape(da, (-1, 2))
        b = np.reshape(db, (-1, 2))
        smax = float(np.max(np.hypot(*(b[None, :, :] - a[:, None, :]).transpose(2, 0, 1))))
        table = CovarianceTable(atm, tel, modes, max_separation_arcsec=max(smax * RAD_TO_ARCSEC, 1.0),
                                source_height_m=ha, source_height_b_m=hb)
        return table.matrix(directions_a, directions_b)
    raise ValueError(f"invalid method = {method!r}: 'exact' or 'table'")


class CovarianceTable:
    """Radial covariance functions of one system, tabulated over separation.

    Build once (profile, telescope, modes and source heights fixed), then evaluate matrices or
    batches of blocks cheaply. ``max_separation_arcsec`` bounds the separations it serves
    (default 240″, the diameter of a 2′ technical field); a larger one raises ``ValueError``.
    """

    def __init__(
        self,
        atm: Atmosphere,
        tel: Telescope,
        modes: Iterable[int] = (2, 3),
        max_separation_arcsec: float = 240.0,
        source_height_m: float = INF,
        source_height_b_m: float | None = None,
        n_nodes: int | None = None,
    ):
        self.modes = noll_modes(modes)
        ha = _height("source_height_m", source_height_m)
        hb = ha if source_height_b_m is None else _height("source_height_b_m", source_height_b_m)
        smax = float(max_separation_arcsec)
        if not (math.isfinite(smax) and smax > 0):
            raise ValueError(f"invalid max_separation_arcsec = {smax}: a finite angle > 0")
        if n_nodes is not None and int(n_nodes) < 2:
            raise ValueError(f"invalid n_nodes = {n_nodes}: at least 2 table nodes")
        self._core = _core.CovarianceTable(atm._core, tel._core, self.modes, smax / RAD_TO_ARCSEC, ha, hb,
                                           None if n_nodes is None else int(n_nodes))
        self.telescope = tel
        self.atmosphere = atm

    @property
    def max_separation_arcsec(self) -> float:
        return self._core.max_separation_rad * RAD_TO_ARCSEC

    @property
    def n_nodes(self) -> int:
        return self._core.n_nodes

    def matrix(self, directions_a: Sequence, directions_b: Sequence) -> np.ndarray:
        """Covariance matrix with the layout of :func:`zernike_covariance`."""
        return self._core.matrix(_directions("directions_a", directions_a), _directions("directions_b", directions_b))

    def blocks(self, dx_arcsec, dy_arcsec) -> np.ndarray:
        """Blocks C(θ_b − θ_a = (dx, dy)) for arrays of separation vectors (arcsec):
        array (N, n_modes, n_modes), row = mode on side a. Runs in parallel without the GIL."""
        dx = np.ascontiguousarray(np.ravel(dx_arcsec), dtype=float) / RAD_TO_ARCSEC
        dy = np.ascontiguousarray(np.ravel(dy_arcsec), dtype=float) / RAD_TO_ARCSEC
        if dx.shape != dy.shape:
            raise ValueError(f"invalid dy_arcsec: {dy.size} values, dx_arcsec has {dx.size}")
        return self._core.blocks(dx, dy)


def tilt_anisoplanatism_mas(atm: Atmosphere, tel: Telescope, separation_arcsec: float) -> tuple[float, float]:
    """Tilt error (mas rms per axis: parallel, perpendicular to the separation) of correcting
    the science direction with the Z-tilt measured, noise-free, on one star at that separation:
    σ² = 2 (C(0) − C(θ)) per axis."""
    s = float(separation_arcsec)
    c0 = zernike_covariance(atm, tel, [2, 3], [(0.0, 0.0)], [(0.0, 0.0)])
    cs = zernike_covariance(atm, tel, [2, 3], [(0.0, 0.0)], [(s, 0.0)])
    scale = tilt_mas_per_m(tel.diameter_m)
    par = math.sqrt(max(2.0 * (c0[0, 0] - cs[0, 0]), 0.0)) * scale
    perp = math.sqrt(max(2.0 * (c0[1, 1] - cs[1, 1]), 0.0)) * scale
    return par, perp
