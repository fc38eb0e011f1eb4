"""One chunk of a coverage run: its star fields (random, stratified or from a catalogue), the
stars lacking a sensed band dropped and counted, the best asterism of each field, and the
parquet part (or the finished part read back). Star fields are reproducible per field
(``skycov.starfield``), so results do not depend on the chunking or the thread count."""

from __future__ import annotations

import hashlib
import json
import threading
from collections import OrderedDict

import numpy as np
import pyarrow as pa

from .. import starfield
from ..system import science
from . import dataset, strata
from .evaluate import detail_table, evaluate_fields, with_science

#: prepared systems by configuration, most recent last: a process keeps the last few (≈ 25 MB
#: each) so Dask workers reuse theirs, while a sweep over many conditions does not hold them all
_SYSTEMS: OrderedDict = OrderedDict()
_MAX_SYSTEMS = 4
_SYSTEMS_LOCK = threading.Lock()


def _cached_system(key: str, system):
    with _SYSTEMS_LOCK:
        if key in _SYSTEMS:
            _SYSTEMS.move_to_end(key)
            return _SYSTEMS[key]
        _SYSTEMS[key] = system
        while len(_SYSTEMS) > _MAX_SYSTEMS:
            _SYSTEMS.popitem(last=False)
        return system


def drop_without(system, stars: pa.Table, counts: dict) -> pa.Table:
    """Stars lacking a sensed band's magnitude cannot be used: drop them, counting per band."""
    keep = np.ones(stars.num_rows, bool)
    for b in system.lowfs.sensed_bands:
        m = stars[f"mag_{b}"].to_numpy(zero_copy_only=False).astype(float)
        bad = ~np.isfinite(m)
        counts[b] = counts.get(b, 0) + int((bad & keep).sum())
        keep &= ~bad
    return stars.filter(pa.array(keep)) if not keep.all() else stars


def catalogue_stars(cfg: dict, catalogue, first: int, n: int) -> pa.Table:
    """Stars of fields first … first + n − 1 from a catalogue: its pointings, or random fields
    drawn from a magnitude sample."""
    if not catalogue.has_positions:
        return starfield.random_fields_from_sample(n, cfg["seed"], catalogue.mags, catalogue.area_deg2,
                                                   cfg["radius_arcsec"], first_field=first)
    parts = []
    for k in range(first, first + n):
        x, y, mags = catalogue.stars_around(cfg["pointings"][k], cfg["radius_arcsec"])
        cols = {"field_id": pa.array(np.full(x.size, k, np.uint64)),
                "star_id": pa.array(np.arange(x.size, dtype=np.uint32)), "x_arcsec": pa.array(x),
                "y_arcsec": pa.array(y)}
        for b in starfield.BANDS_OUT:
            cols[f"mag_{b}"] = pa.array((mags[b] if b in mags else np.full(x.size, np.nan)).astype(np.float32))
        parts.append(pa.table(cols))
    return pa.concat_tables(parts) if parts else starfield.random_fields(0)


def chunk_stars(cfg: dict, catalogue, first: int, n: int) -> pa.Table:
    if catalogue is None and cfg.get("stratified"):
        return strata.stratified_stars(cfg, first, n)
    if catalogue is None:
        return starfield.random_fields(n, cfg["seed"], cfg["latitude_deg"], cfg["radius_arcsec"],
                                       cfg["inner_radius_arcsec"], mag_limit=cfg["mag_limit"], first_field=first)
    return catalogue_stars(cfg, catalogue, first, n)


def run_chunk(system, cfg: dict, c: int, out_dir: str | None, catalogue=None) -> pa.Table:
    """Fields of chunk c (computed, or read back when its part exists). On a Dask worker the
    system arrives unprepared; one prepared copy per configuration is kept per process."""
    key = hashlib.sha256(cfg["system_toml"].encode()).hexdigest()
    system = _cached_system(key, system)
    first, n = dataset.chunk_rows(cfg, c)
    part = dataset.part_path(out_dir, c) if out_dir else None
    if part is not None:
        # a part written before the science metrics gets them from its own jitter columns
        done = dataset.read_part(part, cfg, c, (science.column_names(system.science),
                                                lambda t: with_science(system, t)))
        if done is not None:
            return done
    stars = chunk_stars(cfg, catalogue, first, n)
    dropped: dict = {}
    stars = drop_without(system, stars, dropped)
    fields = evaluate_fields(system, stars, np.arange(first, first + n, dtype=np.uint64),
                             keepout_arcsec=cfg["keepout_arcsec"], max_stars=cfg["max_stars"],
                             max_ngs=cfg["max_ngs"])
    if cfg.get("stratified"):
        fields = fields.append_column("weight", pa.array(strata.weights(cfg, first, n)))
    fields = fields.replace_schema_metadata({b"dropped_without_band": json.dumps(dropped).encode()})
    if part is not None and cfg.get("details"):
        dataset.write_stars(out_dir, part, stars, cfg)
    if part is not None:
        dataset.write_part(part, fields, cfg, dropped)
    return fields


def run_details(system, cfg: dict, c: int, out_dir: str | None, catalogue=None) -> pa.Table:
    """The per-asterism detail table of chunk c's detail fields (cfg["detail_fields"]): read back
    from ``out_dir/details/part-<c>.parquet`` when it exists (verified like the star parts), else
    computed from the chunk's stars (reproducible per field) and written atomically. A part is
    written only once its chunk's fields are, and recomputed if it is missing, so an interrupted
    run resumes to the same table."""
    first, n = dataset.chunk_rows(cfg, c)
    ids = cfg["detail_fields"]
    ids = np.arange(min(ids, first + n)) if isinstance(ids, int) else np.asarray(ids, dtype=np.int64)
    ids = ids[(ids >= first) & (ids < first + n)].astype(np.uint64)
    part = dataset.detail_path(out_dir, c) if out_dir else None
    if part is not None and part.exists():
        return dataset.read_detail_part(part, cfg, first, n)
    stars = drop_without(system, chunk_stars(cfg, catalogue, first, n), {})
    table = detail_table(system, stars, ids, keepout_arcsec=cfg["keepout_arcsec"], max_stars=cfg["max_stars"],
                         max_ngs=cfg["max_ngs"])
    if part is not None:
        dataset.write_detail_part(part, table, cfg)
    return table
