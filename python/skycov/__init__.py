"""skycov — a Rust-accelerated sky-coverage engine for laser-assisted adaptive optics.

Quick start::

    import skycov
    atm = skycov.Atmosphere.eso_median()
    tel = skycov.Telescope.elt()
    C = skycov.zernike_covariance(atm, tel, modes=[2, 3], directions_a=[(0, 0)],
                                  directions_b=[(30, 0), (0, 45)])   # m² OPD, arcsec

Units and conventions: docs/conventions.md.
"""

from . import control, fourier, photometry, psd, psf, zernike
from ._core import __version__
from .asterism import AsterismResult, evaluate_asterism, evaluate_asterisms
from .atmosphere import Atmosphere, Telescope
from .catalogue import Catalogue
from .covariance import CovarianceTable, tilt_anisoplanatism_mas, zernike_covariance
from .coverage import CoverageResult, run_coverage
from .simulate import simulate_asterism
from .system import (
                     HighOrderLoopConfig,
                     LoopConfig,
                     LowOrderWFS,
                     NgsSpot,
                     Pickoff,
                     Reconstruction,
                     ScienceConfig,
                     System,
)
from .wfs import slope_matrix, valid_subapertures

__all__ = [
    "AsterismResult",
    "Atmosphere",
    "Catalogue",
    "CoverageResult",
    "CovarianceTable",
    "HighOrderLoopConfig",
    "LoopConfig",
    "LowOrderWFS",
    "NgsSpot",
    "Pickoff",
    "Reconstruction",
    "ScienceConfig",
    "System",
    "Telescope",
    "__version__",
    "control",
    "evaluate_asterism",
    "evaluate_asterisms",
    "fourier",
    "photometry",
    "psd",
    "psf",
    "run_coverage",
    "simulate_asterism",
    "slope_matrix",
    "tilt_anisoplanatism_mas",
    "valid_subapertures",
    "zernike",
    "zernike_covariance",
]
