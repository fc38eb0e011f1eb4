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
import sys
import time
from pathlib import Path

import pyarrow as pa

from .. import starfield
from .._validate import pair
from . import dataset, strata
from .chunks import run_chunk
from .statistics import CoverageResult


class _Progress:
    def __init__(self, total: int, enabled: bool):
        self.total, self.done, self.enabled, self.t0 = total, 0, enabled and total > 0, time.perf_counter()

    def update(self, n: int):
        self.done += n
        if not self.enabled:
            return
        frac = self.done / self.total
        el = time.perf_counter() - self.t0
        eta = el / frac * (1 - frac) if frac > 0 else 0.0
        bar = "#" * int(30 * frac) + "-" * (30 - int(30 * frac))
        sys.stderr.write(f"\r  [{bar}] {self.done:,}/{self.total:,} fields  {self.done / max(el, 1e-9):,.0f}/s  "
                         f"eta {eta:,.0f} s ")
        sys.stderr.flush()
        if self.done >= self.total:
            sys.stderr.write("\n")


def run_coverage(system, n_fields: int = 100_000, seed: int = 0, latitude_deg: float = 90.0, out_dir=None,
                 catalogue=None, client=None, *, pointings=None, radius_arcsec: float | None = None,
                 inner_radius_arcsec: float = 0.0, mag_limit: float = 22.0, keepout_arcsec: float = 2.0,
                 max_stars: int = 8, max_ngs: int = 3, chunk_size: int = 20_000, stratify: int | None = None,
                 details: bool = False, progress: bool = False) -> CoverageResult:
    """Coverage of ``n_fields`` random fields (galactic latitude ``latitude_deg``, field radius
    ``radius_arcsec``, default the system's technical field) for ``system``: best asterism per
    field, parquet parts in ``out_dir`` (optional; resumable), statistics. ``client``: a
    ``dask.distributed.Client`` to spread the chunks over its workers (same result).

    ``catalogue`` (:class:`skycov.Catalogue`): with positions, one field per pointing of
    ``pointings`` [(lon, lat) deg in the catalogue's frame; default its centre] and
    ``n_fields`` is ignored; without positions (a model's magnitude sample), ``n_fields``
    random fields drawn from it. Stars lacking a sensed band are dropped and counted
    (``result.dropped``).

    ``details``: with ``out_dir``, also write the stars of every field (after dropping those
    without a sensed magnitude) as ``out_dir/stars/part-NNNNNN.parquet`` (schema of
    :func:`skycov.starfield.random_fields`), joinable to the fields on field_id / star_id.

    ``stratify`` (fields per stratum): stratified sampling by number of stars — every count
    k = 0 … k_max (Poisson tail < 1e-7) gets ``stratify`` fields of exactly k stars, weighted by
    P(k)/stratify (column ``weight``); statistics use the weights, so rare counts (empty or
    crowded fields) are sampled as well as common ones. ``n_fields`` is then ignored."""
    if catalogue is not None and catalogue.has_positions:
        pts = [catalogue.centre()] if pointings is None else [pair(f"pointings[{i}]", p, "(lon, lat) in degrees")
                                                                for i, p in enumerate(pointings)]
        if not pts:
            raise ValueError("invalid pointings: at least one (lon, lat)")
        n_fields = len(pts)
    elif pointings is not None:
        raise ValueError("invalid pointings: only with a catalogue that has positions")
    stratified = None
    if stratify is not None:
        if catalogue is not None:
            raise ValueError("invalid stratify: stratified sampling uses the star-count model, not a catalogue")
        per = int(stratify)
        if per < 1:
            raise ValueError(f"invalid stratify = {stratify}: fields per stratum, at least 1")
        r_out = system.field_radius_arcsec if radius_arcsec is None else float(radius_arcsec)
        stratified = strata.strata(per, latitude_deg, r_out, inner_radius_arcsec, mag_limit)
        n_fields = per * len(stratified["probabilities"])
    n_fields = int(n_fields)
    if n_fields < 1:
        raise ValueError(f"invalid n_fields = {n_fields}: at least 1")
    if chunk_size < 1:
        raise ValueError(f"invalid chunk_size = {chunk_size}: at least 1")
    radius = system.field_radius_arcsec if radius_arcsec is None else float(radius_arcsec)
    if radius > system.field_radius_arcsec * (1 + 1e-12):
        raise ValueError(f"invalid radius_arcsec = {radius}: beyond the system's technical field "
                         f"({system.field_radius_arcsec:g}'')")
    cfg = dataset.run_config(system, n_fields, seed, latitude_deg, radius, mag_limit, keepout_arcsec, max_stars,
                             max_ngs, chunk_size, inner_radius_arcsec, stratified)
    cfg["details"] = bool(details)
    if catalogue is not None:
        cfg["catalogue"] = {"source": catalogue.source, "report": catalogue.report, "rows": len(catalogue),
                            "area_deg2": catalogue.area_deg2, "frame": catalogue.frame}
        if catalogue.has_positions:
            cfg["pointings"] = pts
    else:
        starfield.StarCountModel(latitude_deg)  # validate early
    if out_dir is not None:
        dataset.prepare_out_dir(out_dir, cfg)
    n_chunks = math.ceil(n_fields / chunk_size)
    bar = _Progress(n_fields, progress)
    parts = []
    if client is not None:
        futs = [client.submit(run_chunk, system, cfg, c, None if out_dir is None else str(out_dir), catalogue,
                              pure=False) for c in range(n_chunks)]
        for c, fut in enumerate(futs):
            parts.append(fut.result())
            bar.update(parts[-1].num_rows if c < n_chunks else 0)
    else:
        system.prepared()
        for c in range(n_chunks):
            parts.append(run_chunk(system, cfg, c, None if out_dir is None else str(out_dir), catalogue))
            bar.update(parts[-1].num_rows)
    dropped: dict = {}
    for t in parts:
        for b, k in json.loads((t.schema.metadata or {}).get(b"dropped_without_band", b"{}")).items():
            dropped[b] = dropped.get(b, 0) + k
    fields = pa.concat_tables([t.replace_schema_metadata(None) for t in parts])
    return CoverageResult(fields, cfg, None if out_dir is None else Path(out_dir), dropped)
