"""End-to-end coverage benchmark (results in docs/performance.md): python bench/coverage.py

HARMONI LTAO preset at the galactic pole, 1' radius, H ≤ 22 star fields: sampling, star
preparation (photometry, spot), the Rust asterism search, statistics and parquet output, for
10⁴, 10⁵ and 10⁶ fields. Reports fields per second, the share of each stage (measured on the
10⁵ run by timing the stages separately) and the peak resident memory (ru_maxrss) of a fresh
process per size."""

from __future__ import annotations

import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time


def child(n: int) -> None:
    import numpy as np

    import skycov
    from skycov import coverage, starfield

    system = skycov.System.harmoni_ltao()
    t0 = time.perf_counter()
    system.prepared()
    t_prep = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        res = coverage.run_coverage(system, n_fields=n, seed=1, out_dir=d)
        res.summary()
        _ = res.curve
        t_run = time.perf_counter() - t0
    out = {"n": n, "prep_s": t_prep, "run_s": t_run, "fields_per_s": n / t_run,
           "coverage_5mas": res.coverage_at(5.0),
           "maxrss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}
    if n == 100_000:
        # stage shares on one chunk size's worth of work
        t0 = time.perf_counter()
        stars = starfield.random_fields(n, seed=1)
        t_sample = time.perf_counter() - t0
        t0 = time.perf_counter()
        arrays = coverage.kernel_arrays(system, stars)
        t_stars = time.perf_counter() - t0
        fid = stars["field_id"].to_numpy()
        offsets = np.concatenate([[0], np.cumsum(np.bincount(fid.astype(np.int64), minlength=n))]).astype(np.int64)
        t0 = time.perf_counter()
        system.prepared().core.search_fields(arrays, offsets, (0.0, 0.0), 2.0 / 206264.806, 8, 3)
        t_search = time.perf_counter() - t0
        out["stages_s"] = {"sampling": t_sample, "photometry+spot": t_stars, "search (Rust)": t_search,
                           "tables+statistics+parquet": max(t_run - t_sample - t_stars - t_search, 0.0)}
    print(json.dumps(out))


def main() -> None:
    import skycov

    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, skycov {skycov.__version__}")
    for n in (10_000, 100_000, 1_000_000):
        r = subprocess.run([sys.executable, __file__, "--child", str(n)], check=True, capture_output=True, text=True)
        out = json.loads(r.stdout.strip().splitlines()[-1])
        print(f"{n:>9,} fields: {out['run_s']:6.1f} s, {out['fields_per_s']:>9,.0f} fields/s, "
              f"peak RSS {out['maxrss_mb']:.0f} MB, coverage(5 mas) {100 * out['coverage_5mas']:.1f} % "
              f"(system preparation {out['prep_s']:.1f} s, not included)")
        if "stages_s" in out:
            tot = sum(out["stages_s"].values())
            print("    stages: " + ", ".join(f"{k} {100 * v / tot:.0f} %" for k, v in out["stages_s"].items()))


if __name__ == "__main__":
    if "--child" in sys.argv:
        child(int(sys.argv[-1]))
    else:
        main()
