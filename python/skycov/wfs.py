"""Shack-Hartmann measurement model (seed §2.2).

The Zernike-to-average-slope matrix D is dimensionless, in normalised pupil units: a
coefficient a (m of OPD) produces the angle D·a/R radians with R = D_tel/2, so the full-aperture
tilt gain is γ_T = 2. Sub-apertures tile the pupil's bounding square in N×N; those whose
illuminated fraction of the annulus (obstruction ε) reaches ``fill_threshold`` are valid.
Rows of D: the x-slopes of the valid sub-apertures, then their y-slopes, both in row-major
(iy, ix) order, iy = 0 at y = −R.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from . import _core
from ._validate import noll_modes
from .telescope import Telescope


def _n_sub(n) -> int:
    if isinstance(n, bool) or not float(n).is_integer() or int(n) < 1:
        raise ValueError(f"invalid n_subapertures = {n!r}: a whole number ≥ 1 (N for an N×N lenslet array)")
    return int(n)


def slope_matrix(tel: Telescope, n_subapertures: int, modes: Iterable[int] = (2, 3),
                 fill_threshold: float = 0.5) -> np.ndarray:
    """D, shape (2·n_valid, n_modes)."""
    d, _ = _core.slope_matrix(_n_sub(n_subapertures), tel.obstruction, float(fill_threshold), noll_modes(modes))
    return d


def valid_subapertures(tel: Telescope, n_subapertures: int, fill_threshold: float = 0.5) -> np.ndarray:
    """Structured array of the valid sub-apertures: ix, iy, x, y (centre, normalised units), fill."""
    _, subs = _core.slope_matrix(_n_sub(n_subapertures), tel.obstruction, float(fill_threshold), [2])
    out = np.zeros(len(subs), dtype=[("ix", "i4"), ("iy", "i4"), ("x", "f8"), ("y", "f8"), ("fill", "f8")])
    for name, col in zip(out.dtype.names, subs.T, strict=True):
        out[name] = col
    return out
