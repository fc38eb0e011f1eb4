"""``skycov sensitivity``: one-at-a-time steps of the preset's assumptions against the baseline on
the same star fields (skycov.sensitivity), as a table, parquet, CSV and a tornado chart."""

from __future__ import annotations

import argparse
import time

from .. import __version__
from .._validate import number
from .common import load_system
from .sweep import add_run_options, command_line, float_list, name_list, run_options


def add_parser(sub) -> argparse.ArgumentParser:
    v = sub.add_parser(
        "sensitivity",
        help="which assumption matters: each assumption one step either way, a tornado chart of the change",
        description="Run the coverage of the baseline system and of every step of its assumptions, one step "
        "either way (throughput, QE, read noise, excess noise, LO window and pixel scale, NGS spot model, SNR "
        "threshold, keep-out, L0, loop delay, controller, wind-shake rms, star counts +-20 %, residual floor, "
        "pick-off arms), all on the same star fields (same seed: common "
        "random numbers), and print each step's change in coverage at the thresholds and in the median jitter "
        "with its paired Monte Carlo error (and the unpaired error two independent runs would have). With --out, "
        "writes sensitivity.parquet (system TOML and command in the metadata), sensitivity.csv and "
        "sensitivity.png (the tornado chart, steps sorted by their largest change). Default: galactic pole, "
        "20 000 fields per run (≈ 10 min of CPU with the physical noise: each variant re-prepares its system; "
        "docs/coverage.md).",
        epilog="Examples:\n  skycov sensitivity --out runs/sensitivity\n  skycov sensitivity --list\n"
        "  skycov sensitivity --steps throughput,L0,controller --latitude 30 --thresholds 2",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    v.add_argument("--latitude", type=float, default=90.0, metavar="B",
                   help="galactic latitude, |B| >= 30 (default 90: the pole)")
    v.add_argument("--steps", default=None, metavar="NAME[,NAME...]", help="run only these steps (see --list)")
    v.add_argument("--list", action="store_true", help="list the steps and exit")
    add_run_options(v)
    v.set_defaults(func=run)
    return v


def run(args) -> int:
    from .. import sensitivity
    from ..conditions import check_thresholds

    system = load_system(args)
    steps = sensitivity.default_steps(system)
    if args.list:
        for s in steps:
            print(f"  {s.name:<14} {s.description}  [{' | '.join(v.label for v in s.variants)}]")
        return 0
    ths = check_thresholds(float_list("--thresholds", args.thresholds), key="--thresholds")
    number("--latitude", args.latitude, lo=-90.0, hi=90.0, unit="deg")
    only = None
    if args.steps is not None:
        only = name_list(args.steps)
        names = [s.name for s in steps]
        for o in only or [""]:
            if o not in names:
                raise ValueError(f"invalid --steps = {o!r}: unknown step; the steps are {', '.join(names)}")
    kw = run_options(args)
    n_runs = 1 + sum(len(s.variants) for s in steps if only is None or s.name in only)
    print(f"skycov {__version__} — sensitivity of the coverage, {system!r}")
    print(f"  {n_runs} runs of the same {args.fields:,} fields at b = {args.latitude:g} deg (seed {args.seed})")
    t0 = time.perf_counter()
    res = sensitivity.run(system, steps, n_fields=args.fields, seed=args.seed, latitude_deg=args.latitude,
                          thresholds=ths, progress=not args.no_progress, command=command_line(args), only=only, **kw)
    rows = res.table.to_pylist()
    base = rows[0]
    print(f"\n  {n_runs} runs in {time.perf_counter() - t0:.0f} s. Baseline: " + ", ".join(
        f"{100 * base[f'coverage_{t:g}mas']:.1f} % at <= {t:g} mas" for t in ths)
        + f"; median jitter {base['median_jitter_mas']:.2f} mas")
    print("  change against the baseline, points of % (paired 1-sigma; unpaired in brackets) and mas:")
    print(f"  {'step':<14}{'variant':<10}" + "".join(f"{f'<={t:g} mas':>22}" for t in ths) + f"{'median':>16}")
    for r in rows[1:]:
        d = "".join(f"{100 * r[f'delta_{t:g}mas']:>+7.2f} ±{100 * r[f'delta_{t:g}mas_se']:.2f} "
                    f"[{100 * r[f'delta_{t:g}mas_se_unpaired']:.2f}]" for t in ths)
        print(f"  {r['step']:<14}{r['variant']:<10}{d}{r['delta_median_jitter_mas']:>+9.3f} "
              f"±{r['delta_median_jitter_se']:.3f}")
    if args.out:
        paths = res.write(args.out)
        print("\n  wrote " + ", ".join(str(p) for p in paths))
    return 0
