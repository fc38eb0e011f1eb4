"""Conditions sweep benchmark (results in docs/performance.md): python bench/bench_sweep.py [OUT_DIR]

The default ``skycov sweep``: ESO median and Q1–Q4 × zenith 0, 30, 45, 60° × b = 30, 40, 60, 90°,
20 000 fields per cell (80 cells, 20 system preparations), through the library the command calls.
Reports the wall and CPU time, its split between the preparations and the coverage runs, the peak
resident memory, and writes the sweep's parquet/CSV/figure to OUT_DIR (default: a temporary
directory) — the issue's target is ≤ 10 min on the 2-core machine."""

from __future__ import annotations

import json
import os
import platform
import resource
import sys
import tempfile
import time


def main() -> None:
    import skycov
    from skycov import conditions
    from skycov.system import schema

    prep_s = []
    real = schema.Prepared

    class Timed(real):
        def __init__(self, system):
            t0 = time.perf_counter()
            super().__init__(system)
            prep_s.append(time.perf_counter() - t0)

    schema.Prepared = Timed
    out = sys.argv[1] if len(sys.argv) > 1 else tempfile.mkdtemp(prefix="bench_sweep_")
    t0 = time.perf_counter()
    res = conditions.sweep(skycov.System.harmoni_ltao(), progress=True, command="python bench/bench_sweep.py")
    wall = time.perf_counter() - t0
    res.write(out)
    ru = resource.getrusage(resource.RUSAGE_SELF)
    # CPU seconds (user + system, all threads): on a machine shared with other builds the wall
    # time measures the queue; a quiet 2-core machine runs the study in ≤ this (≥ half of it)
    print(json.dumps({"wall_s": round(wall, 1), "cpu_s": round(ru.ru_utime + ru.ru_stime, 1),
                      "load_avg_1min": round(os.getloadavg()[0], 1),
                      "cells": res.table.num_rows, "preparations": len(prep_s),
                      "prep_core_s": round(sum(prep_s), 1), "fields_per_cell": res.config["n_fields"],
                      "maxrss_mb": round(ru.ru_maxrss / 1024),
                      "machine": platform.machine(), "out": out}, indent=1))


if __name__ == "__main__":
    main()
