"""Sensitivity benchmark (results in docs/performance.md): python bench/bench_sensitivity.py [OUT_DIR]

The default ``skycov sensitivity``: the HARMONI preset at the galactic pole and every step of
:func:`skycov.sensitivity.default_steps` one step either way, 20 000 common fields per run,
through the library the command calls. Reports the wall and CPU time per run (preparation included),
the peak resident memory, and writes the table and the tornado chart to OUT_DIR (default: a
temporary directory) — the issue's target is ≤ 10 min on the 2-core machine."""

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
    from skycov import sensitivity

    out = sys.argv[1] if len(sys.argv) > 1 else tempfile.mkdtemp(prefix="bench_sensitivity_")
    t0 = time.perf_counter()
    res = sensitivity.run(skycov.System.harmoni_ltao(), progress=True, command="python bench/bench_sensitivity.py")
    wall = time.perf_counter() - t0
    res.write(out)
    runs = {f"{r['step']} {r['variant']}": round(r["wall_s"], 1) for r in res.table.to_pylist()}
    ru = resource.getrusage(resource.RUSAGE_SELF)
    # CPU seconds (user + system, all threads): on a machine shared with other builds the wall
    # time measures the queue; a quiet 2-core machine runs the study in ≤ this (≥ half of it)
    print(json.dumps({"wall_s": round(wall, 1), "cpu_s": round(ru.ru_utime + ru.ru_stime, 1),
                      "load_avg_1min": round(os.getloadavg()[0], 1),
                      "runs": len(runs), "fields_per_run": res.config["n_fields"],
                      "wall_per_run_s": runs,
                      "maxrss_mb": round(ru.ru_maxrss / 1024),
                      "machine": platform.machine(), "out": out}, indent=1))


if __name__ == "__main__":
    main()
