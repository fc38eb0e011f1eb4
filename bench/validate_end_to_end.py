"""The end-to-end Monte Carlo against the analytic budget over a matrix of asterisms (issue 12 item 3):
1, 2, 3 stars; bright and faint; on axis and 30–60″; integrator and LQG-AR2 (M4/M5 mirrors, the
preset's loop) and the integrator on the discrete loop (no mirrors). Prints a Markdown table of
MC ± 2σ vs budget per axis and the relative difference (docs/validation.md, "End-to-end Monte
Carlo of the tip/tilt loop").

    python bench/validate_end_to_end.py [--duration 20] [--seed 1] [--controllers integrator,lqg_ar2] [--cases bright]
        [--sensor pixel [--speckle-correlation S]] [--pickoff none]

``--sensor pixel`` closes the loop on simulated images (skycov.simulate, sensor="pixel"): the rows
then show the budget's noise against the physical-optics sensor's. ``--pickoff none`` lifts the
preset's pick-off limits (two arms) for the three-star cases.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import skycov
from skycov.simulate import simulate_asterism

CASES = {
    "1 bright on axis": [(0.0, 0.0, 12.0)],
    "1 faint on axis": [(0.0, 0.0, 17.5)],
    "1 bright 30''": [(30.0, 0.0, 12.0)],
    "2 bright 30/45''": [(30.0, 0.0, 12.0), (-20.0, 40.0, 13.0)],
    "3 faint 30-60''": [(30.0, 0.0, 17.0), (-30.0, 40.0, 17.5), (0.0, -55.0, 17.0)],
    "3 bright 30-50''": [(30.0, 0.0, 12.0), (-30.0, 40.0, 12.5), (0.0, -45.0, 12.0)],
}


def add_sensor_options(p: argparse.ArgumentParser) -> None:
    """The loop's sensor: the budget's Gaussian noise (default) or simulated images."""
    p.add_argument("--sensor", default="gaussian", choices=("gaussian", "pixel"))
    p.add_argument("--speckle-correlation", type=float, default=0.0, metavar="S",
                   help="with --sensor pixel: the residual screen's AR(1) correlation time (0: white)")


def sensor_kwargs(args) -> dict:
    """The keywords of simulate_asterism for the sensor options."""
    return {"sensor": args.sensor, "speckle_correlation_s": args.speckle_correlation}


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--duration", type=float, default=20.0)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--controllers", default="integrator,lqg_ar2,integrator/none")
    p.add_argument("--terms", default="turbulence,noise,windshake")
    p.add_argument("--cases", default="", help="only the cases whose name contains this text")
    add_sensor_options(p)
    p.add_argument("--pickoff", choices=("preset", "none"), default="preset",
                   help="'none' lifts the preset's pick-off limits (two arms): the three-star cases")
    args = p.parse_args()
    base = (skycov.System.harmoni_ltao(pickoff=skycov.Pickoff.none()) if args.pickoff == "none"
            else skycov.System.harmoni_ltao())
    terms = tuple(t for t in args.terms.split(",") if t)
    print("| controller | case | rate Hz | axis | MC ± 2σ (mas²) | budget (mas²) | diff | terms MC / budget (mas²) |")
    print("|---|---|---|---|---|---|---|---|")
    for spec in args.controllers.split(","):
        ctrl, _, mir = spec.partition("/")
        s = base.with_(loop=dataclasses.replace(base.loop, controller=ctrl, mirrors=mir or "elt"))
        for name, stars in CASES.items():
            if args.cases not in name:
                continue
            t0 = time.perf_counter()
            st = [(x, y, {"H": m}) for x, y, m in stars]
            r = simulate_asterism(s, st, duration_s=args.duration, seed=args.seed, terms=terms, **sensor_kwargs(args))
            dt = time.perf_counter() - t0
            for ax in ("x", "y"):
                ms = getattr(r.total, ax)
                se = getattr(r.total, f"se_{ax}")
                b = r.budget_total(ax)
                bt = r.budget_x if ax == "x" else r.budget_y
                parts = []
                for t, m in r.terms.items():
                    keys = {"turbulence": ("tomography", "temporal")}.get(t, (t,))
                    parts.append(f"{t} {getattr(m, ax):.3g}±{2 * getattr(m, f'se_{ax}'):.2g} / "
                                 f"{sum(bt[k] for k in keys):.3g}")
                print(f"| {spec} | {name} | {r.frame_rate_hz:g} | {ax} | {ms:.4g} ± {2 * se:.2g} | {b:.4g} | "
                      f"{(ms - b) / b:+.1%} ({(ms - b) / se:+.1f}σ) | {'; '.join(parts)} |", flush=True)
            (gxx, gxy), (gyx, gyy) = r.common_gain
            # the wind shake the loop does not see: (1 − G_aa)² σ²_a + G_ab² σ²_b of the open-loop
            # wind shake (its bulk is far below the loop's bandwidth)
            ws = [row[1] for row in s.prepared().open_loop]
            leak = ((1 - gxx) ** 2 * ws[0] + gxy**2 * ws[1], gyx**2 * ws[0] + (1 - gyy) ** 2 * ws[1])
            print(f"<!-- {spec} {name}: {dt:.1f} s, used {r.used}, G = [[{gxx:.4f}, {gxy:.2e}], [{gyx:.2e}, "
                  f"{gyy:.4f}]], unseen wind shake x {leak[0]:.3g} y {leak[1]:.3g} mas² -->", flush=True)


if __name__ == "__main__":
    main()
