"""The parquet dataset of a coverage run (docs/coverage.md): ``out_dir/skycov_run.json`` records the
configuration, chunk c is ``out_dir/fields/part-<c>.parquet`` (and, with details, its stars in
``out_dir/stars/``), each written under a hidden temporary name then renamed atomically, so an
interrupted run never leaves a truncated part. A re-run with the same configuration resumes
(finished parts are read back); another configuration is refused."""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from .._core import __version__
from .._validate import bad

MARKER = "skycov_run.json"


def run_config(system, n_fields, seed, latitude_deg, radius_arcsec, mag_limit, keepout_arcsec, max_stars, max_ngs,
               chunk_size, inner_radius_arcsec=0.0, stratified=None) -> dict:
    """The run's configuration (JSON-ready): what makes its fields reproducible."""
    return {"system_toml": system.to_toml(), "n_fields": int(n_fields), "seed": int(seed),
            "latitude_deg": float(latitude_deg), "radius_arcsec": float(radius_arcsec),
            "inner_radius_arcsec": float(inner_radius_arcsec), "stratified": stratified,
            "mag_limit": float(mag_limit), "keepout_arcsec": float(keepout_arcsec), "max_stars": int(max_stars),
            "max_ngs": int(max_ngs), "chunk_size": int(chunk_size), "skycov_version": __version__}


def config_hash(cfg: dict) -> str:
    """Hash of everything but the number of fields."""
    keep = {k: v for k, v in cfg.items() if k not in ("n_fields",)}
    return hashlib.sha256(json.dumps(keep, sort_keys=True).encode()).hexdigest()[:16]


def prepare_out_dir(out_dir, cfg: dict, key: str = "out_dir") -> Path:
    """Create ``out_dir/fields`` and write the marker, or check that the marker there holds the
    same configuration (resume). A path that is a file or cannot be created is refused by name."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise bad(key, str(out), "an existing file; give a directory (it is created if missing)")
    try:
        (out / "fields").mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise bad(key, str(out), "holds a file named 'fields'; give a new directory") from None
    except OSError as exc:
        raise bad(key, str(out), f"cannot create the directory ({exc.strerror or exc})") from None
    marker = out / MARKER
    if marker.exists():
        old = json.loads(marker.read_text())
        if config_hash(old) != config_hash(cfg) or old.get("n_fields") != cfg["n_fields"]:
            raise bad(key, str(out), "it holds a run with another configuration "
                      "(system, seed, latitude, field, search or chunking); use a new directory")
    else:
        _write_atomic(marker, json.dumps(cfg, indent=1).encode())
    return out


def _write_atomic(path: Path, data: bytes) -> None:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    with os.fdopen(fd, "wb") as fh:
        fh.write(data)
    os.chmod(tmp, 0o644)  # mkstemp makes it private; the marker is read like the parts
    os.replace(tmp, path)


def part_path(out_dir, c: int) -> Path:
    return Path(out_dir) / "fields" / f"part-{c:06d}.parquet"


def read_part(part: Path, n_rows: int) -> pa.Table | None:
    """A finished part of ``n_rows`` fields, or None (absent or of another size)."""
    if not part.exists():
        return None
    t = pq.read_table(part)
    if t.num_rows != n_rows:
        return None
    meta = t.schema.metadata or {}
    return t.replace_schema_metadata({b"dropped_without_band": meta.get(b"dropped_without_band", b"{}")})


def _write_table(table: pa.Table, path: Path) -> None:
    # a dot-name is skipped by dataset readers (pyarrow, DuckDB globs) until renamed
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    pq.write_table(table, tmp)
    os.replace(tmp, path)


def write_stars(out_dir, part: Path, stars: pa.Table, cfg: dict) -> None:
    """The per-field star detail table of a part (written before the fields part, so that a
    finished fields part always has its stars)."""
    spart = Path(out_dir) / "stars" / part.name
    spart.parent.mkdir(exist_ok=True)
    _write_table(stars.replace_schema_metadata({b"seed": str(cfg["seed"]).encode(),
                                                b"skycov_version": __version__.encode()}), spart)


def write_part(part: Path, fields: pa.Table, cfg: dict, dropped: dict) -> None:
    """A fields part with the run's configuration in its schema metadata."""
    meta = {b"skycov_config": json.dumps(cfg).encode(), b"skycov_version": __version__.encode(),
            b"dropped_without_band": json.dumps(dropped).encode(),
            b"seed": str(cfg["seed"]).encode(), b"system_toml": cfg["system_toml"].encode()}
    _write_table(fields.replace_schema_metadata(meta), part)
