"""``skycov sweep``: sky coverage versus observing conditions — profile × zenith angle × galactic
latitude at a chosen outer scale (skycov.conditions) — as a table, parquet, CSV and a figure."""

from __future__ import annotations

import argparse
import os
import shlex
import time

from .. import __version__
from .._validate import bad, directory, positive, seed, whole
from .common import add_floor_option, load_system


def float_list(option: str, text: str) -> list[float]:
    """A comma-separated list of numbers (``0,30,45,60``) or a range ``START:STOP:STEP``
    (STOP included)."""
    text = text.strip()
    try:
        if ":" in text:
            a, b, s = (float(v) for v in text.split(":"))
            if not s > 0 or b < a or (b - a) / s > 10_000:
                raise ValueError
            n = int(round((b - a) / s))
            vals = [round(a + k * s, 10) for k in range(n + 1) if a + k * s <= b + 1e-9]
        else:
            vals = [float(v) for v in text.split(",") if v.strip()]
        if not vals:
            raise ValueError
        return vals
    except ValueError:
        raise bad(option, text, "comma-separated numbers (e.g. 0,30,60) or START:STOP:STEP "
                  "(e.g. 10:20:0.5, at most 10 000 steps)") from None


def name_list(text: str) -> list[str]:
    return [v.strip() for v in text.split(",") if v.strip()]


def command_line(args) -> str:
    """The command that reproduces this run, every option spelled out (the parsed options, so it
    is the same whether skycov ran as a program or through ``skycov.cli.main([...])``)."""
    parts = ["skycov", args.command]
    for dest, value in vars(args).items():
        if dest in ("func", "command") or value is None or value is False:
            continue
        opt = "--" + dest.replace("_", "-")
        parts.append(opt if value is True else f"{opt} {shlex.quote(str(value))}")
    return " ".join(parts)


def add_run_options(v) -> None:
    """Options the coverage studies share with ``skycov coverage``."""
    v.add_argument("--system", default="harmoni", metavar="harmoni|FILE.toml", help="system (default: HARMONI LTAO)")
    add_floor_option(v)
    v.add_argument("--fields", type=int, default=20_000, metavar="N",
                   help="random fields per run (default 20000: ±0.7 %% at 95 %% on a coverage of 50 %%)")
    v.add_argument("--seed", type=int, default=0, metavar="S",
                   help="random seed (default 0); every run uses it, so runs see the same fields")
    v.add_argument("--thresholds", default="1,2,5", metavar="MAS[,MAS...]",
                   help="jitter thresholds of the coverage, mas (default 1,2,5)")
    v.add_argument("--radius", type=float, default=None, metavar="ARCSEC",
                   help="field radius (default: the system's technical field)")
    v.add_argument("--keepout", type=float, default=2.0, metavar="ARCSEC", help="stars merged within (default 2'')")
    v.add_argument("--out", metavar="DIR", help="write the parquet, CSV and PNG into DIR")
    v.add_argument("--threads", type=int, default=None, metavar="T", help="worker threads (default: all cores)")
    v.add_argument("--no-progress", action="store_true", help="no progress bar")


def run_options(args) -> dict:
    """The run options by name (the CLI's names in the errors), threads set before any Rust use."""
    whole("--fields", args.fields, lo=1)
    seed("--seed", args.seed)
    if args.threads is not None:
        os.environ["RAYON_NUM_THREADS"] = str(whole("--threads", args.threads, lo=1))
    kw = {"keepout_arcsec": args.keepout}
    if args.radius is not None:
        kw["radius_arcsec"] = positive("--radius", args.radius, unit="arcsec")
    if args.out:
        directory("--out", args.out)
    return kw


def add_parser(sub) -> argparse.ArgumentParser:
    v = sub.add_parser(
        "sweep",
        help="coverage vs observing conditions: profile x zenith angle x galactic latitude, with intervals",
        description="Run the coverage of the system for every turbulence profile x zenith angle x galactic "
        "latitude at one outer scale, and print a table: coverage at each jitter threshold with its 95 % Wilson "
        "interval, the median jitter and the fraction of fields with a usable star. The system is prepared once "
        "per (profile, zenith); every cell uses the same seed, so at one latitude all conditions see the same "
        "star fields (their differences are not sampling noise). With --out, writes sweep.parquet (system TOML "
        "and command in the metadata), sweep.csv and sweep.png (coverage vs zenith angle, one line per profile, a "
        "panel per latitude and threshold). Default: ESO median and Q1-Q4 x 0, 30, 45, 60 deg x b = 30, 40, 60, "
        "90 deg, 20 000 fields per cell (≤ 4 min of CPU: a few minutes on a quiet 2-core machine, "
        "docs/performance.md).",
        epilog="Examples:\n  skycov sweep --out runs/sweep\n"
        "  skycov sweep --profiles eso-median,harmoni-jq1,harmoni-jq4 --zenith 0,30 --latitudes 90\n"
        "  skycov sweep --L0 50 --thresholds 2 --fields 100000   # the seed's outer scale",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    v.add_argument("--profiles", default="eso-median,eso-q1,eso-q2,eso-q3,eso-q4", metavar="P[,P...]",
                   help="bundled profiles: eso-median, eso-q1..eso-q4, harmoni-jq1, harmoni-jq4 "
                   "(default: ESO median and the four quartiles)")
    v.add_argument("--zenith", default="0,30,45,60", metavar="DEG[,DEG...]",
                   help="zenith angles in degrees, 0 <= z < 80 (default 0,30,45,60)")
    v.add_argument("--latitudes", default="30,40,60,90", metavar="B[,B...]",
                   help="galactic latitudes the bundled star counts tabulate: 30, 40, 60, 90 (default: all)")
    v.add_argument("--L0", type=float, default=None, metavar="M",
                   help="outer scale in metres (default: the system's, 25 m for HARMONI; the seed uses 50 m)")
    add_run_options(v)
    v.set_defaults(func=run)
    return v


def run(args) -> int:
    from .. import conditions

    profiles = conditions.check_profiles(name_list(args.profiles), key="--profiles")
    zeniths = conditions.check_zeniths(float_list("--zenith", args.zenith), key="--zenith")
    lats = conditions.check_latitudes(float_list("--latitudes", args.latitudes), key="--latitudes")
    ths = conditions.check_thresholds(float_list("--thresholds", args.thresholds), key="--thresholds")
    if args.L0 is not None:
        conditions.check_L0(args.L0, key="--L0")
    kw = run_options(args)
    system = load_system(args)
    n_cells = len(profiles) * len(zeniths) * len(lats)
    print(f"skycov {__version__} — coverage vs conditions, {system!r}")
    print(f"  {len(profiles)} profiles x {len(zeniths)} zenith angles x {len(lats)} latitudes = {n_cells} cells of "
          f"{args.fields:,} fields (seed {args.seed}); {len(profiles) * len(zeniths)} system preparations")
    t0 = time.perf_counter()
    res = conditions.sweep(system, profiles=profiles, zeniths=zeniths, latitudes=lats, L0_m=args.L0, thresholds=ths,
                           n_fields=args.fields, seed=args.seed, progress=not args.no_progress,
                           command=command_line(args), **kw)
    print(f"\n  {n_cells} cells in {time.perf_counter() - t0:.0f} s; L0 = {res.config['L0_m']:g} m; coverage [%] "
          "(95 % Wilson interval), median jitter [mas], usable fraction [%]")
    head = f"  {'profile':<12}{'z':>4}{'b':>4}{'seeing':>8}" + "".join(f"{f'<={t:g} mas':>20}" for t in ths)
    print(head + f"{'median':>8}{'usable':>8}")
    for r in res.table.to_pylist():
        cov = "".join(f"{100 * r[f'coverage_{t:g}mas']:>7.1f} [{100 * r[f'coverage_{t:g}mas_lo']:4.1f},"
                      f"{100 * r[f'coverage_{t:g}mas_hi']:5.1f}]" for t in ths)
        print(f"  {r['profile']:<12}{r['zenith_deg']:>4.0f}{r['latitude_deg']:>4.0f}{r['seeing_los_arcsec']:>7.2f}''"
              f"{cov}{r['median_jitter_mas']:>8.2f}{100 * r['usable_fraction']:>8.1f}")
    if args.out:
        paths = res.write(args.out)
        print("\n  wrote " + ", ".join(str(p) for p in paths))
    return 0
