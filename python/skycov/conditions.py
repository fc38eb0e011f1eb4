"""Sky coverage versus observing conditions (issue #13): turbulence profile × zenith angle ×
galactic latitude, with L0 an explicit choice.

    import skycov.conditions as cond
    res = cond.sweep(skycov.System.harmoni_ltao(), n_fields=20_000)
    res.table            # one row per (profile, zenith, L0, latitude): coverage ± Wilson 95 %, median jitter
    res.write("runs/sweep")   # sweep.parquet (system TOML + command in the metadata), sweep.csv, sweep.png

Each cell is a :func:`skycov.run_coverage` run (nothing is re-implemented here); the system is
prepared once per (profile, zenith, L0) and reused over the latitudes. Every cell uses the same
seed, so at one latitude every condition sees the same star fields (common random numbers): the
differences between conditions are the physics, not sampling noise.

Conditions: the ESO ELT 35-layer median and quartile profiles (ESO-258292) and the HARMONI
10-layer JQ1/JQ4 (TIPTOP), at zenith angle z (r0·cos(z)^(3/5), ranges h/cos z: docs/conventions.md);
the galactic latitudes are those the bundled Besançon star counts tabulate.
"""

from __future__ import annotations

import csv
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from . import __version__, starfield
from ._validate import bad, number, whole
from .atmosphere import Atmosphere
from .coverage import run_coverage, wilson_interval
from .progress import Progress

#: bundled profiles (skycov.Atmosphere.named)
PROFILES = ("eso-median", "eso-q1", "eso-q2", "eso-q3", "eso-q4", "harmoni-jq1", "harmoni-jq4")
DEFAULT_PROFILES = ("eso-median", "eso-q1", "eso-q2", "eso-q3", "eso-q4")
DEFAULT_ZENITHS = (0.0, 30.0, 45.0, 60.0)
#: the latitudes the bundled star counts tabulate (skycov.starfield: b = 30, 40, 60, 90°)
LATITUDES = tuple(float(b) for b in starfield._LATITUDES)
DEFAULT_THRESHOLDS = (1.0, 2.0, 5.0)
#: the Atmosphere's range (0 ≤ z < 80°): beyond, the plane-parallel airmass 1/cos z fails
MAX_ZENITH_DEG = 80.0
#: fields per cell at most (a sweep of 10⁷ fields × 80 cells would run for hours)
MAX_FIELDS_PER_CELL = 10_000_000



# -- inputs ----------------------------------------------------------------------------------------
def check_profiles(profiles, key: str = "profiles") -> tuple[str, ...]:
    out = tuple(str(p).lower() for p in profiles)
    if not out:
        raise bad(key, list(profiles), f"at least one of {', '.join(PROFILES)}")
    for p in out:
        if p not in PROFILES:
            raise bad(key, p, f"unknown profile; the bundled ones are {', '.join(PROFILES)}")
    return out


def check_zeniths(zeniths, key: str = "zeniths") -> tuple[float, ...]:
    out = tuple(number(f"{key}[{i}]", z, lo=0.0, hi=MAX_ZENITH_DEG, hi_open=True,
                       unit=f"deg (0 ≤ z < {MAX_ZENITH_DEG:g}; 90° is the horizon)") for i, z in enumerate(zeniths))
    if not out:
        raise bad(key, list(zeniths), "at least one zenith angle in degrees")
    return out


def check_latitudes(latitudes, key: str = "latitudes") -> tuple[float, ...]:
    out = []
    for i, b in enumerate(latitudes):
        v = number(f"{key}[{i}]", b, lo=-90.0, hi=90.0, unit="deg")
        if abs(v) not in LATITUDES:
            raise bad(key, b, "a latitude the bundled star counts tabulate: "
                      + ", ".join(f"{x:g}" for x in LATITUDES) + " deg")
        out.append(abs(v))
    if not out:
        raise bad(key, list(latitudes), "at least one galactic latitude")
    return tuple(out)


def check_thresholds(thresholds, key: str = "thresholds") -> tuple[float, ...]:
    out = tuple(number(f"{key}[{i}]", t, lo=0.0, lo_open=True, hi=1e4, unit="mas") for i, t in enumerate(thresholds))
    if not out:
        raise bad(key, list(thresholds), "at least one jitter threshold in mas")
    return out


def check_L0(L0_m, key: str = "L0_m") -> float:  # noqa: N802, N803 (field name)
    v = float("nan") if isinstance(L0_m, bool) else L0_m
    try:
        v = float(v)
    except (TypeError, ValueError):
        raise bad(key, L0_m, "an outer scale in metres > 0 (inf for Kolmogorov)") from None
    if not v > 0:  # NaN fails too
        raise bad(key, L0_m, "an outer scale in metres > 0 (inf for Kolmogorov)")
    return v


def condition_system(system, profile: str, zenith_deg: float, L0_m: float):  # noqa: N803
    """``system`` under another bundled profile, zenith angle and outer scale (every other section
    kept: :meth:`skycov.System.with_`)."""
    return system.with_(atmosphere=Atmosphere.named(profile, L0_m=L0_m, zenith_deg=zenith_deg))


# -- one cell --------------------------------------------------------------------------------------
def cell_statistics(res, thresholds) -> dict:
    """Coverage at each threshold with its Wilson 95 % interval [Wilson 1927, on the effective
    number of fields], the median jitter and the fraction of fields with a usable star."""
    s = res.summary()
    ne = s["effective_n_fields"]
    row = {"n_fields": int(s["n_fields"]), "usable_fraction": float(s["fraction_valid"]),
           "median_jitter_mas": float(s["median_jitter_mas"])}
    for t in thresholds:
        c = res.coverage_at(t)
        lo, hi = wilson_interval(c * ne, ne)
        row[f"coverage_{t:g}mas"] = float(c)
        row[f"coverage_{t:g}mas_lo"] = float(lo)
        row[f"coverage_{t:g}mas_hi"] = float(hi)
    return row


#: run_coverage arguments a study sets itself (one directory, catalogue or latitude per cell would clash)
_STUDY_SETS = ("out_dir", "catalogue", "client", "latitude_deg", "n_fields", "seed", "pointings", "stratify",
               "details", "progress")


def check_run_options(run_kw: dict) -> None:
    for k in run_kw:
        if k in _STUDY_SETS:
            raise bad(k, run_kw[k], "set by the study itself (not a run option here)")


# -- the sweep -------------------------------------------------------------------------------------
@dataclass
class SweepResult:
    """The sweep's table (one row per cell) and its configuration (system TOML, command)."""

    table: pa.Table
    config: dict = field(default_factory=dict)

    def coverage(self, threshold_mas: float, **where) -> np.ndarray:
        """Coverage column at a threshold of the sweep, for the rows matching ``where``
        (e.g. ``profile="eso-q1", latitude_deg=90``), in table order."""
        mask = np.ones(self.table.num_rows, bool)
        for k, v in where.items():
            mask &= np.asarray(self.table[k].to_pylist()) == v
        return self.table[f"coverage_{threshold_mas:g}mas"].to_numpy()[mask]

    def write(self, out_dir, stem: str = "sweep") -> list[Path]:
        from . import plots_studies

        paths = write_table(self.table, self.config, out_dir, stem)
        paths.append(plots_studies.sweep_figure(self, Path(out_dir) / f"{stem}.png"))
        return paths


def sweep(system=None, *, profiles=DEFAULT_PROFILES, zeniths=DEFAULT_ZENITHS, latitudes=LATITUDES,
          L0_m: float | None = None, thresholds=DEFAULT_THRESHOLDS, n_fields: int = 20_000, seed: int = 0,
          progress: bool = False, command: str = "", **run_kw) -> SweepResult:  # noqa: N803
    """Coverage of ``system`` (default: the HARMONI preset) for every profile × zenith angle ×
    latitude at outer scale ``L0_m`` (default: the system's, 25 m for the preset; the seed's
    Fig. 10 uses 50 m). ``run_kw`` go to :func:`skycov.run_coverage` (radius_arcsec,
    keepout_arcsec, max_ngs, …). Every input is checked before the first preparation."""
    from .system import System

    system = System.harmoni_ltao() if system is None else system
    profiles, zeniths = check_profiles(profiles), check_zeniths(zeniths)
    latitudes, thresholds = check_latitudes(latitudes), check_thresholds(thresholds)
    L0 = check_L0(system.atmosphere.L0_m if L0_m is None else L0_m)  # noqa: N806
    n_fields = whole("n_fields", n_fields, lo=1, hi=MAX_FIELDS_PER_CELL)
    check_run_options(run_kw)
    from .coverage.run import configure

    configure(system, n_fields, seed, latitudes[0], **run_kw)  # the run options, by name, before any work
    bar = Progress(len(profiles) * len(zeniths) * len(latitudes), progress)
    rows = []
    t0 = time.perf_counter()
    for p in profiles:
        for z in zeniths:
            sysc = condition_system(system, p, z, L0)
            atm = sysc.atmosphere
            for b in latitudes:
                res = run_coverage(sysc, n_fields=n_fields, seed=seed, latitude_deg=b, **run_kw)
                rows.append({"profile": p, "zenith_deg": z, "L0_m": L0, "latitude_deg": b,
                             "r0_los_m": atm.r0_los_m, "seeing_los_arcsec": atm.seeing_arcsec(),
                             **cell_statistics(res, thresholds)})
                bar.update(f"{p}, z = {z:g}°, b = {b:g}°")
    cfg = {"study": "conditions sweep", "profiles": list(profiles), "zeniths_deg": list(zeniths),
           "latitudes_deg": list(latitudes), "L0_m": L0, "thresholds_mas": list(thresholds), "n_fields": n_fields,
           "seed": int(seed), "run_options": {k: v for k, v in run_kw.items()}, "command": command,
           "wall_s": time.perf_counter() - t0, "system_toml": system.to_toml()}
    return SweepResult(pa.Table.from_pylist(rows), cfg)


# -- outputs shared by the studies -----------------------------------------------------------------
def write_table(table: pa.Table, config: dict, out_dir, stem: str) -> list[Path]:
    """``stem.parquet`` (the configuration, the system TOML and the command in its schema metadata,
    as a coverage dataset's parts carry them) and ``stem.csv``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    meta = {b"skycov_config": json.dumps({k: v for k, v in config.items() if k != "system_toml"},
                                         default=str).encode(),
            b"system_toml": str(config.get("system_toml", "")).encode(),
            b"command": str(config.get("command", "")).encode(), b"skycov_version": __version__.encode()}
    pq_path, csv_path = out / f"{stem}.parquet", out / f"{stem}.csv"
    pq.write_table(table.replace_schema_metadata(meta), pq_path)
    cols = table.column_names
    data = [table[c].to_pylist() for c in cols]
    # RFC 4180 quoting: a step's description holds commas ("read noise 2 e⁻, ×4 the variance")
    with open(csv_path, "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(cols)
        for r in zip(*data, strict=True):
            w.writerow([_fmt(v) for v in r])
    return [pq_path, csv_path]


def _fmt(v) -> str:
    if isinstance(v, float):
        return "nan" if math.isnan(v) else f"{v:.6g}"
    return str(v)
