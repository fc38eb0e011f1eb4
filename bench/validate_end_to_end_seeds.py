"""The end-to-end Monte Carlo's shake-dominated rows over independent seeds (issue 12 item 3).

One 20 s run's batch means understate the spread of the 0.25–1 Hz wind shake (a few of its
periods per batch): each row is re-run with seeds 1..N (independent screens, noise and shake
realisations) and judged on the seeds' mean ± its standard error (the spread of the N runs /
√N) against the budget. Prints a Markdown table per (controller, case, axis): the N totals, their
mean ± 2 SE, the budget, the difference, and the same for the term(s) asked.

    python bench/validate_end_to_end_seeds.py [--seeds 5] [--duration 20]
        [--rows "integrator:2 bright,integrator:3 bright,lqg_ar2:1 bright on axis"] [--terms windshake]
        [--sub-steps 4]

``--sub-steps``: instants per frame of the science residual (skycov.simulate); the LQG-AR2 y
shake (6·10⁴ mas² open loop) needs 16 — with 4 its midpoint rule under-samples M4's ringing in
φ − c and reads the term 8–33 % high (docs/validation.md, the ten-seed rows).

Rows are ``controller:case`` with the case as in bench/validate_end_to_end.py (a substring of
its name); the pick-off limits are lifted (the three-star cases), as in docs/validation.md.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time

from validate_end_to_end import CASES

import skycov
from skycov.simulate import simulate_asterism

DEFAULT_ROWS = ("integrator:1 bright on axis,integrator:2 bright,integrator:3 bright,"
                "lqg_ar2:1 bright on axis,lqg_ar2:1 faint on axis")


def mean_se(v: list[float]) -> tuple[float, float]:
    """Mean and its standard error over independent runs."""
    n = len(v)
    m = sum(v) / n
    return m, math.sqrt(sum((x - m) ** 2 for x in v) / (n - 1) / n)


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--seeds", type=int, default=5)
    p.add_argument("--first-seed", type=int, default=1)
    p.add_argument("--duration", type=float, default=20.0)
    p.add_argument("--rows", default=DEFAULT_ROWS)
    p.add_argument("--terms", default="windshake")
    p.add_argument("--sub-steps", type=int, default=None,
                   help="instants per frame (default: the simulation's, ≈ 12 800 per second: 16 at 800 Hz)")
    args = p.parse_args()
    if args.seeds < 2:
        p.error("--seeds must be ≥ 2 (the spread needs two runs)")
    base = skycov.System.harmoni_ltao(pickoff=skycov.Pickoff.none())
    terms = tuple(t for t in args.terms.split(",") if t)
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    print("| controller | case | axis | MC per seed (mas²) | MC mean ± 2 SE | budget | diff | "
          "terms: mean ± 2 SE / budget |")
    print("|---|---|---|---|---|---|---|---|")
    for row in args.rows.split(","):
        ctrl, _, case = row.partition(":")
        names = [n for n in CASES if case in n]
        if not names:
            p.error(f"no case matches {case!r}: choose from {', '.join(CASES)}")
        name = names[0]
        s = base.with_(loop=dataclasses.replace(base.loop, controller=ctrl, mirrors="elt"))
        st = [(x, y, {"H": m}) for x, y, m in CASES[name]]
        t0 = time.perf_counter()
        runs = [simulate_asterism(s, st, duration_s=args.duration, seed=seed, terms=terms, sub_steps=args.sub_steps)
                for seed in seeds]
        dt = time.perf_counter() - t0
        for ax in ("x", "y"):
            tot = [getattr(r.total, ax) for r in runs]
            m, se = mean_se(tot)
            b = runs[0].budget_total(ax)
            bt = runs[0].budget_x if ax == "x" else runs[0].budget_y
            parts = []
            for t in terms:
                tm, tse = mean_se([getattr(r.terms[t], ax) for r in runs])
                keys = {"turbulence": ("tomography", "temporal")}.get(t, (t,))
                bb = sum(bt[k] for k in keys)
                parts.append(f"{t} {tm:.4g} ± {2 * tse:.2g} / {bb:.4g} ({(tm - bb) / bb:+.1%}, "
                             f"{(tm - bb) / tse:+.1f} SE)")
            print(f"| {ctrl} | {name} | {ax} | {', '.join(f'{v:.4g}' for v in tot)} | {m:.4g} ± {2 * se:.2g} | "
                  f"{b:.4g} | {(m - b) / b:+.1%} ({(m - b) / se:+.1f} SE) | {'; '.join(parts)} |", flush=True)
        print(f"<!-- {ctrl} {name}: seeds {list(seeds)}, {dt:.0f} s, rate {runs[0].frame_rate_hz:g} Hz -->",
              flush=True)


if __name__ == "__main__":
    main()
