"""Sky coverage: the best asterism of many star fields, coverage statistics, parquet datasets.

    import skycov
    res = skycov.run_coverage(skycov.System.harmoni_ltao(), n_fields=100_000, seed=1)
    res.coverage_at(5.0), res.summary(), res.plot("coverage.png")

Fields are processed in chunks (``chunk_size`` fields, :mod:`.chunks`); with ``out_dir`` each
chunk is a part of a resumable parquet dataset (:mod:`.dataset`).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pyarrow as pa

from .. import starfield
from .._validate import bad, boolean, number, pair, positive, whole
from .._validate import seed as seed_
from ..progress import Progress
from . import dataset, strata
from .chunks import run_chunk, run_details
from .statistics import CoverageResult

#: the largest keep-out accepted, arcsec: probe keep-outs are a few arcsec (HARMONI's 2''); 60''
#: already merges a whole 1' field into one star
MAX_KEEPOUT_ARCSEC = 60.0
#: fields held in memory per chunk (~1 kB each with their stars)
MAX_CHUNK = 10_000_000
#: fields per run: the fields table is returned in memory (~150 B a field) and 10¹² fields would
#: take months at ~10⁵ fields/s
MAX_FIELDS = 10**12
#: fields of a per-asterism detail table: ~25–90 asterisms a field (8 stars, 1–3 NGS: 92), held in
#: memory with the fields table
MAX_DETAIL_FIELDS = 100_000


def detail_ids(detail_fields, n_fields: int) -> list[int] | int | None:
    """``detail_fields`` checked: K (the first K fields) or a list of field ids (sorted, unique,
    each below ``n_fields``); None or 0 for none."""
    if detail_fields is None:
        return None
    if isinstance(detail_fields, int | np.integer) and not isinstance(detail_fields, bool):
        k = whole("detail_fields", detail_fields, lo=0, hi=MAX_DETAIL_FIELDS,
                  what=f"K (the first K fields, at most {MAX_DETAIL_FIELDS}) or a list of field ids")
        return min(k, n_fields) or None
    if isinstance(detail_fields, str | bytes) or not hasattr(detail_fields, "__len__"):
        raise bad("detail_fields", detail_fields, "K (the first K fields) or a list of field ids")
    if len(detail_fields) > MAX_DETAIL_FIELDS:
        raise bad("detail_fields", f"{len(detail_fields)} field ids", f"at most {MAX_DETAIL_FIELDS}")
    ids = sorted({whole(f"detail_fields[{i}]", v, lo=0, hi=n_fields - 1,
                        what=f"a field id 0 … {n_fields - 1} of this run") for i, v in enumerate(detail_fields)})
    return ids or None


def configure(system, n_fields: int = 100_000, seed: int = 0, latitude_deg: float | None = None, out_dir=None,
              catalogue=None, *, pointings=None, radius_arcsec: float | None = None,
              inner_radius_arcsec: float | None = None, mag_limit: float | None = None, keepout_arcsec: float = 2.0,
              max_stars: int = 8, max_ngs: int | None = None,
              chunk_size: int = 20_000, stratify: int | None = None, details: bool = False,
              detail_fields=None) -> dict:
    """The run's configuration from the arguments of :func:`run_coverage`, every argument checked
    by name — cheap: no preparation of the system, so callers (the CLI) check a run before the
    seconds-long preparation. Arguments a run would ignore are refused."""
    has_pos = catalogue is not None and catalogue.has_positions
    # the hardware limits' defaults come from the system's [pickoff] (docs/system.md "Hardware limits")
    if inner_radius_arcsec is None:
        inner_radius_arcsec = 0.0 if has_pos else system.pickoff.field_inner_radius_arcsec
    if max_ngs is None:
        max_ngs = system.pickoff.max_ngs
    if catalogue is not None:
        if latitude_deg is not None:
            raise bad("latitude_deg", latitude_deg, "not with a catalogue (its stars are used, not the star counts)")
        if mag_limit is not None:
            raise bad("mag_limit", mag_limit, "not with a catalogue (its magnitudes are used as they are)")
    latitude_deg = 90.0 if latitude_deg is None else latitude_deg
    mag_limit = 22.0 if mag_limit is None else mag_limit
    if has_pos:
        pts = [catalogue.centre()] if pointings is None else [pair(f"pointings[{i}]", p, "(lon, lat) in degrees")
                                                                for i, p in enumerate(pointings)]
        if not pts:
            raise ValueError("invalid pointings: at least one (lon, lat)")
        for i, (_, lat) in enumerate(pts):
            number(f"pointings[{i}] latitude", lat, lo=-90.0, hi=90.0, unit="deg")
        if inner_radius_arcsec:
            raise bad("inner_radius_arcsec", inner_radius_arcsec,
                      "0 with a positioned catalogue (its fields are disks around the pointings)")
        n_fields = len(pts)
    elif pointings is not None:
        raise ValueError("invalid pointings: only with a catalogue that has positions")
    seed = seed_("seed", seed)
    details = boolean("details", details)
    if details and out_dir is None:
        raise bad("details", True, "only with out_dir (the star tables are written into the dataset)")
    radius = system.field_radius_arcsec if radius_arcsec is None else \
        positive("radius_arcsec", radius_arcsec, unit="arcsec")
    if radius > system.field_radius_arcsec * (1 + 1e-12):
        raise ValueError(f"invalid radius_arcsec = {radius}: beyond the system's technical field "
                         f"({system.field_radius_arcsec:g}'')")
    inner = number("inner_radius_arcsec", inner_radius_arcsec, lo=0.0, unit="arcsec")
    if inner >= radius:
        raise bad("inner_radius_arcsec", inner_radius_arcsec, f"below the field radius ({radius:g} arcsec)")
    keepout = number("keepout_arcsec", keepout_arcsec, lo=0.0, hi=MAX_KEEPOUT_ARCSEC, unit="arcsec")
    max_stars = whole("max_stars", max_stars, lo=1, hi=16)
    max_ngs = whole("max_ngs", max_ngs, lo=1, hi=4)
    if max_ngs > system.pickoff.max_ngs:
        raise bad("max_ngs", max_ngs, f"at most the system's pick-off arms, pickoff.max_ngs = {system.pickoff.max_ngs}")
    chunk_size = whole("chunk_size", chunk_size, lo=1, hi=MAX_CHUNK)
    mag_limit = number("mag_limit", mag_limit, hi=starfield.COMPLETE_H,
                       unit=f"(H: the star-count tables are complete to H = {starfield.COMPLETE_H:g})")
    stratified = None
    if stratify is not None:
        if catalogue is not None:
            raise ValueError("invalid stratify: stratified sampling uses the star-count model, not a catalogue")
        per = whole("stratify", stratify, lo=1, hi=MAX_FIELDS, what="a whole number of fields per stratum, 1 … 10**12")
        stratified = strata.strata(per, latitude_deg, radius, inner, mag_limit)
        n_fields = per * len(stratified["probabilities"])
    n_fields = whole("n_fields", n_fields, lo=1, hi=MAX_FIELDS)
    if catalogue is None:
        starfield.StarCountModel(latitude_deg)  # validate early
    cfg = dataset.run_config(system, n_fields, seed, latitude_deg, radius, mag_limit, keepout, max_stars,
                             max_ngs, chunk_size, inner, stratified)
    cfg["details"] = details
    ids = detail_ids(detail_fields, n_fields)
    if ids is not None:  # the key only when set: a run without it keeps its configuration hash
        cfg["detail_fields"] = ids
    if catalogue is not None:
        cfg["catalogue"] = {"source": catalogue.source, "report": catalogue.report, "rows": len(catalogue),
                            "area_deg2": catalogue.area_deg2, "frame": catalogue.frame}
        if has_pos:
            cfg["pointings"] = pts
    return cfg


def run_coverage(system, n_fields: int = 100_000, seed: int = 0, latitude_deg: float | None = None, out_dir=None,
                 catalogue=None, client=None, *, pointings=None, radius_arcsec: float | None = None,
                 inner_radius_arcsec: float | None = None, mag_limit: float | None = None, keepout_arcsec: float = 2.0,
                 max_stars: int = 8, max_ngs: int | None = None, chunk_size: int = 20_000, stratify: int | None = None,
                 details: bool = False, detail_fields=None, progress: bool = False) -> CoverageResult:
    """Coverage of ``n_fields`` random fields (galactic latitude ``latitude_deg``, default 90;
    field radius ``radius_arcsec``, default the system's technical field; stars to H =
    ``mag_limit``, default 22) for ``system``: best asterism per field, parquet parts in
    ``out_dir`` (optional; resumable), statistics. ``client``: a ``dask.distributed.Client`` to
    spread the chunks over its workers (same result). ``seed``: a whole number 0 … 2⁶⁴ − 1.

    ``catalogue`` (:class:`skycov.Catalogue`): with positions, one field per pointing of
    ``pointings`` [(lon, lat) deg in the catalogue's frame; default its centre] and
    ``n_fields`` is ignored; without positions (a model's magnitude sample), ``n_fields``
    random fields drawn from it. Stars lacking a sensed band are dropped and counted
    (``result.dropped``). ``latitude_deg`` and ``mag_limit`` are refused with a catalogue.

    ``details``: with ``out_dir``, also write the stars of every field (after dropping those
    without a sensed magnitude) as ``out_dir/stars/part-NNNNNN.parquet`` (schema of
    :func:`skycov.starfield.random_fields`), joinable to the fields on field_id / star_id.

    ``detail_fields``: K (the first K fields) or a list of field ids: every asterism the search
    evaluates in those fields, with its terms and ``chosen`` (the field's best), as
    ``result.details`` and, with ``out_dir``, ``out_dir/details/part-NNNNNN.parquet`` per chunk
    (:func:`skycov.coverage.evaluate.detail_table`; docs/coverage.md).

    ``stratify`` (fields per stratum): stratified sampling by number of stars — every count
    k = 0 … k_max (Poisson tail < 1e-7) gets ``stratify`` fields of exactly k stars, weighted by
    P(k)/stratify (column ``weight``); statistics use the weights, so rare counts (empty or
    crowded fields) are sampled as well as common ones. ``n_fields`` is then ignored.

    With ``out_dir`` the run holds the directory's lock until it returns (a second writer is
    refused) and verifies every part it resumes from (docs/guarantees.md)."""
    cfg = configure(system, n_fields, seed, latitude_deg, out_dir, catalogue, pointings=pointings,
                    radius_arcsec=radius_arcsec, inner_radius_arcsec=inner_radius_arcsec, mag_limit=mag_limit,
                    keepout_arcsec=keepout_arcsec, max_stars=max_stars, max_ngs=max_ngs, chunk_size=chunk_size,
                    stratify=stratify, details=details, detail_fields=detail_fields)
    lock = dataset.prepare_out_dir(out_dir, cfg) if out_dir is not None else None
    try:
        parts = _run_chunks(system, cfg, out_dir, catalogue, client, progress)
        detail = _run_details(system, cfg, out_dir, catalogue)
    finally:
        if lock is not None:
            lock.release()
    dropped: dict = {}
    for t in parts:
        for b, k in json.loads((t.schema.metadata or {}).get(b"dropped_without_band", b"{}")).items():
            dropped[b] = dropped.get(b, 0) + k
    fields = pa.concat_tables([t.replace_schema_metadata(None) for t in parts])
    return CoverageResult(fields, cfg, None if out_dir is None else Path(out_dir), dropped, detail)


def _run_details(system, cfg: dict, out_dir, catalogue):
    """The detail table of the run's detail fields, chunk by chunk (read back when its part
    exists), or None."""
    ids = cfg.get("detail_fields")
    if ids is None:
        return None
    ids = np.arange(ids) if isinstance(ids, int) else np.asarray(ids)
    chunks = np.unique(ids // cfg["chunk_size"])
    return pa.concat_tables([run_details(system, cfg, int(c), None if out_dir is None else str(out_dir), catalogue)
                             for c in chunks])


def _run_chunks(system, cfg: dict, out_dir, catalogue, client, progress: bool) -> list:
    n_fields = cfg["n_fields"]
    n_chunks = math.ceil(n_fields / cfg["chunk_size"])
    bar = Progress(n_fields, progress, unit="fields", rate=True)
    parts = []
    if client is not None:
        futs = [client.submit(run_chunk, system, cfg, c, None if out_dir is None else str(out_dir), catalogue,
                              pure=False) for c in range(n_chunks)]
        for fut in futs:
            parts.append(fut.result())
            bar.update(n=parts[-1].num_rows)
    else:
        system.prepared()
        for c in range(n_chunks):
            parts.append(run_chunk(system, cfg, c, None if out_dir is None else str(out_dir), catalogue))
            bar.update(n=parts[-1].num_rows)
    return parts
