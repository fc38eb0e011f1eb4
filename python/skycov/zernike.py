"""Zernike polynomials, Noll (1976) indexing: j = 1 piston, 2 = tip (2ρ cos θ, x), 3 = tilt
(2ρ sin θ, y); unit rms over the full unit disk; even j ↔ cos mθ, odd j ↔ sin mθ."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from . import _core
from ._validate import noll_modes


def noll_to_nm(j: int) -> tuple[int, int]:
    """(n, m) of Noll index j (m ≥ 0)."""
    return _core.noll_to_nm(noll_modes([j])[0])


def nm_to_noll(n: int, m: int, sine: bool = False) -> int:
    """Noll index of (n, m); ``sine`` picks the sin mθ member of an m > 0 pair."""
    if n < 0 or m < 0:
        raise ValueError(f"invalid (n, m) = ({n}, {m}): both must be ≥ 0")
    return _core.nm_to_noll(int(n), int(m), bool(sine))


def radial(n: int, m: int, rho) -> np.ndarray:
    """Radial polynomial R_n^m(ρ)."""
    if n < 0 or m < 0:
        raise ValueError(f"invalid (n, m) = ({n}, {m}): both must be ≥ 0")
    return _core.zernike_radial(int(n), int(m), np.ascontiguousarray(np.ravel(rho), dtype=float))


def grid(modes: Iterable[int], n_pix: int, obstruction: float = 0.0) -> np.ndarray:
    """Modes sampled at pixel centres of an n_pix×n_pix grid over [−1, 1]², zero outside the
    annulus: array (n_modes, n_pix, n_pix), axis 1 = y, axis 2 = x."""
    return _core.zernike_grid(noll_modes(modes), int(n_pix), float(obstruction))


def fourier_transform(j: int, f_per_m, phi_rad, diameter_m: float) -> np.ndarray:
    """Pupil transform M_j(f) = (1/πR²)∫ Z_j(r/R) e^{−2πi f·r} d²r (complex), so that
    a_j = ∫ φ̂(f) M_j*(f) d²f [Noll 1976, eq. 8]."""
    f = np.ascontiguousarray(np.ravel(f_per_m), dtype=float)
    p = np.ascontiguousarray(np.ravel(phi_rad), dtype=float)
    return _core.zernike_ft(noll_modes([j])[0], f, p, float(diameter_m))
