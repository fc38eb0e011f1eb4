"""Photometry of natural guide stars: magnitudes ↔ detected photo-electrons per second.

Bands: V, R, I (Bessell 1990 curves), J, H, K (2MASS; K means Ks and "Ks" is accepted as an
alias everywhere) and the wide band ``"IK"`` = I + J + H + K, the seed paper's tilt sensing
"from I to K".

Zero points (``data/photometric_zero_points.csv``, provenance in its first line)
--------------------------------------------------------------------------------
Adopted columns: ``SYN_Vega_ph_s_m2`` (Vega system, Vega = 0 mag in every band) and
``SYN_AB_ph_s_m2`` (AB system, 3631 Jy = 0 mag), with pivot wavelengths from
``SYN_lambda_pivot_um``. They were computed by integrating the CALSPEC Vega spectrum
(alpha_lyr_stis_011), or a flat 3631 Jy source, over the published filter curves, so they are
reproducible and mutually consistent. The other columns of the file (Bessell et al. 1998,
Cohen et al. 2003, MAOS) are quoted from memory and marked VERIFY there; they are kept only
for comparison and are not used here. A zero point is the photon rate of a 0-mag source above
the atmosphere, integrated over the peak-normalised band, in photons s⁻¹ m⁻².

Extinction convention
---------------------
Catalogue magnitudes are above the atmosphere, so a star seen through ``airmass`` X loses
``k·X`` magnitudes (counted from airmass 0, not relative to zenith): the photon rate scales as
10^(−0.4·k·X). Sky surface brightness is measured at the site, so it gets no extinction.

Units: areas in m² (or any astropy area Quantity), pixel areas in arcsec² (or any solid-angle
Quantity), rates in photo-electrons s⁻¹ (photons × throughput × QE).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping

import numpy as np

from ._data import data_path, read_table
from ._validate import number, positive

BANDS = ("V", "R", "I", "J", "H", "K")
WIDE_BAND = "IK"
#: The single bands summed in the wide band ``"IK"``.
WIDE_BAND_MEMBERS = ("I", "J", "H", "K")
MAG_SYSTEMS = ("vega", "ab")

_FILE = "photometric_zero_points.csv"
_ALIASES = {**{b: b for b in BANDS}, "Ks": "K", WIDE_BAND: WIDE_BAND}
_ALLOWED = "one of V, R, I, J, H, K, Ks, IK"
_FILE_BAND = {"K": "Ks"}  # the table names the 2MASS band "Ks"

# Atmospheric extinction, mag per airmass, for Cerro Paranal, used for Armazones (about 20 km
# away, some 400 m higher, so if anything slightly clearer) until values for that site are published.
# - V, R, I: FORS1 photometric nights 2000-2001, Patat 2003, A&A 400, 1183, Appendix A
#   Table A.1 (bi-monthly V 0.09-0.11, R 0.07, I 0.05). Patat et al. 2011, A&A 527, A91 derive
#   the spectroscopic Paranal extinction curve with 0.01 mag/airmass accuracy; its broad-band
#   values were not re-checked here (VERIFY against its tables).
# - J, H, Ks: the coefficients adopted by ESO's HAWK-I (Paranal) QC zero-point trending
#   (eso.org/qc/HAWKI/qc/zpoint_qc1.html: J 0.098, H 0.039, Ks 0.065). Lombardi et al. 2011,
#   A&A 528, A43 (ISAAC 2000-2004) find < 0.1 mag/airmass in J, H, Ks, consistent; their
#   per-band medians were not re-checked here (VERIFY). J varies with precipitable water vapour.
_EXTINCTION = {"V": 0.11, "R": 0.07, "I": 0.05, "J": 0.098, "H": 0.039, "K": 0.065}


@functools.lru_cache(maxsize=1)
def _table() -> dict[str, dict[str, float]]:
    """Adopted columns of the bundled zero-point table, by canonical band name."""
    rows = {r["band"]: r for r in read_table(data_path(_FILE))}
    cols = ("SYN_Vega_ph_s_m2", "SYN_AB_ph_s_m2", "SYN_lambda_pivot_um", "SYN_Weff_um", "SYN_AB_minus_Vega_mag")
    return {b: {c: float(rows[_FILE_BAND.get(b, b)][c]) for c in cols} for b in BANDS}


def band_name(band) -> str:
    """Canonical band name ("Ks" → "K"), or ValueError."""
    if isinstance(band, str) and band in _ALIASES:
        return _ALIASES[band]
    raise ValueError(f"invalid band = {band!r}: {_ALLOWED}")


def _single_band(band) -> str:
    b = band_name(band)
    if b == WIDE_BAND:
        raise ValueError(f"invalid band = {band!r}: this function needs a single band (V, R, I, J, H, K, Ks), not IK")
    return b


def _members(band: str) -> tuple[str, ...]:
    return WIDE_BAND_MEMBERS if band == WIDE_BAND else (band,)


def _mag_system(mag_system) -> str:
    key = mag_system.lower() if isinstance(mag_system, str) else mag_system
    if key not in MAG_SYSTEMS:
        raise ValueError(f"invalid mag_system = {mag_system!r}: one of 'vega', 'ab'")
    return key


def zero_point(band: str, mag_system: str = "vega") -> float:
    """Photons s⁻¹ m⁻² of a 0-mag source above the atmosphere, integrated over ``band``.

    ``mag_system`` is "vega" (column ``SYN_Vega_ph_s_m2``) or "ab" (``SYN_AB_ph_s_m2``). For
    "IK" the zero point is the sum over I, J, H and K (a source of 0 mag in all four)."""
    b, col = band_name(band), f"SYN_{'Vega' if _mag_system(mag_system) == 'vega' else 'AB'}_ph_s_m2"
    return math.fsum(_table()[m][col] for m in _members(b))


def band_wavelength_m(band: str) -> float:
    """Pivot wavelength of ``band`` in metres (column ``SYN_lambda_pivot_um``).

    For "IK": the mean of the I, J, H, K pivots weighted by the photons each band receives from
    a source of 0 Vega magnitude in all four bands (weights = the Vega zero points), i.e. the
    photon-weighted wavelength of a Vega-coloured (zero-colour) star."""
    b = band_name(band)
    t = _table()
    if b != WIDE_BAND:
        return t[b]["SYN_lambda_pivot_um"] / 1e6
    w = [t[m]["SYN_Vega_ph_s_m2"] for m in WIDE_BAND_MEMBERS]
    lam = [t[m]["SYN_lambda_pivot_um"] for m in WIDE_BAND_MEMBERS]
    return math.fsum(wi * li for wi, li in zip(w, lam, strict=True)) / math.fsum(w) / 1e6


def extinction(band: str) -> float:
    """Atmospheric extinction coefficient of a single band, mag per airmass (Paranal values,
    sources in the module source). "IK" has no single coefficient: each member band uses its own."""
    return _EXTINCTION[_single_band(band)]


# ---------------------------------------------------------------- validation helpers


def _describe(arr: np.ndarray, bad: np.ndarray):
    """The first offending value of an array (or the scalar itself), for error messages."""
    return float(arr[bad].flat[0]) if arr.ndim else float(arr)


def _finite_array(name: str, value) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"invalid {name} = {value!r}: expected a number or an array of numbers") from None
    bad = ~np.isfinite(arr)
    if np.any(bad):
        raise ValueError(f"invalid {name} = {_describe(arr, bad)!r}: must be finite")
    return arr


def _quantity_value(name: str, value, unit: str, what: str) -> float:
    """A positive finite scalar, from a plain number (taken in ``unit``) or an astropy Quantity."""
    if hasattr(value, "unit"):  # astropy Quantity: convert, whatever the unit
        from astropy import units as u

        try:
            value = value.to_value(u.Unit(unit))
        except u.UnitConversionError:
            raise ValueError(f"invalid {name} = {value!r}: expected {what}") from None
    return positive(name, value, unit=f"({unit}, or an astropy Quantity)")


def _per_band(name: str, value, band: str):
    """``value`` itself, or ``value[band]`` when it is a per-band dict (keys may say "Ks")."""
    if not isinstance(value, Mapping):
        return value
    found = [v for k, v in value.items() if band_name(k) == band]
    if len(found) != 1:
        have = ", ".join(map(str, value)) or "none"
        raise ValueError(f"invalid {name}: needs exactly one entry for band {band!r} (given: {have})")
    return found[0]


def _fraction(name: str, value) -> float:
    return number(name, value, lo=0.0, lo_open=True, hi=1.0)


def _airmass(value) -> float:
    return number("airmass", value, lo=1.0, unit="(1 = zenith)")


def _extinction_of(value, band: str) -> float:
    """k in mag/airmass: the tabulated value when None, else a finite number ≥ 0 (or a dict)."""
    value = _per_band("extinction_mag_per_airmass", value, band)
    if value is None:
        return _EXTINCTION[band]
    return number("extinction_mag_per_airmass", value, lo=0.0, unit="mag per airmass")


def _mags_by_band(name: str, mag, band: str) -> dict[str, np.ndarray]:
    """Magnitude arrays for each member band of ``band`` ("IK" needs a dict of I, J, H, K)."""
    if band != WIDE_BAND:
        if isinstance(mag, Mapping):
            mag = _per_band(name, mag, band)
        return {band: _finite_array(name, mag)}
    if not isinstance(mag, Mapping):
        raise ValueError(f"invalid {name} = {mag!r}: band IK needs a dict of magnitudes for I, J, H and K (Ks)")
    for k in mag:
        band_name(k)  # unknown keys are an error, not silently ignored
    out = {}
    for m in WIDE_BAND_MEMBERS:
        given = [k for k in mag if band_name(k) == m]
        if len(given) != 1:
            raise ValueError(f"invalid {name}: band IK needs magnitudes for I, J, H and K; band {m!r} is "
                             f"{'missing' if not given else 'given twice'} (given: {', '.join(map(str, mag))})")
        out[m] = _finite_array(f"{name}[{given[0]!r}]", mag[given[0]])
    return out


def _detected(mags: dict[str, np.ndarray], atten_mag: dict[str, float], area: float, throughput, qe,
              mag_system: str) -> float | np.ndarray:
    """Σ over bands of zero point · 10^(−0.4·(m + attenuation)) · area · throughput · qe."""
    total = 0.0
    for b, m in mags.items():
        t = _fraction("throughput", _per_band("throughput", throughput, b))
        q = _fraction("qe", _per_band("qe", qe, b))
        total = total + zero_point(b, mag_system) * 10.0 ** (-0.4 * (m + atten_mag[b])) * (area * t * q)
    total = np.asarray(total, dtype=float)
    return float(total) if total.ndim == 0 else total


# ---------------------------------------------------------------- public functions


def photons_per_second(mag, band: str, *, area_m2, throughput=1.0, qe=1.0, airmass=1.0,
                       extinction_mag_per_airmass=None, mag_system: str = "vega"):
    """Detected photo-electrons per second from a star of magnitude ``mag`` in ``band``.

    rate = zero_point · 10^(−0.4·(mag + k·airmass)) · area_m2 · throughput · qe, with ``mag``
    above the atmosphere and k in mag per airmass (``None``: :func:`extinction`; 0 switches
    extinction off). Vectorised over ``mag``: a scalar gives a float, an array an array.

    For ``band="IK"`` give ``mag`` as a dict {band: magnitude or array} with I, J, H and K
    (or Ks); each band uses its own zero point and extinction and the rates are summed.
    ``throughput``, ``qe`` and ``extinction_mag_per_airmass`` may then be dicts per band.
    ``area_m2`` is the collecting area (m², or an astropy Quantity in any area unit).
    """
    b, system = band_name(band), _mag_system(mag_system)
    area = _quantity_value("area_m2", area_m2, "m2", "an area, e.g. in m2")
    x = _airmass(airmass)
    mags = _mags_by_band("mag", mag, b)
    atten = {m: _extinction_of(extinction_mag_per_airmass, m) * x for m in mags}
    return _detected(mags, atten, area, throughput, qe, system)


def magnitude_for_photons(photons_per_s, band: str, *, area_m2, throughput=1.0, qe=1.0, airmass=1.0,
                          extinction_mag_per_airmass=None, mag_system: str = "vega"):
    """Magnitude (above the atmosphere) giving ``photons_per_s`` detected photo-electrons per
    second: the exact inverse of :func:`photons_per_second` for a single band (not "IK", whose
    rate depends on the star's colours). Vectorised; rates must be finite and > 0."""
    b, system = _single_band(band), _mag_system(mag_system)
    rate = _finite_array("photons_per_s", photons_per_s)
    if np.any(rate <= 0):
        raise ValueError(f"invalid photons_per_s = {_describe(rate, rate <= 0)!r}: must be > 0 photons/s")
    area = _quantity_value("area_m2", area_m2, "m2", "an area, e.g. in m2")
    t = _fraction("throughput", _per_band("throughput", throughput, b))
    q = _fraction("qe", _per_band("qe", qe, b))
    k = _extinction_of(extinction_mag_per_airmass, b)
    x = _airmass(airmass)
    mag = -2.5 * np.log10(rate / (zero_point(b, system) * (area * t * q))) - k * x
    return float(mag) if mag.ndim == 0 else mag


def sky_photons_per_second(sky_mag_per_arcsec2, band: str, *, pixel_area_arcsec2, area_m2, throughput=1.0, qe=1.0,
                           mag_system: str = "vega"):
    """Sky background photo-electrons per second in one pixel.

    rate = zero_point · 10^(−0.4·μ) · pixel_area_arcsec2 · area_m2 · throughput · qe, with μ the
    sky surface brightness in mag arcsec⁻² as measured at the site (hence no extinction).
    ``pixel_area_arcsec2`` may be an astropy Quantity in any solid-angle unit. Vectorised over
    μ; "IK" takes a dict of μ for I, J, H, K like :func:`photons_per_second`."""
    b, system = band_name(band), _mag_system(mag_system)
    omega = _quantity_value("pixel_area_arcsec2", pixel_area_arcsec2, "arcsec2", "a solid angle, e.g. in arcsec2")
    area = _quantity_value("area_m2", area_m2, "m2", "an area, e.g. in m2")
    mus = _mags_by_band("sky_mag_per_arcsec2", sky_mag_per_arcsec2, b)
    return _detected(mus, dict.fromkeys(mus, 0.0), area * omega, throughput, qe, system)
