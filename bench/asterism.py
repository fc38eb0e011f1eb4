"""Benchmark of the asterism kernel (results in docs/performance.md): python bench/asterism.py

HARMONI LTAO preset (ESO 35-layer median profile, 1×1 H-band sensor, LQG-AR2 tables, 8
candidate frame rates), three-star tip/tilt asterisms in a 1' radius field. Throughput of the
batch kernel with one thread (RAYON_NUM_THREADS=1 is set by this script for that run, in a
subprocess) and with all threads, for a bright and a faint magnitude mix (faint stars make the
slow rates win, so fewer rates are pruned), and with temporal prediction
(reconstruction.prediction = true); single evaluate_asterism latency from Python; preparation
time of the system. The preset's pick-off limits (two arms) are lifted: three-star asterisms."""

from __future__ import annotations

import os
import platform
import subprocess
import sys
import time

import numpy as np
import pyarrow as pa

import skycov
from skycov.asterism import kernel_stars, stars_from


def batch_rate(system, mags_range, n_ast=30000, seed=0, reps=3, clock=time.perf_counter):
    """Asterisms per second of the batch kernel (best of `reps` by `clock`) and the valid
    fraction, on `n_ast` random three-star asterisms in a 1' radius field."""
    rng = np.random.default_rng(seed)
    n = 3 * n_ast
    r = 60 * np.sqrt(rng.uniform(0, 1, n))
    th = rng.uniform(0, 2 * np.pi, n)
    tbl = pa.table({"x_arcsec": r * np.cos(th), "y_arcsec": r * np.sin(th), "mag_H": rng.uniform(*mags_range, n)})
    x, y, m = stars_from(tbl)
    arrays = kernel_stars(system, x, y, m)
    off = np.arange(0, n + 1, 3, dtype=np.int64)
    idx = np.arange(n, dtype=np.int64)
    core = system.prepared().core
    best = np.inf
    for _ in range(reps):
        t0 = clock()
        b = core.evaluate_batch(arrays, off, idx, np.zeros(1), np.zeros(1))
        best = min(best, clock() - t0)
    return n_ast / best, float(np.mean(b["valid"]))


def main(single_thread_child=False):
    t0 = time.perf_counter()
    # three-star asterisms, as in every earlier run of this bench: the pick-off limits lifted
    # (the preset's two arms would refuse them; the kernel's cost is what is measured)
    system = skycov.System.harmoni_ltao(pickoff=skycov.Pickoff.none())
    system.prepared()
    t_prep = time.perf_counter() - t0
    tag = "1 thread" if single_thread_child else f"{os.cpu_count()} threads"
    for name, mr in (("bright mix H 12-19", (12.0, 19.0)), ("faint mix H 17-20", (17.0, 20.0))):
        rate, valid = batch_rate(system, mr)
        print(f"batch kernel, {tag}, {name}: {rate:,.0f} asterisms/s ({valid:.0%} valid)")
    t0 = time.perf_counter()
    predicting = skycov.System.harmoni_ltao(reconstruction=skycov.Reconstruction(prediction=True),
                                            pickoff=skycov.Pickoff.none())
    predicting.prepared()
    t_prep_pred = time.perf_counter() - t0
    rate, valid = batch_rate(predicting, (12.0, 19.0))
    print(f"batch kernel, {tag}, bright mix H 12-19, temporal prediction: {rate:,.0f} asterisms/s ({valid:.0%} valid)")
    if single_thread_child:
        return
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, skycov {skycov.__version__}")
    print(f"prepare the HARMONI system (PSDs, covariance table, 2 controller tables, horizon table): {t_prep:.2f} s")
    print(f"prepare it with temporal prediction: {t_prep_pred:.2f} s")
    stars = [(30.0, 0.0, {"H": 17.0}), (-20.0, 40.0, {"H": 18.5}), (10.0, 10.0, {"H": 16.0})]
    skycov.evaluate_asterism(system, stars)
    n = 500
    t0 = time.perf_counter()
    for _ in range(n):
        skycov.evaluate_asterism(system, stars)
    print(f"evaluate_asterism from Python (3 stars): {(time.perf_counter() - t0) / n * 1e3:.3f} ms")
    env = dict(os.environ, RAYON_NUM_THREADS="1")
    subprocess.run([sys.executable, __file__, "--child"], env=env, check=True)


if __name__ == "__main__":
    main(single_thread_child="--child" in sys.argv)
