"""What the commands share: the one-line error form, the system and profile
loaders (with the shared ``--floor`` option), and CSV tables."""

from __future__ import annotations

import math
from pathlib import Path

from .._validate import bad
from ..atmosphere import Atmosphere

PROFILES = "eso-median, eso-q1..eso-q4, harmoni-jq1, harmoni-jq4"
BUNDLED_PROFILES = ("eso-median", "eso-q1", "eso-q2", "eso-q3", "eso-q4", "harmoni-jq1", "harmoni-jq4")
ARCSEC = "''"


def bounded(option: str, value: float, lo: float, hi: float, unit: str) -> float:
    """A finite option value in (lo, hi]."""
    if not (math.isfinite(value) and lo < value <= hi):
        raise bad(option, value, f"must be > {lo:g} and ≤ {hi:g} {unit}")
    return value


def load_profile(args) -> Atmosphere:
    kw = {"zenith_deg": args.zenith}
    if args.L0 is not None:
        kw["L0_m"] = args.L0
    name = args.profile
    if name.lower() in BUNDLED_PROFILES:
        atm = Atmosphere.named(name, **kw)
        if args.r0 is not None:
            atm = atm.with_(r0_m=args.r0)
        return atm
    if args.r0 is not None:
        kw["r0_m"] = args.r0
    return Atmosphere.from_file(name, **kw)


FLOOR_HELP = ("residual floor: 'default' (HARMONI: ELT 8 m/s wind shake + TIPTOP's 2.53 mas FWHM telescope "
              "jitter) or 'none' (wind shake only: the numbers before issue #13); default: the system's own")


def add_floor_option(parser) -> None:
    """``--floor default|none`` (coverage, jitter-map, controllers): :meth:`skycov.System.with_floor`."""
    parser.add_argument("--floor", choices=("default", "none"), default=None, help=FLOOR_HELP)


def load_system(args):
    from ..system import System

    if args.system.lower() == "harmoni":
        system = System.harmoni_ltao()
    else:
        p = Path(args.system)
        if not p.is_file():
            raise ValueError(f"invalid system = {args.system!r}: 'harmoni' or an existing TOML file")
        system = System.from_toml(p)
    if getattr(args, "windshake_rms", None) is not None:
        import dataclasses

        system = system.with_(loop=dataclasses.replace(system.loop, windshake_rms_mas=args.windshake_rms))
    if getattr(args, "floor", None) is not None:
        system = system.with_floor(args.floor)
    return system


def write_csv(path: Path, header: list[str], rows) -> None:
    with open(path, "w") as fh:
        fh.write(",".join(header) + "\n")
        for r in rows:
            fh.write(",".join(f"{v:.6g}" if isinstance(v, float) else str(v) for v in r) + "\n")
