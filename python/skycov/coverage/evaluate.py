"""The best asterism of each star field (the Rust search) and the fields table (docs/coverage.md)."""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from ..system.physics import star_arrays
from ..units import RAD_TO_ARCSEC, one_axis_rms

TERMS = (("var_tomography", "tomography"), ("var_noise", "noise"), ("var_temporal", "temporal"),
         ("var_windshake", "windshake"), ("var_vibration", "vibration"), ("var_telescope_jitter", "telescope_jitter"))

FIELDS_SCHEMA = pa.schema([
    ("field_id", pa.uint64()), ("n_stars", pa.uint32()), ("n_usable", pa.uint32()), ("best_n_ngs", pa.uint32()),
    ("best_star_ids", pa.list_(pa.uint32())), ("jitter_mas", pa.float64()), ("jitter_x_mas", pa.float64()),
    ("jitter_y_mas", pa.float64()), *[(name, pa.float64()) for name, _ in TERMS], ("frame_rate_hz", pa.float64()),
    ("best_mag_H", pa.float32()),
    ("controller", pa.string()), ("valid", pa.bool_()),
])


def kernel_arrays(system, stars: pa.Table):
    """The kernel's star arrays of a stars table (schema of :func:`skycov.starfield.random_fields`)."""
    x = stars["x_arcsec"].to_numpy()
    y = stars["y_arcsec"].to_numpy()
    mags = {b: stars[f"mag_{b}"].to_numpy().astype(float) for b in system.lowfs.sensed_bands}
    return star_arrays(system, x, y, system.star_flux(mags), mags)


def evaluate_fields(system, stars: pa.Table, field_ids: np.ndarray, *, keepout_arcsec: float = 2.0,
                    max_stars: int = 8, max_ngs: int = 3, science=(0.0, 0.0)) -> pa.Table:
    """Best asterism of each field of ``field_ids`` from ``stars`` (sorted by field_id; the
    schema of :func:`skycov.starfield.random_fields`): the fields table (docs/coverage.md)."""
    prep = system.prepared()
    fid = stars["field_id"].to_numpy() if stars.num_rows else np.zeros(0, dtype=np.uint64)
    if np.any(np.diff(fid.astype(np.int64)) < 0):
        raise ValueError("invalid stars: rows must be sorted by field_id")
    lo = np.searchsorted(fid, field_ids, side="left")
    hi = np.searchsorted(fid, field_ids, side="right")
    if stars.num_rows and (lo[1:] < hi[:-1]).any():
        raise ValueError("invalid field_ids: must be increasing")
    # CSR over the fields (stars of fields not listed are dropped): row j of field f is
    # stars[lo[f] + j − offsets[f]]
    counts = hi - lo
    offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    take = np.repeat(lo - offsets[:-1], counts) + np.arange(offsets[-1])
    sub = stars.take(pa.array(take, pa.int64())) if stars.num_rows else stars
    if sub.num_rows:
        arrays = kernel_arrays(system, sub)
        star_id = sub["star_id"].to_numpy()
    else:
        arrays = tuple(np.zeros(0) for _ in range(6))
        star_id = np.zeros(0, dtype=np.uint32)
    b = prep.core.search_fields(arrays, offsets, (science[0] / RAD_TO_ARCSEC, science[1] / RAD_TO_ARCSEC),
                                keepout_arcsec / RAD_TO_ARCSEC, int(max_stars), int(max_ngs))
    vx = sum(b[f"{k}_x"] for _, k in TERMS)
    vy = sum(b[f"{k}_y"] for _, k in TERMS)
    best = b["best_stars"]
    n_ngs = b["n_ngs"]
    # local indices (−1 pads after the n_ngs used ones) → rows of sub → star_id, brightest H
    used = best >= 0
    rows = np.where(used, offsets[:-1, None] + best, 0)
    ids = pa.ListArray.from_arrays(pa.array(np.concatenate([[0], np.cumsum(n_ngs)]), pa.int32()),
                                   pa.array(star_id[rows[used]], pa.uint32()))
    best_h = np.full(len(field_ids), np.nan, dtype=np.float32)
    if sub.num_rows:
        mag_h = sub["mag_H"].to_numpy()
        bright = np.where(used, mag_h[rows], np.float32(np.inf)).min(axis=1)
        best_h = np.where(n_ngs > 0, bright, best_h).astype(np.float32)
    valid = b["valid"]
    cols = {
        "field_id": pa.array(np.asarray(field_ids, dtype=np.uint64)),
        "n_stars": pa.array(b["n_stars"].astype(np.uint32)),
        "n_usable": pa.array(b["n_usable"].astype(np.uint32)),
        "best_n_ngs": pa.array(n_ngs.astype(np.uint32)),
        "best_star_ids": ids,
        "jitter_mas": pa.array(one_axis_rms(vx, vy)),
        "jitter_x_mas": pa.array(np.sqrt(vx)),
        "jitter_y_mas": pa.array(np.sqrt(vy)),
    }
    for name, k in TERMS:
        cols[name] = pa.array(0.5 * (b[f"{k}_x"] + b[f"{k}_y"]))
    cols["frame_rate_hz"] = pa.array(np.where(valid, prep.frame_rates_hz[b["rate_index"]], np.nan))
    cols["best_mag_H"] = pa.array(best_h)
    cols["controller"] = pa.array(np.where(valid, system.loop.controller, "none").astype(object), pa.string())
    cols["valid"] = pa.array(valid)
    return pa.table(cols, schema=FIELDS_SCHEMA)
