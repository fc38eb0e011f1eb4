"""Units and angle conversions, in one place (docs/conventions.md).

Angles on sky are arcsec at the API and radians inside the core; tip/tilt is reported in mas of
image motion per axis, from a Zernike tilt coefficient a (m of OPD) as the angle 4a/D
[Noll 1976: Z2 = 2·(2x/D), so a wavefront slope of 4a/D].
"""

from __future__ import annotations

import math

#: reference wavelength of r0 and of the phase spectra (m)
LAMBDA_REF_M = 500e-9
RAD_TO_ARCSEC = 180.0 / math.pi * 3600.0
RAD_TO_MAS = RAD_TO_ARCSEC * 1e3


def arcsec_to_rad(x):
    """Arcsec → rad (scalars or arrays)."""
    return x / RAD_TO_ARCSEC


def rad_to_arcsec(x):
    return x * RAD_TO_ARCSEC


def mas_to_rad(x):
    return x / RAD_TO_MAS


def rad_to_mas(x):
    return x * RAD_TO_MAS


def tilt_mas_per_m(diameter_m: float) -> float:
    """mas of image motion per m of Zernike tilt coefficient: 4/D in rad, in mas."""
    return 4.0 / diameter_m * RAD_TO_MAS


def tilt_rms_mas(variance_m2: float, diameter_m: float) -> float:
    """Rms image motion per axis (mas) of a Zernike tilt coefficient of variance ``variance_m2``."""
    return 4.0 * math.sqrt(variance_m2) / diameter_m * RAD_TO_MAS


def one_axis_rms(var_x, var_y):
    """One-axis rms √((σx² + σy²)/2) of per-axis variances (the jitter convention of
    docs/conventions.md; scalars or arrays, in the variances' unit squared-rooted)."""
    if isinstance(var_x, (int, float)) and isinstance(var_y, (int, float)):
        return math.sqrt(0.5 * (var_x + var_y))
    import numpy as np

    return np.sqrt(0.5 * (var_x + var_y))
