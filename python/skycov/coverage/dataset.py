"""The parquet dataset of a coverage run (docs/coverage.md): ``out_dir/skycov_run.json`` records the
configuration, chunk c is ``out_dir/fields/part-<c>.parquet`` (and, with details, its stars in
``out_dir/stars/``), each written under a hidden unique temporary name then renamed atomically, so
an interrupted run never leaves a truncated part. A re-run with the same configuration resumes:
every finished part is verified (configuration hash in its schema metadata, row count, field-id
range) and read back; a part that does not match is an error naming the file, never adopted.
Another configuration is refused.

One writer at a time: the run holds an exclusive, non-blocking OS lock on ``out_dir/.skycov.lock``
(``fcntl.flock``) from before the marker is checked until the run ends; a second writer is
refused at once, naming the directory. With Dask the driver holds the lock; workers only write
parts.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import tempfile
import threading
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import tomllib

from .._core import __version__
from .._validate import bad, directory
from .evaluate import FIELDS_SCHEMA

try:  # POSIX; elsewhere the directory is not locked (docs/guarantees.md)
    import fcntl
except ImportError:  # pragma: no cover
    fcntl = None

MARKER = "skycov_run.json"
LOCK = ".skycov.lock"
HASH_KEY = b"skycov_config_hash"
_PART = re.compile(r"^part-(\d{6,})\.parquet$")
#: fields-table columns renamed since the first datasets: old name → current name
#: (docs/coverage.md "Schema changes"); a resumed run migrates its old parts
RENAMED = {"var_tomo": "var_tomography"}
#: system keys added after datasets were written, with the value every older dataset had: left
#: out of the configuration hash at that value, so an older dataset keeps its hash (docs/coverage.md
#: "Schema changes"); any other value changes the hash
ADDED_DEFAULTS = {("ho", "cone"): "stretched", ("science",): {"bands": ["H", "K"], "spaxel_mas": 10.0}}


def run_config(system, n_fields, seed, latitude_deg, radius_arcsec, mag_limit, keepout_arcsec, max_stars, max_ngs,
               chunk_size, inner_radius_arcsec=0.0, stratified=None) -> dict:
    """The run's configuration (JSON-ready): what makes its fields reproducible."""
    return {"system_toml": system.to_toml(), "n_fields": int(n_fields), "seed": int(seed),
            "latitude_deg": float(latitude_deg), "radius_arcsec": float(radius_arcsec),
            "inner_radius_arcsec": float(inner_radius_arcsec), "stratified": stratified,
            "mag_limit": float(mag_limit), "keepout_arcsec": float(keepout_arcsec), "max_stars": int(max_stars),
            "max_ngs": int(max_ngs), "chunk_size": int(chunk_size), "skycov_version": __version__}


def _canonical(v):
    """A parsed document in one form: numbers as floats (1 and 1.0 are one value), tuples as
    lists; booleans and strings as they are."""
    if isinstance(v, dict):
        return {str(k): _canonical(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_canonical(x) for x in v]
    if isinstance(v, int) and not isinstance(v, bool):
        return float(v)
    return v


def _drop_added_defaults(doc: dict) -> dict:
    """The canonical system document without the keys of :data:`ADDED_DEFAULTS` at their value."""
    for path, value in ADDED_DEFAULTS.items():
        parent = doc
        for k in path[:-1]:
            parent = parent.get(k) if isinstance(parent, dict) else None
        if isinstance(parent, dict) and path[-1] in parent and parent[path[-1]] == _canonical(value):
            del parent[path[-1]]
    return doc


def config_hash(cfg: dict) -> str:
    """Hash of everything but the number of fields. The system enters as its parsed TOML
    document in canonical form (keys sorted, numbers as floats), not as its text: a run written
    before a change of the TOML writer's formatting (quotes, spacing, 1e-4 vs 0.0001, key order)
    has the same hash; a changed value does not."""
    keep = {k: v for k, v in cfg.items() if k not in ("n_fields",)}
    if isinstance(keep.get("system_toml"), str):
        try:
            keep["system_toml"] = _drop_added_defaults(_canonical(tomllib.loads(keep["system_toml"])))
        except tomllib.TOMLDecodeError:
            pass  # hash the text: it cannot match a valid system's
    return hashlib.sha256(json.dumps(keep, sort_keys=True).encode()).hexdigest()[:16]


#: locks this process holds: real path of out_dir → [fd, owning thread, depth]
_HELD: dict = {}
_GUARD = threading.Lock()


def _busy(key: str, out: Path, who: str) -> ValueError:
    return bad(key, str(out), f"another skycov run ({who}) is writing into this directory now; wait for it to "
               "finish (then re-run to resume) or use another directory")


class DirectoryLock:
    """An exclusive, non-blocking ``flock`` on ``out_dir/.skycov.lock``, released by
    :meth:`release` (or when the process ends, however it ends: the OS drops the lock).
    Re-entrant in the thread holding it (the CLI holds it across the preparation and the run);
    another thread or process is refused."""

    def __init__(self, out: Path, key: str):
        self.fd = None
        self._path = os.path.realpath(out)
        if fcntl is None:  # pragma: no cover
            return
        with _GUARD:
            held = _HELD.get(self._path)
            if held is not None:
                if held[1] != threading.get_ident():
                    raise _busy(key, out, "another thread of this process")
                held[2] += 1
                self.fd = held[0]
                return
            try:
                fd = os.open(out / LOCK, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as exc:
                raise bad(key, str(out), f"cannot create its lock file {LOCK} ({exc.strerror or exc})") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                holder = os.pread(fd, 64, 0).decode(errors="replace").strip()
                os.close(fd)
                raise _busy(key, out, f"process {holder}" if holder.isdigit() else "another process") from None
            os.ftruncate(fd, 0)
            os.pwrite(fd, str(os.getpid()).encode(), 0)
            _HELD[self._path] = [fd, threading.get_ident(), 1]
            self.fd = fd

    def release(self) -> None:
        if self.fd is None:
            return
        with _GUARD:
            held = _HELD[self._path]
            held[2] -= 1
            if held[2] == 0:
                del _HELD[self._path]
                fcntl.flock(held[0], fcntl.LOCK_UN)
                os.close(held[0])
        self.fd = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.release()


def _has_parts(out: Path) -> bool:
    return any(_PART.match(p.name) for sub in ("fields", "stars") if (out / sub).is_dir()
               for p in (out / sub).iterdir())


def prepare_out_dir(out_dir, cfg: dict, key: str = "out_dir", *, write_marker: bool = True) -> DirectoryLock:
    """Create ``out_dir/fields``, take the directory's lock, verify every part already there and
    write the marker, or check that the marker there holds the same configuration (resume; a
    marker with no part written yet is replaced). A path that is a file or cannot be created is
    refused by name. Returns the held lock (the caller releases it when the run ends);
    ``write_marker=False`` only checks (the CLI, before the preparation)."""
    out = directory(key, out_dir)
    lock = DirectoryLock(out, key)
    try:
        try:
            (out / "fields").mkdir(exist_ok=True)
        except FileExistsError:
            raise bad(key, str(out), "holds a file named 'fields'; give a new directory") from None
        except OSError as exc:
            raise bad(key, str(out), f"cannot create the directory ({exc.strerror or exc})") from None
        marker = out / MARKER
        if marker.exists():
            try:
                old = json.loads(marker.read_text())
            except (ValueError, UnicodeDecodeError):
                raise bad(key, str(out), f"its {MARKER} is not a skycov run marker (unreadable JSON); "
                          "use a new directory") from None
            same = isinstance(old, dict) and config_hash(old) == config_hash(cfg) and \
                old.get("n_fields") == cfg["n_fields"]
            if not same and _has_parts(out):
                raise bad(key, str(out), "it holds a run with another configuration "
                          "(system, seed, latitude, field, search or chunking); use a new directory")
        else:
            same = False
        verify_parts(out, cfg)
        if write_marker and not same:
            write_atomic(marker, json.dumps(cfg, indent=1).encode())
    except BaseException:
        lock.release()
        raise
    return lock


def write_atomic(path: Path, data: bytes) -> None:
    """``data`` into ``path`` under a unique temporary name in the same directory, then renamed
    (os.replace is atomic on POSIX): a reader sees the old file or the new, never a partial one,
    and two writers never share a temporary file."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.chmod(tmp, 0o644)  # mkstemp makes it private; the marker is read like the parts
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def part_path(out_dir, c: int) -> Path:
    return Path(out_dir) / "fields" / f"part-{c:06d}.parquet"


def chunk_rows(cfg: dict, c: int) -> tuple[int, int]:
    """(first field id, number of fields) of chunk c."""
    first = c * cfg["chunk_size"]
    return first, min(cfg["chunk_size"], cfg["n_fields"] - first)


def _part_hash(meta: dict) -> str | None:
    """The configuration hash a part was written under (parts written before the hash was
    stored carry their whole configuration)."""
    if HASH_KEY in meta:
        return meta[HASH_KEY].decode()
    if b"skycov_config" in meta:
        try:
            return config_hash(json.loads(meta[b"skycov_config"]))
        except ValueError:
            return None
    return None


def _refuse(path: Path, why: str) -> ValueError:
    return ValueError(f"invalid dataset part {path}: {why}; it is not adopted — delete it (or the whole "
                      "directory) to recompute, or use another directory")


def verify_part(path: Path, cfg: dict, first: int, n: int, *, stars: bool = False) -> None:
    """Check a finished part against the run: its configuration hash, its row count (fields)
    and its field-id range; ValueError naming the file otherwise. Reads the footer and the
    field_id column only."""
    try:
        pf = pq.ParquetFile(path)
        meta = pf.schema_arrow.metadata or {}
    except (OSError, pa.ArrowException) as exc:
        raise _refuse(path, f"not a readable parquet file ({exc})") from None
    h = _part_hash(meta)
    if h != config_hash(cfg):
        raise _refuse(path, f"written by another run configuration (hash {h or 'absent'}, this run "
                      f"{config_hash(cfg)}: another seed, system, field or chunking)")
    if not stars and pf.metadata.num_rows != n:
        raise _refuse(path, f"{pf.metadata.num_rows} rows where this chunk has {n} fields")
    if "field_id" not in pf.schema_arrow.names:
        raise _refuse(path, "no field_id column")
    fid = pf.read(columns=["field_id"])["field_id"].to_numpy()
    if stars:
        ok = fid.size == 0 or (fid.min() >= first and fid.max() < first + n and np.all(np.diff(fid) >= 0))
        want = f"sorted ids in {first} … {first + n - 1}"
    else:
        ok = np.array_equal(fid, np.arange(first, first + n, dtype=fid.dtype))
        want = f"ids {first} … {first + n - 1}"
    if not ok:
        lo, hi = (int(fid.min()), int(fid.max())) if fid.size else (None, None)
        raise _refuse(path, f"field_id {lo} … {hi} where this chunk has {want}")


def verify_parts(out: Path, cfg: dict) -> None:
    """Verify every part in ``out`` before the run adopts the directory: parts of this run's
    chunks (fields and, with details, their stars), and no part beyond its last chunk."""
    n_chunks = -(-cfg["n_fields"] // cfg["chunk_size"])
    for sub in ("fields", "stars"):
        d = out / sub
        if not d.is_dir():
            continue
        for p in sorted(d.iterdir()):
            m = _PART.match(p.name)
            if not m:
                continue
            c = int(m.group(1))
            if c >= n_chunks:
                raise _refuse(p, f"chunk {c} of a larger run (this run has chunks 0 … {n_chunks - 1})")
            if sub == "stars" and not cfg.get("details"):
                raise _refuse(p, "a star detail part in a run without details")
            first, n = chunk_rows(cfg, c)
            verify_part(p, cfg, first, n, stars=sub == "stars")
            if sub == "fields" and cfg.get("details") and not (out / "stars" / p.name).exists():
                raise _refuse(p, f"its star detail part stars/{p.name} is missing")


def _migrate(part: Path, t: pa.Table) -> pa.Table:
    """A part written before a column rename (docs/coverage.md "Schema changes") with the
    current names, rewritten in place (atomically, its schema metadata kept) so that a resumed
    dataset has one schema for every reader; the values are untouched."""
    if not any(c in RENAMED for c in t.column_names):
        return t
    meta = t.schema.metadata  # rename_columns drops it: the hash must survive the rewrite
    t = t.rename_columns([RENAMED.get(c, c) for c in t.column_names]).replace_schema_metadata(meta)
    _write_table(t, part)
    return t


def _add_columns(part: Path, t: pa.Table, names, complete) -> pa.Table:
    """A part written before columns derived from its own (the science metrics, from the jitter)
    existed, completed by ``complete(table)`` and rewritten in place like :func:`_migrate`."""
    if complete is None or all(c in t.column_names for c in names):
        return t
    meta = t.schema.metadata
    t = complete(t.replace_schema_metadata(None)).replace_schema_metadata(meta)
    _write_table(t, part)
    return t


def read_part(part: Path, cfg: dict, c: int, derived: tuple = ((), None)) -> pa.Table | None:
    """The finished, verified part of chunk c, or None (absent); a part that does not match
    the run raises ValueError naming the file. A part with a column's old name is migrated
    (:data:`RENAMED`); one lacking a column of the fields table is refused by name. ``derived``
    = (names, complete): columns computed from the part's own (the science metrics), added by
    ``complete(table)`` to a part written before them."""
    if not part.exists():
        return None
    first, n = chunk_rows(cfg, c)
    verify_part(part, cfg, first, n)
    t = _migrate(part, pq.read_table(part))
    missing = [c for c in FIELDS_SCHEMA.names if c not in t.column_names]
    if missing:
        raise _refuse(part, f"no column {', '.join(missing)} (written by another skycov version?)")
    t = _add_columns(part, t, *derived)
    meta = t.schema.metadata or {}
    return t.replace_schema_metadata({b"dropped_without_band": meta.get(b"dropped_without_band", b"{}")})


def _write_table(table: pa.Table, path: Path) -> None:
    # a dot-name is skipped by dataset readers (pyarrow, DuckDB globs) until renamed; unique
    # per writer (mkstemp), so a worker and a stray process never share one
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        pq.write_table(table, tmp)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_stars(out_dir, part: Path, stars: pa.Table, cfg: dict) -> None:
    """The per-field star detail table of a part (written before the fields part, so that a
    finished fields part always has its stars)."""
    spart = Path(out_dir) / "stars" / part.name
    spart.parent.mkdir(exist_ok=True)
    _write_table(stars.replace_schema_metadata({b"seed": str(cfg["seed"]).encode(),
                                                b"skycov_version": __version__.encode(),
                                                HASH_KEY: config_hash(cfg).encode()}), spart)


def write_part(part: Path, fields: pa.Table, cfg: dict, dropped: dict) -> None:
    """A fields part with the run's configuration (and its hash) in its schema metadata."""
    meta = {b"skycov_config": json.dumps(cfg).encode(), b"skycov_version": __version__.encode(),
            b"dropped_without_band": json.dumps(dropped).encode(),
            b"seed": str(cfg["seed"]).encode(), b"system_toml": cfg["system_toml"].encode(),
            HASH_KEY: config_hash(cfg).encode()}
    _write_table(fields.replace_schema_metadata(meta), part)


def detail_path(out_dir, c: int) -> Path:
    return Path(out_dir) / "details" / f"part-{c:06d}.parquet"


def write_detail_part(part: Path, table: pa.Table, cfg: dict) -> None:
    """A per-asterism detail part (``out_dir/details/``) with the run's configuration hash."""
    part.parent.mkdir(exist_ok=True)
    _write_table(table.replace_schema_metadata({b"skycov_version": __version__.encode(),
                                                HASH_KEY: config_hash(cfg).encode()}), part)


def read_detail_part(part: Path, cfg: dict, first: int, n: int) -> pa.Table:
    """A detail part checked like a star part (configuration hash, sorted field ids in the chunk)."""
    verify_part(part, cfg, first, n, stars=True)
    return pq.read_table(part).replace_schema_metadata(None)
