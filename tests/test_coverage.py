"""Star fields and coverage runs: the sampler against the count tables, the search against
brute force, determinism, resume, and the edge cases of fields."""

import itertools
import math
import os
import subprocess
import sys

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

import skycov
from skycov import coverage, starfield
from tables import same_table


def test_sampler_counts_match_the_tables():
    """Mean number of stars per field brighter than m equals N(≤ m)·area from the tables,
    within 4 standard errors of the Poisson mean (20 000 fields)."""
    n = 20_000
    t = starfield.random_fields(n, seed=3)
    h = t["mag_H"].to_numpy()
    model = starfield.StarCountModel(90.0)
    area = math.pi * 60.0**2 / 3600.0**2
    for m in (14.0, 17.0, 20.0, 22.0):
        lam = float(model.cumulative_per_deg2(m)) * area
        assert abs(np.sum(h <= m) / n - lam) < 4 * math.sqrt(lam / n), m


def test_poisson_probability_of_a_star_matches_the_sampler():
    """The fraction of fields holding at least one star with H ≤ m equals 1 − exp(−N(≤ m)·area)
    within 4 binomial standard errors (the docs/coverage.md validation)."""
    n = 20_000
    t = starfield.random_fields(n, seed=5)
    fid = t["field_id"].to_numpy()
    h = t["mag_H"].to_numpy()
    for m in (15.0, 18.0, 21.0):
        has = np.zeros(n, bool)
        has[fid[h <= m].astype(np.int64)] = True
        p = float(starfield.probability_at_least_one(m))
        assert abs(has.mean() - p) < 4 * math.sqrt(p * (1 - p) / n), m


def test_fields_do_not_depend_on_chunking_and_latitude_is_checked():
    a = starfield.random_fields(300, seed=9)
    b = pa.concat_tables([starfield.random_fields(100, seed=9, first_field=k) for k in (0, 100, 200)])
    assert a.equals(b)
    with pytest.raises(ValueError, match="latitude"):
        starfield.random_fields(10, latitude_deg=10.0)
    with pytest.raises(ValueError, match="mag_limit"):
        starfield.random_fields(10, mag_limit=24.0)
    # fewer stars at lower |b|? no: more (the disk) — b = 30 holds more stars than the pole
    assert starfield.StarCountModel(30).cumulative_per_deg2(20) > starfield.StarCountModel(90).cumulative_per_deg2(20)


def _splitmix_finaliser(z):
    """SplitMix64's output mix (Steele, Lea & Flood 2014, Fig. 1; Vigna's splitmix64.c),
    written here in NumPy as the independent truth of the core's keyed uniforms."""
    with np.errstate(over="ignore"):
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        return z ^ (z >> np.uint64(31))


def _reference_uniforms(seed, field_id, star, draw):
    """The star fields' counter-based hash as it was written in NumPy before it moved to the
    core (skycov ≤ issue #10): key = mix(seed + γ), then two mixes of the spread counters."""
    f = np.asarray(field_id, dtype=np.uint64)
    s = np.asarray(star, dtype=np.uint64)
    with np.errstate(over="ignore"):
        key = _splitmix_finaliser(np.uint64(seed) + np.uint64(0x9E3779B97F4A7C15))
        z = _splitmix_finaliser(key ^ (f * np.uint64(0xD1B54A32D192ED03)))
        counters = s * np.uint64(0xABC98388FB8FAC03) + np.uint64(draw) * np.uint64(0x8CB92BA72F3D8DD7)
        z = _splitmix_finaliser(z ^ counters)
    return ((z >> np.uint64(11)).astype(np.float64) + 0.5) / 2.0**53


def test_star_field_uniforms_are_the_core_splitmix_bit_for_bit():
    """skycov.starfield.uniforms calls the core's RNG (one SplitMix64, crates/skycov-core/src/
    math/rng.rs); it equals the NumPy hash it replaced exactly (==, not approx: a field of a seed
    must not change), over extreme seeds, field ids and stars, with broadcasting. Pinned: seed
    0, field 0, star 0, draw 3 gives 0.5412796482484741 (the pre-move NumPy value)."""
    rng = np.random.default_rng(1)
    fid = np.concatenate([np.array([0, 1, 2**63, 2**64 - 1], dtype=np.uint64),
                          rng.integers(0, 2**63, 2000, dtype=np.uint64)])
    star = np.concatenate([np.array([0, 5, 7, 0xFFFFFFFF], dtype=np.uint64),
                           rng.integers(0, 2**32, 2000, dtype=np.uint64)])
    for seed in (0, 7, 2**63 + 5, 2**64 - 1):
        for draw in (0, 1, 5):
            got = starfield.uniforms(seed, fid, star, draw)
            np.testing.assert_array_equal(got, _reference_uniforms(seed, fid, star, draw))
    assert starfield.uniforms(0, 0, 0, 3) == 0.5412796482484741
    # broadcasting as before: one star index against many fields, a scalar pair
    np.testing.assert_array_equal(starfield.uniforms(9, fid[:10], 0xFFFFFFFF, 0),
                                  _reference_uniforms(9, fid[:10], 0xFFFFFFFF, 0))
    assert starfield.uniforms(9, fid[:6].reshape(2, 3), 4, 2).shape == (2, 3)
    # a field's stars, end to end: the first star of field 10⁹ at b = 40°, seed 12345 (pinned
    # from the NumPy-hash version: x = r cos θ with r, θ from draws 1, 2)
    t = starfield.random_fields(1, seed=12345, latitude_deg=40, first_field=10**9)
    u_r, u_t = (float(_reference_uniforms(12345, 10**9, 0, d)) for d in (1, 2))
    assert t.num_rows > 0  # 8.6 stars expected at b = 40° to H = 22
    # (to 1e-15: NumPy's vectorised cos may differ from libm's by an ulp)
    assert t["x_arcsec"][0].as_py() == pytest.approx(math.sqrt(u_r * 60.0**2) * math.cos(2 * math.pi * u_t), rel=1e-15)


def test_search_equals_brute_force(harmoni):
    """For 40 fields the best asterism of the Rust search (keep-out merging, pruning) equals the
    minimum over every asterism of 1–3 of its usable stars evaluated one by one (1e-12)."""
    stars = starfield.random_fields(40, seed=11, mag_limit=20.0)
    f = coverage.evaluate_fields(harmoni, stars, np.arange(40, dtype=np.uint64), keepout_arcsec=0.0)
    fid = stars["field_id"].to_numpy()
    for k in range(40):
        sub = stars.filter(pa.array(fid == k))
        if sub.num_rows == 0:
            assert not f["valid"][k].as_py()
            continue
        rows = [(x, y, {"H": m}) for x, y, m in zip(sub["x_arcsec"].to_pylist(), sub["y_arcsec"].to_pylist(),
                                                      sub["mag_H"].to_pylist(), strict=True)]
        singles = [skycov.evaluate_asterism(harmoni, [r]) for r in rows]
        usable = [i for i, r in enumerate(singles) if r.valid]
        order = sorted(usable, key=lambda i: rows[i][2]["H"])[:8]
        best = min((skycov.evaluate_asterism(harmoni, [rows[i] for i in c]).jitter_mas
                    for n in (1, 2, 3) for c in itertools.combinations(order, n)), default=None)
        if best is None:
            assert not f["valid"][k].as_py()
        else:
            assert f["jitter_mas"][k].as_py() == pytest.approx(best, rel=1e-12)


def test_empty_crowded_and_coincident_fields(harmoni):
    """An empty field is kept invalid with the open-loop jitter; a field of 300 stars works; two
    coincident stars are merged by the keep-out (their fluxes add)."""
    rng = np.random.default_rng(2)
    n = 300
    r = 60 * np.sqrt(rng.uniform(0, 1, n))
    th = rng.uniform(0, 2 * np.pi, n)
    crowded = {"field_id": np.full(n, 1, np.uint64), "star_id": np.arange(n, dtype=np.uint32),
               "x_arcsec": r * np.cos(th), "y_arcsec": r * np.sin(th)}
    for b in starfield.BANDS_OUT:
        crowded[f"mag_{b}"] = rng.uniform(15, 21, n).astype(np.float32)
    pair = {"field_id": np.full(2, 2, np.uint64), "star_id": np.arange(2, dtype=np.uint32),
            "x_arcsec": np.array([20.0, 20.0]), "y_arcsec": np.array([5.0, 5.0])}
    for b in starfield.BANDS_OUT:
        pair[f"mag_{b}"] = np.array([18.0, 18.0], np.float32)
    t = pa.concat_tables([pa.table(crowded), pa.table(pair)])
    t = t.cast(pa.schema([(f.name, f.type) for f in starfield.random_fields(1).schema]))
    f = coverage.evaluate_fields(harmoni, t, np.array([0, 1, 2], np.uint64))
    assert not f["valid"][0].as_py() and f["n_stars"][0].as_py() == 0
    ol = np.array(harmoni.prepared().open_loop)
    assert f["jitter_mas"][0].as_py() == pytest.approx(math.sqrt(0.5 * ol.sum()), rel=1e-12)
    assert f["valid"][1].as_py() and f["n_stars"][1].as_py() <= 300
    assert f["n_stars"][2].as_py() == 1
    one = skycov.evaluate_asterism(harmoni, [(20.0, 5.0, {"H": 18.0 - 2.5 * math.log10(2.0)})])
    assert f["jitter_mas"][2].as_py() == pytest.approx(one.jitter_mas, rel=1e-9)


def test_chunking_resume_and_refusal(harmoni, tmp_path):
    """The same fields whatever the chunk size; an interrupted run (a part missing, a stray
    temporary file) resumes to the same dataset; another configuration in the same directory is
    refused; the parts carry the system TOML, seed and version in their schema metadata."""
    a = coverage.run_coverage(harmoni, n_fields=3000, seed=4, chunk_size=1000, out_dir=tmp_path / "a")
    b = coverage.run_coverage(harmoni, n_fields=3000, seed=4, chunk_size=700)
    assert same_table(a.fields, b.fields)
    parts = sorted((tmp_path / "a" / "fields").glob("part-*.parquet"))
    assert len(parts) == 3
    meta = pq.read_schema(parts[0]).metadata
    assert b"system_toml" in meta and meta[b"seed"] == b"4" and b"skycov_version" in meta
    parts[1].unlink()
    (tmp_path / "a" / "fields" / ".part-000001.parquet.tmp-999").write_bytes(b"truncated")
    c = coverage.run_coverage(harmoni, n_fields=3000, seed=4, chunk_size=1000, out_dir=tmp_path / "a")
    assert same_table(c.fields, a.fields)
    ds = pq.read_table(tmp_path / "a" / "fields")
    assert ds.num_rows == 3000
    with pytest.raises(ValueError, match="another configuration"):
        coverage.run_coverage(harmoni, n_fields=3000, seed=5, chunk_size=1000, out_dir=tmp_path / "a")


def test_thread_count_does_not_change_the_result(tmp_path):
    """A run with one worker thread (separate process, RAYON_NUM_THREADS=1) writes the same
    fields as one with all threads. Each subprocess builds everything at its thread count — the
    spot table with its window response, the science table, the core's tables: the shared tables
    (skycov.system.table_cache) live in one process, so nothing is taken from this one.

    The HARMONI preset on a 20″ technical field: its spot table has the nodes 0, 5, 10, 15, 20″,
    the first four at the response's first 64 frames, the last one spending more in chunks until
    its floor target (docs/system.md: 64 frames at 0–15″, 768–2048 beyond; 1280 here, measured)
    — every code path of the preset's 60″ table (PSDs, long exposures, calibration, first frames,
    extra chunks, the floor's stopping rule; the covariance, controller and horizon tables; the
    search) on 1536 frames against ≥ 7168 at 60″ (nine nodes beyond 15″), which each process
    would otherwise pay (≈ 35 CPU-s)."""
    code = ("import sys, skycov; from skycov import coverage; "
            "r = coverage.run_coverage(skycov.System.harmoni_ltao(field_radius_arcsec=20.0), n_fields=2000, seed=8, "
            "chunk_size=1000, out_dir=sys.argv[1])")
    for name, threads in (("one", "1"), ("all", str(os.cpu_count() or 2))):
        env = dict(os.environ, RAYON_NUM_THREADS=threads)
        subprocess.run([sys.executable, "-c", code, str(tmp_path / name)], env=env, check=True)
    for k in range(2):
        a = pq.read_table(tmp_path / "one" / "fields" / f"part-{k:06d}.parquet")
        b = pq.read_table(tmp_path / "all" / "fields" / f"part-{k:06d}.parquet")
        assert same_table(a, b)


def test_coverage_statistics(harmoni, tmp_path):
    """Curve and summary are consistent: coverage_at equals the curve; Wilson intervals bracket
    the estimate; the plot is written. Pinned: each summary coverage equals the fraction counted
    by hand (1e-15) with Wilson's closed-form interval written out here (1e-12), and the
    textbook 50/100 interval [0.40383, 0.59617] (1e-5, its printed digits)."""
    r = coverage.run_coverage(harmoni, n_fields=2000, seed=1, chunk_size=1000)
    c = r.curve
    i = int(np.argmin(np.abs(c["threshold_mas"].to_numpy() - 2.0)))
    assert r.coverage_at(2.0) == pytest.approx(c["coverage"][i].as_py())
    s = r.summary()
    for cov, lo, hi in s["coverage"].values():
        assert lo <= cov <= hi
    assert abs(sum(s["by_n_ngs"].values()) - 1.0) < 1e-12
    p = r.plot(tmp_path / "cov.png")
    assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # pinned: the coverage at each threshold is the fraction of fields counted here by hand, and
    # its interval is Wilson's closed form [Wilson 1927], (p + z²/2n ± z√(p(1−p)/n + z²/4n²))/(1 + z²/n)
    j = r.fields["jitter_mas"].to_numpy()
    z, n = 1.959963984540054, j.size
    for t, (cov, lo, hi) in s["coverage"].items():
        p = np.count_nonzero(j <= t) / n
        half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
        assert cov == pytest.approx(p, abs=1e-15)
        assert (lo, hi) == pytest.approx(((p + z * z / (2 * n) - half) / (1 + z * z / n),
                                          (p + z * z / (2 * n) + half) / (1 + z * z / n)), rel=1e-12)
    # textbook value: 50 of 100 → [0.4038, 0.5962] (Wilson 95 %)
    lo, hi = coverage.wilson_interval(50, 100)
    assert (float(lo), float(hi)) == pytest.approx((0.40383, 0.59617), abs=1e-5)


def test_dask_equals_local(harmoni_preset, tmp_path):
    """Two worker processes of a dask.distributed LocalCluster write the same parts and return
    the same fields as a local run (bitwise, NaN = NaN); the system pickles by its parameters.
    The preset as shipped, prepared once for the session: the workers prepare their own copy
    (the pickle drops the kernel's preparation), the local run reuses the session's."""
    distributed = pytest.importorskip("distributed")
    system = harmoni_preset
    local = coverage.run_coverage(system, n_fields=1500, seed=6, chunk_size=500)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        remote = coverage.run_coverage(system, n_fields=1500, seed=6, chunk_size=500, out_dir=tmp_path / "d",
                                       client=client)
    assert same_table(local.fields, remote.fields)
    assert len(list((tmp_path / "d" / "fields").glob("part-*.parquet"))) == 3


def test_stratified_sampling_reweights_to_the_plain_estimate(harmoni):
    """Stratified by number of stars (300 fields per count, Poisson weights), the weighted
    coverage at 1 and 5 mas and the fraction of valid fields equal the plain run's (20 000
    fields) within 4 combined standard errors; each stratum holds exactly its star count."""
    strat = coverage.run_coverage(harmoni, stratify=300, seed=3, chunk_size=1000)
    plain = coverage.run_coverage(harmoni, n_fields=20_000, seed=3)
    ne = strat.summary()["effective_n_fields"]
    for t in (1.0, 5.0):
        a, b = strat.coverage_at(t), plain.coverage_at(t)
        se = math.sqrt(a * (1 - a) / ne + b * (1 - b) / 20_000)
        assert abs(a - b) < 4 * se + 1e-3, (t, a, b)
    k = strat.fields["field_id"].to_numpy() // 300
    n_stars = strat.fields["n_stars"].to_numpy()
    assert np.all(n_stars <= k) and np.all(n_stars[k == 0] == 0)
    assert strat.fields["weight"].to_numpy().sum() == pytest.approx(1.0, abs=1e-6)


def test_killed_run_resumes_to_the_uninterrupted_dataset(harmoni, tmp_path):
    """A run killed (SIGKILL) after its first parts keeps only complete parts; re-running the
    same command finishes it, and the dataset equals an uninterrupted run's; the star detail
    tables join the fields.

    The killed process runs the session's ``harmoni`` system itself, pickled (as for a Dask
    worker: by its parameters, with its Fourier spot table and its physical window response):
    it prepares the kernel again but does not re-measure the response's frames (≈ 35 CPU-s),
    which this test of kill, files and resume does not exercise; the physics of every field is
    the fixture's, which the in-process runs below use."""
    import pickle
    import signal
    import time

    sent = tmp_path / "system.pickle"
    sent.write_bytes(pickle.dumps(harmoni))
    code = ("import pickle, sys; from pathlib import Path; from skycov import coverage; "
            "system = pickle.loads(Path(sys.argv[2]).read_bytes()); "
            "coverage.run_coverage(system, n_fields=40000, seed=2, chunk_size=2000, "
            "out_dir=sys.argv[1], details=True)")
    out = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-c", code, str(out), str(sent)])
    deadline = time.time() + 120
    while time.time() < deadline and len(list((out / "fields").glob("part-*.parquet"))) < 2:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done = sorted((out / "fields").glob("part-*.parquet"))
    assert 2 <= len(done) < 20
    for p in done:  # every visible part is complete
        assert pq.read_table(p).num_rows == 2000
    resumed = coverage.run_coverage(harmoni, n_fields=40000, seed=2, chunk_size=2000, out_dir=out, details=True)
    whole = coverage.run_coverage(harmoni, n_fields=40000, seed=2, chunk_size=2000)
    assert same_table(resumed.fields, whole.fields)
    stars = pq.read_table(out / "stars")
    f0 = resumed.fields.slice(0, 1).to_pylist()[0]
    mine = stars.filter(pa.array(stars["field_id"].to_numpy() == f0["field_id"]))
    assert set(f0["best_star_ids"]) <= set(mine["star_id"].to_pylist())


def test_dataset_reads_in_pandas_polars_and_duckdb(tmp_path, harmoni):
    """The parquet dataset of a run is one table for pandas, polars and DuckDB (test extras)."""
    coverage.run_coverage(harmoni, n_fields=1500, chunk_size=500, out_dir=tmp_path)
    pd = pytest.importorskip("pandas")
    assert len(pd.read_parquet(tmp_path / "fields")) == 1500
    pl = pytest.importorskip("polars")
    assert pl.read_parquet(str(tmp_path / "fields" / "*.parquet")).height == 1500
    duckdb = pytest.importorskip("duckdb")
    n = duckdb.sql(f"SELECT count(*) FROM '{tmp_path}/fields/*.parquet' WHERE jitter_mas > 0").fetchall()[0][0]
    assert n == 1500


def test_out_dir_at_a_file_is_a_named_error(harmoni, tmp_path):
    f = tmp_path / "x"
    f.write_text("")
    with pytest.raises(ValueError, match=r"invalid out_dir = '.*x': an existing file; give a directory"):
        coverage.run_coverage(harmoni, n_fields=10, out_dir=f)
    with pytest.raises(ValueError, match=r"invalid out_dir = '.*x/y': cannot create the directory"):
        coverage.run_coverage(harmoni, n_fields=10, out_dir=f / "y")


@pytest.mark.parametrize("pointing", [(1.0,), (1.0, 2.0, 3.0), "ab"])
def test_api_pointings_must_be_pairs(harmoni, pointing):
    cat = skycov.Catalogue([150.0], [2.0], {"H": [15.0]})
    with pytest.raises(ValueError, match=r"invalid pointings\[0\] = .*: \(lon, lat\) in degrees"):
        coverage.run_coverage(harmoni, catalogue=cat, pointings=[pointing])

