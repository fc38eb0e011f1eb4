"""``skycov atmosphere``: r0, seeing, θ0, τ0, Z-tilt and tilt anisoplanatism of a profile."""

from __future__ import annotations

import argparse
import math

from .. import __version__
from ..covariance import tilt_anisoplanatism_mas
from ..telescope import Telescope
from ..units import LAMBDA_REF_M
from .common import PROFILES, load_profile


def add_parser(sub) -> argparse.ArgumentParser:
    a = sub.add_parser(
        "atmosphere",
        help="summarise a turbulence profile: r0, seeing, theta0, tau0, Z-tilt, tilt anisoplanatism",
        description="Print r0, seeing, isoplanatic angle, coherence time, the Z-tilt rms per axis and the "
        "tilt anisoplanatism of one off-axis star at 15, 30 and 60 arcsec (parallel and perpendicular "
        "to the separation) for a bundled or user profile on the ELT (or another telescope).",
        epilog="Examples:\n  skycov atmosphere\n  skycov atmosphere --profile eso-q4 --zenith 30\n"
        "  skycov atmosphere --profile my_profile.toml --L0 inf\n\n"
        "A CSV profile has columns height_m, weight[, wind_speed_mps, wind_dir_deg] and '# r0_m = …' / "
        "'# L0_m = …' comment lines (or --r0/--L0); a TOML profile has r0_m, L0_m and a [layers] table.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    a.add_argument("--profile", default="eso-median", metavar="NAME|FILE",
                   help=f"bundled profile ({PROFILES}) or a CSV/TOML file (default: eso-median)")
    a.add_argument("--zenith", type=float, default=0.0, metavar="DEG", help="zenith angle in degrees (default 0)")
    a.add_argument("--L0", type=float, default=None, metavar="M",
                   help="outer scale in metres, 'inf' for Kolmogorov (default: the profile's, 25 m for bundled ones)")
    a.add_argument("--r0", type=float, default=None, metavar="M", help="override r0 at 500 nm at zenith (m)")
    a.add_argument("--diameter", type=float, default=39.0, metavar="M", help="telescope diameter (default 39, ELT)")
    a.add_argument("--obstruction", type=float, default=0.28, help="linear central obstruction (default 0.28)")
    a.set_defaults(func=run)
    return a

def run(args) -> int:
    atm = load_profile(args)
    tel = Telescope(args.diameter, args.obstruction)
    h_band = 1.65e-6
    l0 = "inf (Kolmogorov)" if math.isinf(atm.L0_m) else f"{atm.L0_m:g} m"
    rows = [
        ("profile", f"{atm.name} ({atm.n_layers} layers)"),
        ("zenith angle", f"{atm.zenith_deg:g} deg (airmass {1 / math.cos(math.radians(atm.zenith_deg)):.3f})"),
        ("outer scale L0", l0),
        ("telescope", f"D = {tel.diameter_m:g} m, obstruction {tel.obstruction:g}"),
        ("r0 @ 500 nm, zenith", f"{atm.r0_m * 100:.2f} cm"),
        ("r0 @ 500 nm, line of sight", f"{atm.r0_los_m * 100:.2f} cm"),
        ("r0 @ 1.65 um, line of sight", f"{atm.r0_at(h_band) * 100:.2f} cm"),
        ("seeing @ 500 nm (Kolmogorov)", f"{atm.seeing_arcsec(LAMBDA_REF_M, outer_scale=False):.3f} arcsec"),
        ("seeing @ 500 nm (with L0)", f"{atm.seeing_arcsec(LAMBDA_REF_M):.3f} arcsec"),
        ("isoplanatic angle theta0 @ 500 nm", f"{atm.theta0_arcsec():.3f} arcsec (h_bar = {atm.mean_range_m:.0f} m)"),
        ("coherence time tau0 @ 500 nm", f"{atm.tau0_s() * 1e3:.2f} ms (v_bar = {atm.mean_wind_mps:.2f} m/s)"),
        ("Z-tilt rms per axis", f"{atm.ztilt_rms_mas(tel):.2f} mas"),
    ]
    width = max(len(k) for k, _ in rows)
    print(f"skycov {__version__} — atmosphere summary")
    for k, v in rows:
        print(f"  {k:<{width}}  {v}")
    print()
    print("  Tilt anisoplanatism, one noise-free off-axis star used directly (mas rms per axis):")
    print(f"  {'separation':>12}  {'parallel':>9}  {'perpendicular':>13}  {'1-axis rms':>10}")
    for sep in (15.0, 30.0, 60.0):
        par, perp = tilt_anisoplanatism_mas(atm, tel, sep)
        one = math.sqrt((par**2 + perp**2) / 2)
        print(f"  {sep:>10.0f}''  {par:>9.2f}  {perp:>13.2f}  {one:>10.2f}")
    return 0
