"""``skycov noise-curves``: the low-order sensor's noise curves by physical-optics simulation
(issue #12, the seed's Fig. 2) beside the analytic model of the budget: a table, and with --out
a CSV and the seed-style figure."""

from __future__ import annotations

import argparse
import time

from .. import __version__
from .._validate import directory
from .common import ARCSEC, bounded, load_system, write_csv

COLUMNS = ["n_sub", "band", "distance_arcsec", "photons", "sim_rms_mas", "sim_rms_se_mas", "analytic_rms_mas",
           "ratio_sim_analytic", "snr", "floor_rms_mas", "gain", "fill", "frames"]


def add_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "noise-curves",
        help="LO WFS noise curves by physical-optics simulation vs the analytic model (seed Fig. 2)",
        description="Simulate the slope error of one sub-aperture of N×N low-order Shack-Hartmann sensors: random "
        "short-exposure residual screens of the system's HO loop at the star's distance (Fourier model, global "
        "tilt removed), imaged at the sensor's pixel scale, photon + background + read + excess noise, windowed CoG "
        "or quad cell with a calibrated gain. Prints the rms per axis [mas] vs photons per sub-aperture per frame "
        "beside the analytic model; --out writes noise_curves.csv and noise_curves.png.",
        epilog="Examples:\n  skycov noise-curves --frames 400\n"
        "  skycov noise-curves --band H --distance 30 --sizes 1,2,4 --frames 2000 --out figs/",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--system", default="harmoni", metavar="harmoni|FILE.toml",
                   help="system preset or TOML file (default: the HARMONI LTAO preset)")
    p.add_argument("--band", default="H", help="sensing band, one of V R I J H K (default H)")
    p.add_argument("--distance", type=float, default=0.0, metavar="ARCSEC", help="off-axis distance (default 0)")
    p.add_argument("--sizes", default="1,2,4,10,20", metavar="N[,N...]", help="sensor sizes N of N×N (default "
                   "1,2,4,10,20)")
    p.add_argument("--frames", type=int, default=1000, help="frames per curve (default 1000)")
    p.add_argument("--seed", type=int, default=1, help="random seed (default 1)")
    p.add_argument("--rate", type=float, default=None, metavar="HZ",
                   help="frame rate for the background per frame (default: the system's fastest)")
    p.add_argument("--psd-n", type=int, default=256, metavar="N",
                   help="crop the residual PSD to its central N×N frequencies (default 256: 4× faster screens; "
                   "0: the system's full grid)")
    p.add_argument("--out", metavar="DIR", help="write noise_curves.csv and noise_curves.png")
    p.set_defaults(func=run)
    return p


def _sizes(text: str) -> list[int]:
    try:
        sizes = [int(s) for s in text.split(",") if s.strip()]
    except ValueError:
        sizes = []
    if not sizes or any(n < 1 or n > 256 for n in sizes):
        raise ValueError(f"invalid --sizes = {text!r}: a comma-separated list of N in 1 … 256")
    return sizes


def run(args) -> int:
    from .. import noise_curves

    sizes = _sizes(args.sizes)
    bounded("--distance", args.distance + 1.0, 0.0, 601.0, "arcsec (the distance is in [0, 600])")
    if not (2 <= args.frames <= noise_curves.MAX_FRAMES):
        raise ValueError(f"invalid --frames = {args.frames}: a whole number in 2 … {noise_curves.MAX_FRAMES}")
    if args.rate is not None:
        bounded("--rate", args.rate, 0.0, 1e5, "Hz")
    if not (0 <= args.seed < 2**64):
        raise ValueError(f"invalid --seed = {args.seed}: a whole number in [0, 2^64)")
    out = directory("--out", args.out) if args.out else None
    system = load_system(args)
    crop = None if args.psd_n == 0 else args.psd_n
    if crop is not None and not (16 <= crop <= system.ho.psd_n and crop % 2 == 0):
        raise ValueError(f"invalid --psd-n = {args.psd_n}: 0 or an even side in 16 … {system.ho.psd_n}")
    print(f"skycov {__version__} — simulated LO noise curves, {system!r}")
    t0 = time.perf_counter()
    rows = noise_curves.simulate(system, band=args.band, distance_arcsec=args.distance, sizes=sizes,
                                 frames=args.frames, seed=args.seed, frame_rate_hz=args.rate, crop_n=crop,
                                 progress=args.frames * len(sizes) >= 2000)
    dt = time.perf_counter() - t0
    for r in rows:
        a = r["analytic_rms_mas"]
        r["ratio_sim_analytic"] = r["sim_rms_mas"] / a if a > 0 else float("nan")
    print(f"\n  {args.band} band, {args.distance:g}{ARCSEC} off axis, {args.frames} frames per size, "
          f"{dt:.1f} s; rms per axis [mas] (simulated ± SE | analytic)")
    for n in sizes:
        rs = [r for r in rows if r["n_sub"] == n]
        print(f"  {n}x{n}: gain {rs[0]['gain']:.3f}, aliasing floor {rs[0]['floor_rms_mas']:.3g} mas, "
              f"fill {rs[0]['fill']:.2f}")
        for r in rs[:: max(1, len(rs) // 6)]:
            print(f"    {r['photons']:>9.3g} e-: {r['sim_rms_mas']:9.3g} ± {r['sim_rms_se_mas']:.2g} | "
                  f"{r['analytic_rms_mas']:9.3g}  (SNR {r['snr']:.3g})")
    if out is not None:
        from .. import plots_noise

        write_csv(out / "noise_curves.csv", COLUMNS, [[r[c] for c in COLUMNS] for r in rows])
        fig = plots_noise.noise_curves(rows, out / "noise_curves.png",
                                       title=f"LO noise curves, {args.band}, {args.distance:g}\u2033 "
                                       "(seed Fig. 2 form)")
        print(f"\n  wrote {out / 'noise_curves.csv'} and {fig}")
    return 0
