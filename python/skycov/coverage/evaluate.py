"""The best asterism of each star field (the Rust search) and the fields table (docs/coverage.md):
:data:`FIELDS_SCHEMA`, then the science metrics of the system's ``[science]`` bands
(:func:`with_science`: ``strehl_<band>``, ``ee_<band>``)."""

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
    return with_science(system, pa.table(cols, schema=FIELDS_SCHEMA), science)


def with_science(system, fields: pa.Table, science=(0.0, 0.0)) -> pa.Table:
    """``fields`` with the science metrics of each field's jitter ellipse appended (or replaced):
    ``strehl_<band>`` and ``ee_<band>`` (energy in the ``science.spaxel_mas`` square) for every band
    of ``system.science``, interpolated in :meth:`skycov.System.science_table` (science PSF in the
    direction ``science``, arcsec). An invalid field has its open-loop jitter, hence its metrics."""
    from ..system import science as sci

    cols = sci.columns(system, fields["jitter_x_mas"].to_numpy(), fields["jitter_y_mas"].to_numpy(),
                       (float(science[0]), float(science[1])))
    for name, v in cols.items():
        i = fields.schema.get_field_index(name)
        col = pa.array(np.asarray(v, dtype=np.float64))
        fields = fields.set_column(i, name, col) if i >= 0 else fields.append_column(name, col)
    return fields


def _merge_keepout(x, y, flux, keepout_rad: float):
    """The search's keep-out merging (crates/skycov-core/src/search.rs, ``merge_keepout``): stars
    in order of decreasing flux (ties: input order); a star strictly within the keep-out of a
    brighter kept star adds its flux to it. Returns (kept input indices, their summed fluxes)."""
    order = sorted(range(x.size), key=lambda i: (-flux[i], i))
    kept, fluxes = [], []
    k2 = keepout_rad * keepout_rad
    for i in order:
        for j, m in enumerate(kept):
            if (x[m] - x[i]) ** 2 + (y[m] - y[i]) ** 2 < k2:
                fluxes[j] += flux[i]
                break
        else:
            kept.append(i)
            fluxes.append(float(flux[i]))
    return kept, fluxes


def field_asterisms(system, arrays, keepout_arcsec: float, max_stars: int, max_ngs: int):
    """The asterisms the search evaluates in one field (its kernel star arrays): the merged stars'
    arrays, and the subsets (indices into them) in the search's order — k = 1 … max_ngs stars,
    lexicographic in the brightness ranking of the ``max_stars`` brightest usable merged stars,
    none with two stars closer than ``pickoff.min_separation_arcsec``.
    Usable = SNR above the threshold at some rate (search.rs `screening_rates`) ⇔ the star alone
    forms a valid asterism. Returns (merged arrays, kept input indices, subsets)."""
    import itertools

    prep = system.prepared()
    x, y, flux = arrays[0], arrays[1], arrays[2]
    kept, fluxes = _merge_keepout(x, y, flux, keepout_arcsec / RAD_TO_ARCSEC)
    merged = tuple(np.ascontiguousarray(a[kept], dtype=float) for a in arrays)
    merged[2][:] = fluxes
    n = len(kept)
    if n == 0:
        return merged, kept, []
    single = prep.core.evaluate_batch(merged, np.arange(n + 1, dtype=np.int64), np.arange(n, dtype=np.int64),
                                      np.zeros(1), np.zeros(1))
    cand = [i for i in range(n) if single["valid"][i]][:max_stars]
    # the pick-off arms' smallest separation, as the core search applies it (search.rs `separated`)
    m2 = (system.pickoff.min_separation_arcsec / RAD_TO_ARCSEC) ** 2
    mx, my = merged[0], merged[1]

    def apart(c) -> bool:
        return all((mx[i] - mx[j]) ** 2 + (my[i] - my[j]) ** 2 >= m2 for i, j in itertools.combinations(c, 2))

    subsets = [list(c) for k in range(1, max_ngs + 1) for c in itertools.combinations(cand, k) if apart(c)]
    return merged, kept, subsets


DETAIL_SCHEMA_HEAD = [("field_id", pa.uint64()), ("asterism_id", pa.uint32()), ("star_ids", pa.list_(pa.uint32())),
                      ("n_stars", pa.uint32()), ("n_used", pa.uint32()), ("valid", pa.bool_()),
                      ("jitter_mas", pa.float64()), ("jitter_x_mas", pa.float64()), ("jitter_y_mas", pa.float64())]


def detail_table(system, stars: pa.Table, field_ids, *, keepout_arcsec: float = 2.0, max_stars: int = 8,
                 max_ngs: int = 3, science=(0.0, 0.0)) -> pa.Table:
    """Every asterism the search evaluates in the fields ``field_ids`` of ``stars`` (issue #13):
    one row per (field, asterism) with field_id, asterism_id (the search's order), star_ids (the
    fields table's ids: a merged star carries the id of its brightest member), n_stars, n_used,
    valid, jitter_mas/_x/_y, var_<term> (mean of the axes, mas²), frame_rate_hz, the science
    metrics and ``chosen`` (the search's best: the first smallest x + y variance). A field
    without a usable star has no row."""
    prep = system.prepared()
    fid = stars["field_id"].to_numpy() if stars.num_rows else np.zeros(0, dtype=np.uint64)
    sid = stars["star_id"].to_numpy() if stars.num_rows else np.zeros(0, dtype=np.uint32)
    rows = {"field_id": [], "asterism_id": [], "star_ids": []}
    merged_all, offsets, indices = [], [0], []
    base = 0
    for f in np.asarray(field_ids, dtype=np.uint64):
        lo, hi = np.searchsorted(fid, f, side="left"), np.searchsorted(fid, f, side="right")
        if hi == lo:
            continue
        arrays = kernel_arrays(system, stars.slice(lo, hi - lo))
        merged, kept, subsets = field_asterisms(system, arrays, keepout_arcsec, max_stars, max_ngs)
        if not subsets:
            continue
        merged_all.append(merged)
        for a, sub in enumerate(subsets):
            rows["field_id"].append(int(f))
            rows["asterism_id"].append(a)
            rows["star_ids"].append([int(sid[lo + kept[j]]) for j in sub])
            indices.extend(base + j for j in sub)
            offsets.append(len(indices))
        base += len(kept)
    if not merged_all:
        empty = {name: pa.array([], t) for name, t in DETAIL_SCHEMA_HEAD}
        for name, _ in TERMS:
            empty[name] = pa.array([], pa.float64())
        empty["frame_rate_hz"] = pa.array([], pa.float64())
        empty["chosen"] = pa.array([], pa.bool_())
        return with_science(system, pa.table(empty), science)
    # every kernel array (7 with the physical noise model: a 6-array tuple silently means analytic)
    arrays = tuple(np.ascontiguousarray(np.concatenate([m[k] for m in merged_all]))
                   for k in range(len(merged_all[0])))
    b = prep.core.evaluate_batch(arrays, np.array(offsets, dtype=np.int64), np.array(indices, dtype=np.int64),
                                 np.array([science[0] / RAD_TO_ARCSEC]), np.array([science[1] / RAD_TO_ARCSEC]))
    vx = sum(b[f"{k}_x"] for _, k in TERMS)
    vy = sum(b[f"{k}_y"] for _, k in TERMS)
    field = np.array(rows["field_id"], dtype=np.uint64)
    chosen = np.zeros(field.size, bool)
    tot = vx + vy
    for f in np.unique(field):
        idx = np.flatnonzero(field == f)
        chosen[idx[int(np.argmin(tot[idx]))]] = True  # argmin: the first of equal totals, as the search
    valid = b["valid"]
    cols = {"field_id": pa.array(field), "asterism_id": pa.array(np.array(rows["asterism_id"], dtype=np.uint32)),
            "star_ids": pa.array(rows["star_ids"], pa.list_(pa.uint32())),
            "n_stars": pa.array(np.diff(offsets).astype(np.uint32)), "n_used": pa.array(b["n_used"].astype(np.uint32)),
            "valid": pa.array(valid), "jitter_mas": pa.array(one_axis_rms(vx, vy)),
            "jitter_x_mas": pa.array(np.sqrt(vx)), "jitter_y_mas": pa.array(np.sqrt(vy))}
    for name, k in TERMS:
        cols[name] = pa.array(0.5 * (b[f"{k}_x"] + b[f"{k}_y"]))
    cols["frame_rate_hz"] = pa.array(np.where(valid, prep.frame_rates_hz[b["rate_index"]], np.nan))
    cols["chosen"] = pa.array(chosen)
    return with_science(system, pa.table(cols), science)
