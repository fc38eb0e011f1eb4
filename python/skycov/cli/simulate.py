"""``skycov simulate``: the end-to-end Monte Carlo of the tip/tilt loop of one asterism (screens,
noise, controllers, mirrors, wind shake and vibrations in the time domain) printed beside the
analytic budget (docs/validation.md, "End-to-end Monte Carlo of the tip/tilt loop")."""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time

from .. import __version__
from .._validate import bad
from ..simulate import SENSORS
from ..system.sections import CONTROLLERS
from .common import bounded, load_system

_EPILOG = """Examples:
  skycov simulate --stars "20,0,15"
  skycov simulate --stars "30,0,16;-20,40,17" --duration 20 --controller integrator --seed 3
  skycov simulate --stars "0,0,12" --terms noise,turbulence --band H
  skycov simulate --stars "0,0,12" --sensor pixel --terms noise   (the loop closed on simulated images)"""


def add_parser(sub) -> argparse.ArgumentParser:
    s = sub.add_parser(
        "simulate",
        help="end-to-end Monte Carlo of the tip/tilt loop of one asterism, beside the analytic budget",
        description="Run the closed tip/tilt loop of one asterism frame by frame on frozen-flow von Karman "
        "layer screens (the budget's own frame rate, reconstructor and controllers; the budget's noise model; "
        "the wind shake and vibrations as time series; the M4/M5 dynamics) and print the measured residual "
        "per axis with its 2-sigma error beside the analytic budget, for the total and for each input alone.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    s.add_argument("--system", default="harmoni", metavar="harmoni|FILE.toml",
                   help="system preset or TOML file (default: the HARMONI LTAO preset)")
    s.add_argument("--stars", required=True, metavar="X,Y,MAG;...",
                   help="guide stars: x and y in arcsec and the magnitude in --band, ';' between stars")
    s.add_argument("--band", default=None, help="band of the magnitudes (default: the sensor's band)")
    s.add_argument("--science", default="0,0", metavar="X,Y", help="science direction, arcsec (default 0,0)")
    s.add_argument("--duration", type=float, default=10.0, metavar="S", help="simulated seconds (default 10)")
    s.add_argument("--controller", choices=CONTROLLERS, default=None,
                   help="loop controller (default: the system's)")
    s.add_argument("--seed", type=int, default=1, help="random seed (default 1)")
    s.add_argument("--terms", default="turbulence,noise,windshake,vibration", metavar="LIST",
                   help="inputs also simulated alone (comma-separated; '' for the total only)")
    s.add_argument("--sensor", choices=SENSORS, default="gaussian",
                   help="the loop's sensor: 'gaussian', the budget's noise model (default), or 'pixel', simulated "
                   "images of the HO residual at each star (needs the Fourier spot and a 1x1 sensor)")
    s.add_argument("--speckle-correlation", type=float, default=0.0, metavar="S",
                   help="with --sensor pixel: the residual screen's correlation time, an AR(1) per frame "
                   "(default 0: a fresh screen every frame, white speckle)")
    s.set_defaults(func=run)
    return s


def _stars(text: str, band: str):
    out = []
    for i, item in enumerate(t for t in text.split(";") if t.strip()):
        parts = item.split(",")
        try:
            x, y, mag = (float(p) for p in parts)
        except ValueError:
            raise ValueError(f"invalid --stars[{i}] = {item!r}: x,y,mag (arcsec, arcsec, magnitude)") from None
        out.append((x, y, {band: mag}))
    if not out:
        raise ValueError(f"invalid --stars = {text!r}: at least one x,y,mag")
    return out


def run(args) -> int:
    from ..simulate import simulate_asterism

    system = load_system(args)
    if args.controller is not None:
        system = system.with_(loop=dataclasses.replace(system.loop, controller=args.controller))
    bounded("--duration", args.duration, 0.0, 3600.0, "s")
    if not (math.isfinite(args.speckle_correlation) and 0.0 <= args.speckle_correlation <= 3600.0):
        raise bad("--speckle-correlation", args.speckle_correlation, "must be ≥ 0 and ≤ 3600 s (0: white)")
    band = args.band or system.lowfs.sensed_bands[0]
    stars = _stars(args.stars, band)
    try:
        sci = tuple(float(v) for v in args.science.split(","))
        if len(sci) != 2:
            raise ValueError
    except ValueError:
        raise ValueError(f"invalid --science = {args.science!r}: x,y in arcsec") from None
    terms = [t.strip() for t in args.terms.split(",") if t.strip()]
    print(f"skycov {__version__} — end-to-end tip/tilt loop, {system.loop.controller}, {len(stars)} star(s), "
          f"{args.sensor} sensor, seed {args.seed}")
    t0 = time.perf_counter()

    def progress(msg):
        print(f"  [{time.perf_counter() - t0:6.1f} s] {msg}", file=sys.stderr, flush=True)

    progress("preparing the system and the budget")
    r = simulate_asterism(system, stars, science=sci, duration_s=args.duration, seed=args.seed, terms=terms,
                          progress=progress, sensor=args.sensor, speckle_correlation_s=args.speckle_correlation)
    progress("done")
    print(r)
    return 0
