"""Benchmarks of the covariance core (results recorded in docs/performance.md).

    python bench/covariance.py            # all measurements, 1 thread and all threads
    python bench/covariance.py --quick    # fewer repetitions

Measures, with the ESO 35-layer median profile on the ELT:
  1. exact covariance of one mode pair (Z2, Z2) at 30″ through 35 layers, and the same integral
     by a straightforward SciPy quadrature (scipy.integrate.quad per layer) — the baseline;
  2. table build: tip/tilt, and all modes j ≤ 21;
  3. tabulated look-up of a tip/tilt 2×2 block (amortised over a batch, one thread);
  4. batched covariance blocks for 10⁶ separation vectors (all threads).
No assertion on timings: this prints numbers.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time

import numpy as np

import skycov


def best_of(fn, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times), float(np.median(times))


def scipy_baseline_tip_tip(atm, tel, sep_arcsec):
    """⟨a2(0) a2(sep)⟩ for a separation along x, written the straightforward way: for each
    layer, quad over f of f W(f) 2·(2J2(πfD)/(πfD))² · 2π (J0 − J2)(2πf h s), summed."""
    from scipy.integrate import quad
    from scipy.special import jv

    d = tel.diameter_m
    s = sep_arcsec / 206264.80624709636
    c = skycov._core.vk_constant()
    r0 = atm.r0_los_m
    l0 = atm.L0_m
    k2 = (500e-9 / (2 * np.pi)) ** 2
    total = 0.0
    for h, w in zip(atm.heights_m, atm.weights, strict=True):
        def integrand(f, h=h):
            x = np.pi * f * d
            b = 2 * jv(2, x) / x
            y = 2 * np.pi * f * h * s
            psd = c * r0 ** (-5 / 3) * (f * f + 1 / l0**2) ** (-11 / 6) * k2
            return f * psd * 2 * b * b * 2 * np.pi * (jv(0, y) - jv(2, y))
        val, _ = quad(integrand, 0, 40.0, limit=400, epsabs=0, epsrel=1e-8)
        total += w * val
    return total


def measure(repeat):
    atm = skycov.Atmosphere.eso_median()
    tel = skycov.Telescope.elt()
    out = {}

    # 1. exact, one pair, 35 layers
    f = lambda: skycov.zernike_covariance(atm, tel, [2], [(0, 0)], [(30.0, 0.0)])  # noqa: E731
    f()
    out["exact_pair_s"] = best_of(f, repeat * 20)
    v_ours = f()[0, 0]
    t0 = time.perf_counter()
    v_scipy = scipy_baseline_tip_tip(atm, tel, 30.0)
    out["scipy_pair_s"] = time.perf_counter() - t0
    out["scipy_vs_ours_relative_difference"] = abs(v_scipy - v_ours) / v_ours

    # 2. table builds
    out["table_build_tiptilt_s"] = best_of(
        lambda: skycov.CovarianceTable(atm, tel, [2, 3], max_separation_arcsec=240.0), repeat)
    out["table_build_j21_s"] = best_of(
        lambda: skycov.CovarianceTable(atm, tel, range(2, 22), max_separation_arcsec=240.0), max(1, repeat // 3))
    table = skycov.CovarianceTable(atm, tel, [2, 3], max_separation_arcsec=240.0)
    out["table_nodes"] = table.n_nodes

    # 3./4. batched blocks for 10⁶ separations
    rng = np.random.default_rng(0)
    n = 1_000_000
    dx = rng.uniform(-120, 120, n)
    dy = rng.uniform(-120, 120, n)
    table.blocks(dx[:1000], dy[:1000])
    t, med = best_of(lambda: table.blocks(dx, dy), repeat)
    out["blocks_1e6_s"] = (t, med)
    out["block_ns"] = t / n * 1e9
    return out


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true")
    p.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args()
    repeat = 3 if args.quick else 7
    if args.child:
        print(json.dumps(measure(repeat)))
        return
    results = {}
    for threads in ("1", str(os.cpu_count())):
        env = dict(os.environ, RAYON_NUM_THREADS=threads)
        cmd = [sys.executable, __file__, "--child"] + (["--quick"] if args.quick else [])
        res = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
        results[threads] = json.loads(res.stdout.strip().splitlines()[-1])
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"python {platform.python_version()}, skycov {skycov.__version__}")
    for threads, r in results.items():
        print(f"\n-- RAYON_NUM_THREADS={threads}")
        print(f"exact (Z2,Z2) pair, 35 layers, 30\":  best {r['exact_pair_s'][0] * 1e3:.3f} ms "
              f"(median {r['exact_pair_s'][1] * 1e3:.3f} ms)")
        print(f"SciPy quad baseline, same integral: {r['scipy_pair_s'] * 1e3:.1f} ms "
              f"-> speed-up x{r['scipy_pair_s'] / r['exact_pair_s'][0]:.0f} "
              f"(values agree to {r['scipy_vs_ours_relative_difference']:.1e})")
        print(f"table build tip/tilt ({r['table_nodes']} nodes to 240\"): {r['table_build_tiptilt_s'][0] * 1e3:.1f} ms")
        print(f"table build j<=21: {r['table_build_j21_s'][0] * 1e3:.1f} ms")
        print(f"10^6 tip/tilt blocks: {r['blocks_1e6_s'][0] * 1e3:.1f} ms  ({r['block_ns']:.1f} ns per 2x2 block)")


if __name__ == "__main__":
    main()
