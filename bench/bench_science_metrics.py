"""Cost of the science metrics in a coverage run (issue #11; results in docs/performance.md):

    python bench/bench_science_metrics.py [--fields N] [--repeat R]

HARMONI preset at the galactic pole: the science table in the preparation (one on-axis residual
PSD, two bands × a 64 × 64 jitter grid), then ``run_coverage`` of N fields (default 10⁶) with the
metrics (strehl_H/K, ee_H/K per field) and without them (``with_science`` replaced by the
identity for that run only), interleaved R times (default 2) in one process, and the metrics'
own cost (``with_science`` on the finished fields table). Wall times; the machine is shared, so
the medians of the interleaved runs are compared."""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fields", type=int, default=1_000_000)
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args()

    import skycov
    from skycov.coverage import evaluate

    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}, "
          f"skycov {skycov.__version__}")
    system = skycov.System.harmoni_ltao()
    t0 = time.perf_counter()
    system.prepared()
    t_prep = time.perf_counter() - t0
    fresh = skycov.System.harmoni_ltao()
    t0 = time.perf_counter()
    fresh.science_table()
    t_table = time.perf_counter() - t0
    print(f"preparation {t_prep:.1f} s, of which the science table {t_table:.2f} s (timed again on a fresh system)")

    real = evaluate.with_science
    times = {"with metrics": [], "without metrics": []}
    res = None
    for _ in range(args.repeat):
        for label in times:
            evaluate.with_science = real if label == "with metrics" else (lambda s, t, d=(0.0, 0.0): t)
            t0 = time.perf_counter()
            r = skycov.run_coverage(system, n_fields=args.fields, seed=1)
            times[label].append(time.perf_counter() - t0)
            if label == "with metrics":
                res = r
    evaluate.with_science = real
    for label, v in times.items():
        print(f"{args.fields:,} fields {label}: {statistics.median(v):.2f} s (runs: "
              f"{', '.join(f'{x:.2f}' for x in v)})")
    ratio = statistics.median(times["with metrics"]) / statistics.median(times["without metrics"])
    f = res.fields.drop_columns([c for c in res.fields.column_names if c.startswith(("strehl_", "ee_"))])
    t0 = time.perf_counter()
    evaluate.with_science(system, f)
    t_cols = time.perf_counter() - t0
    print(f"ratio with/without {ratio:.3f}; the metrics' columns alone {t_cols:.2f} s "
          f"({1e9 * t_cols / args.fields:.0f} ns a field)")
    if args.fields != 1_000_000:
        print(f"scaled to 10⁶ fields: {statistics.median(times['with metrics']) * 1e6 / args.fields:.1f} s")
    s = res.metric_summary("strehl", "K")
    e = res.metric_summary("ee", "K")
    print("coverage Strehl_K >= " + ", ".join(f"{t:g}: {100 * c[0]:.1f} %" for t, c in s["coverage"].items()))
    print("coverage EE_K (10 mas) >= " + ", ".join(f"{t:g}: {100 * c[0]:.1f} %" for t, c in e["coverage"].items()))


if __name__ == "__main__":
    main()
