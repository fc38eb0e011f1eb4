"""A system description as TOML: :func:`write` (with the ``tomli-w`` writer) and :func:`read` /
:func:`arguments` (``tomllib``), each key checked by name. A round trip gives the same system.

Layout: top-level ``name``, ``field_radius_arcsec``, ``dm_pitch_m``; sections ``[telescope]``,
``[atmosphere]`` (with ``[atmosphere.layers]``, the layout of :meth:`skycov.Atmosphere.from_toml`),
``[lowfs]``, ``[spot]``, ``[loop]``, ``[reconstruction]``, ``[ho]``, ``[science]`` and ``[pickoff]`` holding
the fields of :class:`~skycov.LowOrderWFS`, :class:`~skycov.NgsSpot`, :class:`~skycov.LoopConfig`,
:class:`~skycov.Reconstruction`, :class:`~skycov.system.HighOrderLoopConfig`,
:class:`~skycov.system.science.ScienceConfig` and :class:`~skycov.system.pickoff.Pickoff`. A missing section
takes the defaults of :meth:`skycov.System.harmoni_ltao`. The DM pitch is written twice, as
``dm_pitch_m`` and ``ho.pitch_m`` (one pitch: a file giving only one of them uses it for both).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import tomli_w
import tomllib

from .._validate import bad, number, table
from ..atmosphere import Atmosphere
from ..telescope import Telescope
from .pickoff import Pickoff
from .science import ScienceConfig
from .sections import HighOrderLoopConfig, LoopConfig, LowOrderWFS, NgsSpot, Reconstruction

SECTIONS = {"lowfs": LowOrderWFS, "spot": NgsSpot, "loop": LoopConfig, "reconstruction": Reconstruction,
            "ho": HighOrderLoopConfig, "science": ScienceConfig, "pickoff": Pickoff}
TOP_LEVEL = ("name", "field_radius_arcsec", "dm_pitch_m", "telescope", "atmosphere", *SECTIONS)
TELESCOPE_KEYS = ("diameter_m", "obstruction")


def _plain(v):
    """TOML-ready value: tuples as lists; None entries are left out by the caller."""
    if isinstance(v, tuple | list):
        return [_plain(x) for x in v]
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items() if x is not None}
    return v


def to_dict(system) -> dict:
    """The document :func:`write` writes (plain Python values)."""
    doc = {"name": system.name, "field_radius_arcsec": system.field_radius_arcsec, "dm_pitch_m": system.dm_pitch_m,
           "telescope": {"diameter_m": system.telescope.diameter_m, "obstruction": system.telescope.obstruction},
           "atmosphere": system.atmosphere.to_dict()}
    for key in SECTIONS:
        obj = getattr(system, key)
        doc[key] = {f.name: _plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)
                    if getattr(obj, f.name) is not None}
    return doc


def write(system, path: str | Path | None = None) -> str:
    """TOML text of ``system`` (written to ``path`` when given)."""
    text = tomli_w.dumps(to_dict(system))
    if path is not None:
        Path(path).write_text(text, encoding="utf-8")
    return text


def read(path: str | Path) -> dict:
    """The :class:`skycov.System` arguments of a TOML file."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"invalid system file {p}: not UTF-8 text (byte {exc.start}: {exc.reason})") from None
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"invalid TOML in {p}: {exc}") from None
    return arguments(doc)


def _section(doc: dict, key: str, klass):
    d = table(key, doc.get(key, {}), f"the [{key}] section")
    names = {f.name for f in dataclasses.fields(klass)}
    for k in d:
        if k not in names:
            raise bad(f"{key}.{k}", d[k], f"unknown key; allowed: {', '.join(sorted(names))}")
    return klass(**d)


def arguments(doc: dict) -> dict:
    """The :class:`skycov.System` arguments of a parsed TOML document; unknown keys and sections
    that are not tables are refused by name."""
    for k in doc:
        if k not in TOP_LEVEL:
            raise bad(k, doc[k], f"unknown key; the system keys are {', '.join(sorted(TOP_LEVEL))}")
    tel = table("telescope", doc.get("telescope", {}), "the [telescope] section")
    for k in tel:
        if k not in TELESCOPE_KEYS:
            raise bad(f"telescope.{k}", tel[k], f"unknown key; allowed: {', '.join(TELESCOPE_KEYS)}")
    telescope = Telescope(number("telescope.diameter_m", tel.get("diameter_m", 39.0), lo=0.0, lo_open=True),
                          number("telescope.obstruction", tel.get("obstruction", 0.28), lo=0.0, hi=0.99))
    if "atmosphere" in doc:
        atm = table("atmosphere", doc["atmosphere"], "the [atmosphere] section")
        atmosphere = Atmosphere.from_dict(atm, source="[atmosphere] section")
    else:
        atmosphere = Atmosphere.eso_median(L0_m=25.0)
    out = {"telescope": telescope, "atmosphere": atmosphere}
    out.update({key: _section(doc, key, klass) for key, klass in SECTIONS.items()})
    # one DM pitch: a file with only ho.pitch_m uses it for dm_pitch_m too
    pitch = doc.get("dm_pitch_m", 0.5 if out["ho"].pitch_m is None else out["ho"].pitch_m)
    out.update(field_radius_arcsec=doc.get("field_radius_arcsec", 60.0), dm_pitch_m=pitch,
               name=doc.get("name", "custom"))
    return out
