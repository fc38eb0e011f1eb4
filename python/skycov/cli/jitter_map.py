"""``skycov jitter-map``: the seed's asterism studies (Fig. 10 jitter vs PDE, Fig. 8 tomography vs
modes, MMSE vs GLAO vs virtual DM, the jitter map of one star) beside the seed's numbers."""

from __future__ import annotations

import argparse

from .. import __version__
from .._validate import directory
from .common import ARCSEC, add_floor_option, load_system, write_csv


def add_parser(sub) -> argparse.ArgumentParser:
    j = sub.add_parser(
        "jitter-map",
        help="the seed's asterism studies: jitter vs PDE (Fig. 10), tomography vs modes (Fig. 8), reconstructors, "
        "field map",
        description="Recompute the seed's asterism studies with skycov's models and print them beside the seed's "
        "quoted numbers: residual jitter (atmosphere + wind shake) of one and two tip/tilt stars versus PDE per "
        "frame at 0, 15, 30 and 60 arcsec with LQG-AR2 and the optimised double integrator + lead (seed Fig. 10, "
        "L0 = 50 m, photon noise only, 500 Hz); open-loop tomographic error versus the number of Zernike modes "
        "estimated for 1x1 to 20x20 sensors (Fig. 8); MMSE vs GLAO vs virtual-DM reconstructors; the jitter of "
        "one star across the technical field. Writes PNG figures and CSV tables into --out.",
        epilog="Examples:\n  skycov jitter-map --out figs/\n  skycov jitter-map --system my_system.toml --mag 18\n"
        "  skycov jitter-map --windshake-rms 270   # the seed's wind-shake level",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    j.add_argument("--system", default="harmoni", metavar="harmoni|FILE.toml",
                   help="system preset or TOML file (default: the HARMONI LTAO preset)")
    add_floor_option(j)
    j.add_argument("--out", metavar="DIR", help="write the figures (PNG) and tables (CSV) into DIR")
    j.add_argument("--mag", type=float, default=17.0, help="star magnitude of the field map (default 17)")
    j.add_argument("--windshake-rms", type=float, default=None, metavar="MAS",
                   help="rescale the wind shake to this rms on its larger axis (default: the public 173 mas)")
    j.add_argument("--no-lead", action="store_true", help="skip the double integrator + lead curves (faster)")
    j.set_defaults(func=run)
    return j

def run(args) -> int:
    import numpy as np

    from .. import studies

    out = directory("--out", args.out) if args.out else None
    system = load_system(args)
    print(f"skycov {__version__} — asterism studies, {system!r}")
    fig10 = studies.seed_fig10_system(system)
    one = studies.jitter_vs_pde(fig10, n_stars=1, lead=not args.no_lead)
    two = studies.jitter_vs_pde(fig10, n_stars=2, lead=False)
    pde = one["pde"]
    print("\n  Seed Fig. 10 — jitter [mas, one axis] vs PDE per aperture per frame "
          f"(L0 = {fig10.atmosphere.L0_m:g} m, photon noise, 500 Hz, LQG-AR2)")
    print("  " + f"{'':<16}" + "".join(f"{p:>9.0e}" for p in pde))
    def row(label, values, width=9):
        return "  " + f"{label:<16}" + "".join(f"{v:>{width}.2f}" for v in values)

    for i, th in enumerate(one["angles"]):
        print(row(f"1 star {th:g}{ARCSEC}", one["lqg"][i]))
        if one["lead"] is not None:
            print(row("  DI + lead", one["lead"][i]))
    for i, th in enumerate(two["angles"]):
        print(row(f"2 stars {th:g}{ARCSEC}", two["lqg"][i]))
    i60 = list(one["angles"]).index(60.0) if 60.0 in list(one["angles"]) else -1
    print("\n  seed vs skycov (LQG):")
    print(f"    on axis, 1e6 PDE, 1 star : seed ~1.2 mas, skycov {one['lqg'][0][-1]:.2f} mas")
    print(f"    60'' off, 10 PDE, 1 star : seed ~5.5 mas, skycov {one['lqg'][i60][0]:.2f} mas")
    print(f"    60'' off, 10 PDE, 2 stars: seed ~5 mas,   skycov {two['lqg'][i60][0]:.2f} mas")
    fig8 = studies.tomography_vs_modes(system)
    print(f"\n  Seed Fig. 8 — open-loop error [mas] vs Zernike modes estimated ({fig8['pde']:g} PDE per frame)")
    print("  " + f"{'':<16}" + "".join(f"{n:>7d}" for n in fig8["n_modes"]))
    for a, th in enumerate(fig8["off_axis_arcsec"]):
        for i, n in enumerate(fig8["n_subapertures"]):
            print(row(f"{n}x{n} at {th:g}{ARCSEC}", fig8["error_mas"][a, i], 7))
        k = np.unravel_index(np.argmin(fig8["error_mas"][a]), fig8["error_mas"][a].shape)
        print(f"    best at {th:g}'': {fig8['n_subapertures'][k[0]]}x{fig8['n_subapertures'][k[0]]} with "
              f"{fig8['n_modes'][k[1]]} modes")
    rec = studies.reconstructors_vs_distance(system)
    print(f"\n  Reconstructors (open loop, 3 stars on a 40'' circle, {rec['pde']:g} PDE each) [mas]")
    print(f"  {'science at':<12}{'MMSE':>8}{'GLAO':>8}{'virt. DM':>10}")
    for i, d in enumerate(rec["distances"]):
        print(f"  {f'{d:g}{ARCSEC}':<12}{rec['mmse'][i]:>8.2f}{rec['glao'][i]:>8.2f}{rec['virtual_dm'][i]:>10.2f}")
    jm = studies.jitter_map(system, mag=args.mag)
    print(f"\n  Field map: one star of {jm['band']} = {args.mag:g}: jitter {np.nanmin(jm['jitter_mas']):.2f} … "
          f"{np.nanmax(jm['jitter_mas']):.2f} mas over the {system.field_radius_arcsec:g}'' field")
    if out is not None:
        from .. import plots

        written = [plots.jitter_vs_pde(one, two, out / "jitter_vs_pde.png"),
                   plots.tomography_vs_modes(fig8, out / "tomography_vs_modes.png"),
                   plots.reconstructors(rec, out / "reconstructors.png"),
                   plots.jitter_map(jm, out / "jitter_map.png")]
        rows = []
        for res, n in ((one, 1), (two, 2)):
            for i, th in enumerate(res["angles"]):
                for k, p in enumerate(res["pde"]):
                    lead = res["lead"][i][k] if res.get("lead") is not None else float("nan")
                    rows.append((n, float(th), float(p), float(res["lqg"][i][k]), float(lead)))
        write_csv(out / "jitter_vs_pde.csv", ["n_stars", "angle_arcsec", "pde", "jitter_lqg_mas", "jitter_lead_mas"],
                   rows)
        write_csv(out / "tomography_vs_modes.csv", ["off_axis_arcsec", "n_subapertures", "n_modes", "error_mas"],
                   [(float(th), int(n), int(m), float(fig8["error_mas"][a, i, k]))
                    for a, th in enumerate(fig8["off_axis_arcsec"]) for i, n in enumerate(fig8["n_subapertures"])
                    for k, m in enumerate(fig8["n_modes"])])
        write_csv(out / "reconstructors.csv", ["science_arcsec", "mmse_mas", "glao_mas", "virtual_dm_mas"],
                   [(float(d), float(rec["mmse"][i]), float(rec["glao"][i]), float(rec["virtual_dm"][i]))
                    for i, d in enumerate(rec["distances"])])
        print("\n  wrote " + ", ".join(str(w) for w in written) + " and the CSV tables")
    return 0
