"""Real star catalogues for coverage runs: FITS, VOTable, ECSV, CSV (astropy) and parquet
(pyarrow), with column mapping, for one pointing or a list of pointings.

    cat = skycov.Catalogue.read("field.vot", preset="2mass")
    res = skycov.run_coverage(system, catalogue=cat, pointings=[(150.1, 2.2), (150.3, 2.4)])
    cat.report        # rows read, rows dropped and why

Column conventions (``preset=``):

- ``"2mass"`` — 2MASS Point Source Catalogue (IRSA / VizieR II/246 exports): ``ra``, ``dec``
  (deg, ICRS), ``j_m``, ``h_m``, ``k_m`` (Vega; VizieR names ``RAJ2000``, ``DEJ2000``, ``Jmag``,
  ``Hmag``, ``Kmag`` are recognised too).
- ``"gaia"`` — Gaia DR3 cross-matched with 2MASS (``gaiadr3.tmass_psc_xsc_best_neighbour``
  joined to ``gaiadr1.tmass_original_valid``): ``ra``, ``dec`` and the 2MASS ``j_m``, ``h_m``,
  ``ks_m``. Gaia's own G, BP, RP are not converted: the sensing bands are near-infrared.
- ``"besancon"`` — Besançon model web output with galactic coordinates ``l``, ``b`` (deg)
  and ``V`` plus colours ``V-K``, ``H-K``, ``J-H``, ``V-I``: K = V − (V−K), H = K + (H−K),
  J = H + (J−H), I = V − (V−I).
- ``"trilegal"`` — TRILEGAL output (2MASS system): apparent ``J``, ``H``, ``Ks`` (and ``V``,
  ``R``, ``I`` when present). TRILEGAL simulates a solid angle without positions: give
  ``area_deg2``; the catalogue is then a magnitude sample and fields are drawn from it.

Any other table: ``columns={"ra": …, "dec": …, "mag_H": …}`` (or ``"l"``/``"b"`` for galactic
coordinates). Rows with a non-finite position are dropped; a magnitude that is missing, masked,
NaN or outside −5 … 35 counts as absent for that band. Both are counted in ``report``; a star
without a magnitude in a band the system senses is not used (reported per band by the run).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from . import photometry
from ._validate import bad, number, pair
from .system.schema import MAX_FIELD_RADIUS_ARCSEC

PRESETS = {
    "2mass": {"ra": ("ra", "RAJ2000", "RA"), "dec": ("dec", "DEJ2000", "DEC"),
              "mag_J": ("j_m", "Jmag"), "mag_H": ("h_m", "Hmag"), "mag_K": ("k_m", "Kmag", "ks_m")},
    "gaia": {"ra": ("ra",), "dec": ("dec",), "mag_J": ("j_m",), "mag_H": ("h_m",), "mag_K": ("ks_m", "k_m")},
    "trilegal": {"mag_J": ("J",), "mag_H": ("H",), "mag_K": ("Ks", "K"), "mag_V": ("V",), "mag_R": ("R",),
                 "mag_I": ("I",)},
}
_OPTIONAL = {"mag_V", "mag_R", "mag_I", "mag_J", "mag_K"}
_MAG_RANGE = (-5.0, 35.0)


def _read_any(path: Path, fmt: str | None):
    """Columns of a table file as {name: numpy array} (masked values → NaN)."""
    suffix = path.suffix.lower()
    if fmt == "parquet" or (fmt is None and suffix in (".parquet", ".pq")):
        import pyarrow.parquet as pq

        t = pq.read_table(path)
        return {n: t[n].to_numpy(zero_copy_only=False) for n in t.column_names}
    from astropy.table import Table

    kw = {}
    if fmt is not None:
        kw["format"] = fmt
    elif suffix == ".csv":
        kw["format"] = "ascii.csv"
    elif suffix in (".vot", ".xml"):
        kw["format"] = "votable"
    try:
        t = Table.read(path, **kw)
    except Exception as exc:  # astropy raises many kinds; name the file and the cause
        # one line: astropy's messages can hold a table of formats
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        raise ValueError(f"invalid catalogue {str(path)!r}: could not read it ({type(exc).__name__}: {first}); "
                         "give FITS, VOTable, ECSV, CSV or parquet") from None
    out = {}
    for n in t.colnames:
        c = t[n]
        if getattr(c, "mask", None) is not None and np.issubdtype(c.dtype, np.number):
            out[n] = np.ma.filled(c.astype(float), np.nan)
        else:
            out[n] = np.asarray(c)
    return out


def _numeric(arr, what: str) -> np.ndarray:
    """A column as floats; booleans and text are refused (True would read as magnitude 1)."""
    a = np.asarray(arr)
    if a.dtype.kind == "b" or (a.dtype.kind == "O" and any(isinstance(e, bool | np.bool_ | str | bytes)
                                                            for e in a.ravel().tolist())):
        raise ValueError(f"{what} is not numeric (dtype {a.dtype}); give numbers")
    try:
        return np.asarray(a, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{what} is not numeric (dtype {a.dtype}); give numbers") from None


def _pick(cols: dict, names, what: str, path) -> np.ndarray | None:
    for n in names:
        if n in cols:
            return cols[n]
    return None


class Catalogue:
    """Stars with sky positions (lon/lat in deg, ``frame`` "icrs" or "galactic") or, without
    positions, a magnitude sample covering ``area_deg2``. ``mags``: {band: array}."""

    def __init__(self, lon_deg, lat_deg, mags: dict, *, frame: str = "icrs", area_deg2: float | None = None,
                 source: str = "user", report: dict | None = None):
        self.lon_deg = None if lon_deg is None else np.asarray(lon_deg, dtype=float)
        self.lat_deg = None if lat_deg is None else np.asarray(lat_deg, dtype=float)
        self.mags = {photometry.band_name(b): _numeric(v, f"invalid catalogue {source!r}: magnitudes {b}")
                     for b, v in mags.items()}
        self.frame = frame
        self.area_deg2 = area_deg2
        self.source = source
        self.report = report or {}
        n = len(next(iter(self.mags.values()))) if self.mags else 0
        if self.lon_deg is None and (area_deg2 is None or not (math.isfinite(area_deg2) and area_deg2 > 0)):
            raise ValueError(f"invalid catalogue {source!r}: no positions; give area_deg2 (the solid angle the "
                             "star list covers) to use it as a magnitude sample")
        if self.lon_deg is not None and (self.lon_deg.size != n or self.lat_deg.size != n):
            raise ValueError(f"invalid catalogue {source!r}: positions and magnitudes differ in length")

    @property
    def has_positions(self) -> bool:
        return self.lon_deg is not None

    def __len__(self) -> int:
        return len(next(iter(self.mags.values()))) if self.mags else 0

    @classmethod
    def read(cls, path, *, preset: str | None = None, columns: dict | None = None, format: str | None = None,
             area_deg2: float | None = None) -> Catalogue:
        """Read a FITS / VOTable / ECSV / CSV / parquet star list (see the module docstring for
        ``preset`` and ``columns``)."""
        p = Path(path)
        if not p.is_file():
            raise ValueError(f"invalid catalogue = {str(path)!r}: no such file")
        cols = _read_any(p, format)
        n = len(next(iter(cols.values()))) if cols else 0
        report = {"rows": n, "dropped_bad_position": 0, "absent_magnitudes": {}}
        mags: dict = {}
        frame = "icrs"
        lon = lat = None
        if preset is not None and preset not in ("2mass", "gaia", "besancon", "trilegal"):
            raise ValueError(f"invalid preset = {preset!r}: '2mass', 'gaia', 'besancon', 'trilegal' or None "
                             "(then give columns=)")
        if preset == "besancon":
            need = ["l", "b", "V", "V-K", "H-K", "J-H"]
            missing = [c for c in need if c not in cols]
            if missing:
                raise ValueError(f"invalid catalogue {p.name}: the Besançon preset needs columns {', '.join(missing)} "
                                 f"(found: {', '.join(cols)})")
            c = {n: _numeric(cols[n], f"invalid catalogue {p.name}: column {n}") for n in need[2:] + ["V-I"]
                 if n in cols}
            v = c["V"]
            k = v - c["V-K"]
            h = k + c["H-K"]
            mags = {"V": v, "K": k, "H": h, "J": h + c["J-H"]}
            if "V-I" in c:
                mags["I"] = v - c["V-I"]
            lon, lat, frame = cols["l"], cols["b"], "galactic"
        else:
            mapping = {}
            if preset is not None:
                mapping.update(PRESETS[preset])
            for key, name in (columns or {}).items():
                mapping[key] = (name,)
            for key, names in mapping.items():
                if key in ("ra", "dec", "l", "b"):
                    continue
                arr = _pick(cols, names, key, p)
                if arr is None:
                    if key in _OPTIONAL and preset is not None:
                        continue
                    raise ValueError(f"invalid catalogue {p.name}: no column {' / '.join(names)} for {key} "
                                     f"(found: {', '.join(cols)}); map it with columns={{'{key}': NAME}}")
                if not key.startswith("mag_"):
                    raise ValueError(f"invalid columns key {key!r}: ra, dec, l, b or mag_<band>")
                mags[key[4:]] = _numeric(arr, f"invalid catalogue {p.name}: column {names[0]} ({key})")
            if "ra" in mapping or "dec" in mapping:
                lon = _pick(cols, mapping.get("ra", ()), "ra", p)
                lat = _pick(cols, mapping.get("dec", ()), "dec", p)
                if lon is None or lat is None:
                    raise ValueError(f"invalid catalogue {p.name}: no RA/Dec columns "
                                     f"{mapping.get('ra')} / {mapping.get('dec')} (found: {', '.join(cols)})")
            elif "l" in mapping and "b" in mapping:
                lon, lat, frame = _pick(cols, mapping["l"], "l", p), _pick(cols, mapping["b"], "b", p), "galactic"
        if not mags:
            raise ValueError(f"invalid catalogue {p.name}: no magnitude column mapped")
        keep = np.ones(n, bool)
        if lon is not None:
            lon = _numeric(lon, f"invalid catalogue {p.name}: the position columns")
            lat = _numeric(lat, f"invalid catalogue {p.name}: the position columns")
            keep = np.isfinite(lon) & np.isfinite(lat) & (np.abs(lat) <= 90.0)
            report["dropped_bad_position"] = int((~keep).sum())
        for b in list(mags):
            m = np.array(mags[b], dtype=float)  # a writable copy (parquet buffers are read-only)
            bad = ~(np.isfinite(m) & (m >= _MAG_RANGE[0]) & (m <= _MAG_RANGE[1]))
            m[bad] = np.nan
            mags[b] = m
            report["absent_magnitudes"][b] = int((bad & keep).sum())
        report["stars"] = int(keep.sum())
        mags = {b: m[keep] for b, m in mags.items()}
        if lon is not None:
            lon, lat = lon[keep], lat[keep]
        return cls(lon, lat, mags, frame=frame, area_deg2=area_deg2, source=p.name, report=report)

    def centre(self) -> tuple[float, float]:
        """Mean direction of the stars (deg)."""
        if not self.has_positions or len(self) == 0:
            raise ValueError(f"invalid catalogue {self.source!r}: no positioned stars to take a centre from")
        lo, la = np.radians(self.lon_deg), np.radians(self.lat_deg)
        v = np.array([np.cos(la) * np.cos(lo), np.cos(la) * np.sin(lo), np.sin(la)]).sum(axis=1)
        return float(np.degrees(np.arctan2(v[1], v[0])) % 360.0), float(np.degrees(np.arctan2(v[2], np.hypot(*v[:2]))))

    def stars_around(self, pointing, radius_arcsec: float):
        """(x_arcsec, y_arcsec, {band: mags}) of the stars within ``radius_arcsec`` of the
        pointing (lon, lat deg), gnomonic projection: x towards increasing longitude, y towards
        the pole."""
        radius_arcsec = number("radius_arcsec", radius_arcsec, lo=0.0, lo_open=True, hi=MAX_FIELD_RADIUS_ARCSEC,
                               unit="arcsec (a field radius, at most the widest technical field)")
        lon0, lat0 = (math.radians(v) for v in pair("pointing", pointing, "(lon, lat) in degrees"))
        if abs(lat0) > math.pi / 2:
            raise bad("pointing", pointing, "(lon, lat) in degrees, |lat| ≤ 90")
        lo, la = np.radians(self.lon_deg), np.radians(self.lat_deg)
        cosc = np.sin(lat0) * np.sin(la) + np.cos(lat0) * np.cos(la) * np.cos(lo - lon0)
        front = cosc > 0
        x = np.where(front, np.cos(la) * np.sin(lo - lon0) / np.where(front, cosc, 1.0), np.inf)
        y = np.where(front, (np.cos(lat0) * np.sin(la) - np.sin(lat0) * np.cos(la) * np.cos(lo - lon0))
                     / np.where(front, cosc, 1.0), np.inf)
        x, y = np.degrees(x) * 3600.0, np.degrees(y) * 3600.0
        sel = np.hypot(x, y) <= radius_arcsec
        return x[sel], y[sel], {b: m[sel] for b, m in self.mags.items()}
