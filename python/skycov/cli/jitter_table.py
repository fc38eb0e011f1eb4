"""``skycov jitter-table``: the jitter (per axis, total) and the science Strehl / ensquared-energy loss
versus NGS magnitude × off-axis distance × condition, for 1 and 2 stars (skycov.jitter_table): the
table instrument simulators consume."""

from __future__ import annotations

import argparse
import time

from .. import __version__
from .._validate import directory
from .common import add_floor_option, load_system
from .sweep import command_line, float_list, name_list


def add_parser(sub) -> argparse.ArgumentParser:
    v = sub.add_parser(
        "jitter-table",
        help="jitter and science Strehl/EE loss vs NGS magnitude x distance x conditions, 1 and 2 stars",
        description="Evaluate the closed-loop tip/tilt jitter (per axis and one-axis total, frame rate and "
        "controller chosen per asterism) of 1 star at (d, 0) and of 2 stars of equal magnitude at (+d, 0) and "
        "(-d, 0), science on axis, for every H magnitude x distance d x condition (profile x zenith angle), and "
        "the science loss it causes: Strehl and energy in a square spaxel of the on-axis long-exposure PSF of the "
        "system's high-order residual (Fourier model of [ho]) with and without the jitter. Stars take the median "
        "colours of the bundled colour table. With --out, writes jitter_table.parquet (system TOML and command in "
        "the metadata), jitter_table.csv and jitter_table.png (jitter vs magnitude, a line per distance, a "
        "panel per condition). Default: H 10-20 step 0.5, 0-60'' step 10'', ESO Q1, median, Q4 at zenith 0 and "
        "30 deg, the science bands and spaxel of the system's [science] section (HARMONI: H and K, 10 mas).",
        epilog="Examples:\n  skycov jitter-table --out runs/jitter_table\n"
        "  skycov jitter-table --mags 14:19:1 --distances 0,30,60 --profiles eso-median --zenith 0\n"
        "  skycov jitter-table --bands J,H,K --spaxel 10 --L0 50",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    v.add_argument("--system", default="harmoni", metavar="harmoni|FILE.toml", help="system (default: HARMONI LTAO)")
    add_floor_option(v)
    v.add_argument("--mags", default="10:20:0.5", metavar="LIST|START:STOP:STEP",
                   help="H magnitudes (default 10:20:0.5)")
    v.add_argument("--distances", default="0:60:10", metavar="LIST|START:STOP:STEP",
                   help="off-axis distances in arcsec, within the technical field (default 0:60:10)")
    v.add_argument("--profiles", default="eso-q1,eso-median,eso-q4", metavar="P[,P...]",
                   help="bundled profiles (eso-median, eso-q1..eso-q4, harmoni-jq1, harmoni-jq4) or 'system' for "
                   "the system's own atmosphere (default eso-q1,eso-median,eso-q4)")
    v.add_argument("--zenith", default="0,30", metavar="DEG[,DEG...]", help="zenith angles, 0 <= z < 80 (default 0,30)")
    v.add_argument("--L0", type=float, default=None, metavar="M", help="outer scale (default: the system's)")
    v.add_argument("--bands", default=None, metavar="B[,B...]",
                   help="science bands among J, H, K (default: the system's science.bands)")
    v.add_argument("--spaxel", type=float, default=None, metavar="MAS",
                   help="side of the square spaxel of the ensquared energy (default: the system's science.spaxel_mas)")
    v.add_argument("--out", metavar="DIR", help="write the parquet, CSV and PNG into DIR")
    v.add_argument("--no-progress", action="store_true", help="no progress bar")
    v.set_defaults(func=run)
    return v


def run(args) -> int:
    from .. import jitter_table
    from ..conditions import check_L0, check_profiles, check_zeniths

    mags = float_list("--mags", args.mags)
    dists = float_list("--distances", args.distances)
    names = name_list(args.profiles)
    profiles = None if names == ["system"] else check_profiles(names, key="--profiles")
    zeniths = check_zeniths(float_list("--zenith", args.zenith), key="--zenith")
    if args.L0 is not None:
        check_L0(args.L0, key="--L0")
    bands = None if args.bands is None else name_list(args.bands)
    for b in ([""] if bands == [] else bands or []):
        if b not in jitter_table.SCIENCE_BANDS:
            raise ValueError(f"invalid --bands = {args.bands!r}: a comma-separated list of "
                             f"{', '.join(jitter_table.SCIENCE_BANDS)}")
    if args.spaxel is not None and not (args.spaxel > 0 and args.spaxel < 1e4):
        raise ValueError(f"invalid --spaxel = {args.spaxel}: a size in mas, > 0 and < 1e4")
    if args.out:
        directory("--out", args.out)
    system = load_system(args)
    for d in dists:
        if not 0 <= d <= system.field_radius_arcsec:
            raise ValueError(f"invalid --distances = {d:g}: 0 … {system.field_radius_arcsec:g} arcsec "
                             "(the technical field)")
    print(f"skycov {__version__} — jitter table, {system!r}")
    t0 = time.perf_counter()
    res = jitter_table.build(system, mags=mags, distances=dists, profiles=profiles, zeniths=zeniths, L0_m=args.L0,
                             bands=bands, spaxel_mas=args.spaxel, progress=not args.no_progress,
                             command=command_line(args))
    rows = res.table.to_pylist()
    bands = res.config["bands"]
    print(f"\n  {len(rows)} rows in {time.perf_counter() - t0:.0f} s (L0 = {res.config['L0_m']:g} m). "
          f"Jitter [mas] of 1 star (2 stars at ±d), {bands[-1]} Strehl loss [%]:")
    dshow = [d for d in dists if d in (0.0, 30.0, 60.0)] or dists[:3]
    mshow = [m for m in mags if float(m).is_integer() and int(m) % 2 == 0] or mags[:4]
    for cond in dict.fromkeys((r["profile"], r["zenith_deg"]) for r in rows):
        print(f"  {cond[0]}, z = {cond[1]:g} deg:  " + "   ".join(f"{d:g}''" for d in dshow))
        for m in mshow:
            cells = []
            for d in dshow:
                one = [r for r in rows if (r["profile"], r["zenith_deg"]) == cond and r["mag_H"] == m
                       and r["distance_arcsec"] == d]
                txt = "  ".join(f"{r['jitter_mas']:6.2f}" + ("" if r["n_stars"] == 1 else "*") for r in one)
                loss = one[0][f"strehl_loss_{bands[-1]}"] if one else float("nan")
                cells.append(f"{txt} ({100 * loss:4.1f} %)")
            print(f"    H = {m:4.1f}: " + " | ".join(cells))
    print("  (* 2 stars at ±d; nan: no usable star)")
    if args.out:
        paths = res.write(args.out)
        print("\n  wrote " + ", ".join(str(p) for p in paths))
    return 0
