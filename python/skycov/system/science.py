"""The science target's image (``[science]``, issue #11): the bands and the spaxel in which a
coverage run reports the Strehl ratio and the ensquared energy of each field, the science PSF
being the high-order loop's long exposure convolved with the field's residual LO jitter.

- :class:`ScienceConfig` — the ``[science]`` section: ``bands`` (default H, K; pivot wavelengths
  of the photometric table, :func:`skycov.photometry.band_wavelength_m`, as ``skycov psf``) and
  ``spaxel_mas`` (side of the square spaxel of the ensquared energy, default 10 mas).
- :func:`tabulate` — per band a :class:`skycov.psf.JitterTable` of the Fourier HO residual PSD
  in the science direction, tilt kept (the LGS loop does not sense tilt: the LO jitter ellipse is
  what is left of it), computed once per system and direction (:meth:`skycov.System.science_table`).
- :func:`direct` — the same metrics and the FWHM of one jitter ellipse by a direct long exposure
  (:func:`skycov.evaluate_asterism`).

HARMONI's spaxel scales are 4×4, 10×10, 20×20 and 30×60 mas (ESO HARMONI instrument page,
https://elt.eso.org/instrument/HARMONI/, and Thatte et al. 2016, Proc. SPIE 9908); the 30×60 mas
scale is rectangular, so a square window of 60 mas (or 30) only brackets it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import photometry
from .._validate import bad, number

#: HARMONI's square spaxel scales, mas (sources above; the coarsest, 30×60 mas, is not square)
HARMONI_SPAXELS_MAS = (4.0, 10.0, 20.0)
#: the science bands a coverage run may report: single bands of the photometric table with a
#: science PSF (the wide LO band "IK" is no science band)
SCIENCE_BANDS = tuple(b for b in photometry.BANDS)
#: the widest spaxel accepted, mas: beyond 1″ the ensquared energy is no AO figure of merit
MAX_SPAXEL_MAS = 1000.0


@dataclass(frozen=True)
class ScienceConfig:
    """The ``[science]`` section, validated on construction (key ``science.<field>``)."""

    bands: tuple = ("H", "K")
    spaxel_mas: float = 10.0

    def __post_init__(self):
        put = object.__setattr__
        b = self.bands
        if isinstance(b, str | bytes | dict) or not hasattr(b, "__len__") or not 1 <= len(b) <= len(SCIENCE_BANDS):
            raise bad("science.bands", b, f"a list of 1 … {len(SCIENCE_BANDS)} bands among "
                      f"{', '.join(SCIENCE_BANDS)}, e.g. [\"H\", \"K\"]")
        names = []
        for i, v in enumerate(b):
            try:
                name = photometry.band_name(v)
            except ValueError:
                name = None
            if name not in SCIENCE_BANDS:
                raise bad(f"science.bands[{i}]", v, f"one of {', '.join(SCIENCE_BANDS)}")
            if name in names:
                raise bad(f"science.bands[{i}]", v, "each band once")
            names.append(name)
        put(self, "bands", tuple(names))
        put(self, "spaxel_mas", number("science.spaxel_mas", self.spaxel_mas, lo=0.0, lo_open=True,
                                       hi=MAX_SPAXEL_MAS, unit="mas (HARMONI's square spaxels: 4, 10, 20)"))

    def validate(self) -> None:
        """Checked on construction (the other sections' idiom)."""


def column_names(config: ScienceConfig) -> list[str]:
    """The fields-table columns of the science metrics: ``strehl_<band>``, ``ee_<band>`` per band."""
    return [f"{m}_{b}" for b in config.bands for m in ("strehl", "ee")]


def _psd(system, direction):
    from .. import fourier

    x, y = direction
    return fourier.residual_psd(system.high_order_loop(), system.atmosphere, system.telescope, (x, y),
                                **system.psd_grid())


class ScienceTables(dict):
    """{band: :class:`skycov.psf.JitterTable`}, with ``psd`` (n×n total residual PSD, nm²·m²) and
    ``dk`` (1/m) they come from."""

    psd = None
    dk = None


def tabulate(system, direction=(0.0, 0.0)) -> ScienceTables:
    """{band: :class:`skycov.psf.JitterTable`} of the science PSF in ``direction`` (arcsec) with
    the spaxel of ``system.science``."""
    from .. import psf

    out = ScienceTables()
    cached = getattr(system, "_on_axis_psd", None) if tuple(direction) == (0.0, 0.0) else None
    if cached is not None:  # the Fourier spot table's on-axis PSD (same loop, grid and direction)
        out.psd, out.dk = cached
        system._on_axis_psd = None
    else:
        p = _psd(system, direction)
        out.psd, out.dk = np.asarray(p.total), float(p.dk)
    for band in system.science.bands:
        e = psf.LongExposure(out.psd, out.dk, photometry.band_wavelength_m(band), system.telescope)
        out[band] = psf.JitterTable(e, square_mas=system.science.spaxel_mas)
    return out


def columns(system, jitter_x_mas, jitter_y_mas, direction=(0.0, 0.0)) -> dict[str, np.ndarray]:
    """The science columns {strehl_<band>, ee_<band>} for per-axis jitters (mas): interpolated in
    the system's tables. Every field has a jitter (an invalid field its open-loop one), so every
    field has its metrics: no NaN."""
    tables = system.science_table(direction)
    out = {}
    w = tables[system.science.bands[0]].weights(jitter_x_mas, jitter_y_mas)  # the bands share the nodes
    for band in system.science.bands:
        s, e = tables[band].evaluate(w)
        out[f"strehl_{band}"] = s
        out[f"ee_{band}"] = e
    return out


def direct(system, jitter_x_mas: float, jitter_y_mas: float, direction=(0.0, 0.0)) -> dict:
    """{band: {strehl, ee, fwhm_mas}} of one jitter ellipse by a direct long exposure (not the
    interpolation): what :func:`skycov.evaluate_asterism` reports, the PSD of ``direction`` cached
    with the system's science table. A jitter beyond the table's last node (200 mas, where the
    OTF grid no longer holds the jitter: :class:`skycov.psf.JitterTable`) gets the table's
    asymptotic Strehl and energy and a NaN FWHM."""
    from .. import psf

    tables = system.science_table(direction)
    out = {}
    jit = (float(jitter_x_mas), float(jitter_y_mas))
    if not all(math.isfinite(v) and v >= 0 for v in jit):
        raise bad("jitter_mas", jit, "finite per-axis jitters ≥ 0 (mas)")
    if max(jit) > psf.JITTER_NODES_MAS[-1]:
        return {b: {"strehl": float(tables[b](*jit)[0]), "ee": float(tables[b](*jit)[1]), "fwhm_mas": math.nan}
                for b in system.science.bands}
    for band in system.science.bands:
        e = psf.LongExposure(tables.psd, tables.dk, photometry.band_wavelength_m(band), system.telescope,
                             jitter_mas=jit)
        out[band] = {"strehl": float(e.strehl), "ee": float(e.encircled_energy(system.science.spaxel_mas, "square")),
                     "fwhm_mas": float(e.fwhm_mas)}
    return out
