"""Timing of the end-to-end Monte Carlo (issue 12: a 10 s, 500 Hz closed-loop simulation of a 3-star
asterism ≤ 60 s on the 2-core machine): the preparation (once per system), then one run with every
input on, median of --repeat runs. docs/performance.md, "End-to-end Monte Carlo". ``--sensor pixel``
closes the loop on simulated images (the issue's "with images": one short-exposure image per star
and frame).

    python bench/bench_simulate.py [--duration 10] [--repeat 3] [--controller lqg_ar2] [--sensor pixel]
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import time

import skycov
from skycov.simulate import simulate_asterism

STARS = [(30.0, 0.0, {"H": 12.0}), (-30.0, 40.0, {"H": 12.5}), (0.0, -45.0, {"H": 12.0})]


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--duration", type=float, default=10.0)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--controller", default="lqg_ar2")
    p.add_argument("--sensor", default="gaussian", choices=("gaussian", "pixel"))
    args = p.parse_args()
    s = skycov.System.harmoni_ltao()
    s = s.with_(loop=dataclasses.replace(s.loop, controller=args.controller),
                lowfs=dataclasses.replace(s.lowfs, frame_rates_hz=(500.0,)),
                pickoff=dataclasses.replace(s.pickoff, max_ngs=3))  # the three stars (preset: 2 arms)
    t0 = time.perf_counter()
    r = simulate_asterism(s, STARS, duration_s=1.0, terms=(), seed=1, sensor=args.sensor)
    prep = time.perf_counter() - t0
    times, cpu = [], []
    for k in range(args.repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        r = simulate_asterism(s, STARS, duration_s=args.duration, terms=(), seed=10 + k, sensor=args.sensor)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)  # all threads: the run's cost on a shared machine
    print(f"preparation + 1 s run: {prep:.1f} s; {args.duration:g} s at {r.frame_rate_hz:g} Hz, "
          f"{len(r.used)} stars, {args.controller}, {args.sensor} sensor: median {statistics.median(times):.2f} s "
          f"(runs {', '.join(f'{t:.2f}' for t in times)}; CPU {', '.join(f'{t:.1f}' for t in cpu)} s)")


if __name__ == "__main__":
    main()
