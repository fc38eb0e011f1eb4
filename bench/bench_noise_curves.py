"""Benchmark of the simulated LO noise curves (issue #12 item 1; budget: the five sensor sizes in
≤ 2 min on the 2-core machine): `skycov.noise_curves.simulate` on the HARMONI preset, H band, on
axis, sizes 1, 2, 4, 10, 20, 26 fluxes 10⁰…10⁵, and the simulated/analytic ratio table of
docs/validation.md (10, 10², 10³, 10⁴ PDE; 1×1, 2×2, 4×4; on axis and 30″).

    python bench/bench_noise_curves.py [--frames 1000] [--psd-n 256] [--table]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from skycov import noise_curves
from skycov.system import System


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=1000)
    ap.add_argument("--psd-n", type=int, default=256)
    ap.add_argument("--table", action="store_true", help="also print the ratio table (1, 2, 4 at 0 and 30″)")
    a = ap.parse_args()
    system = System.harmoni_ltao()
    crop = a.psd_n or None
    t0 = time.perf_counter()
    rows = noise_curves.simulate(system, sizes=noise_curves.DEFAULT_SIZES, frames=a.frames, seed=1, crop_n=crop)
    dt = time.perf_counter() - t0
    print(f"five sizes, {a.frames} frames each, PSD {a.psd_n}²: {dt:.1f} s")
    for n in noise_curves.DEFAULT_SIZES:
        r = [x for x in rows if x["n_sub"] == n]
        print(f"  {n}x{n}: gain {r[0]['gain']:.3f} floor {r[0]['floor_rms_mas']:.3g} mas fill {r[0]['fill']:.2f}")
    if a.table:
        ph = np.array([10.0, 1e2, 1e3, 1e4])
        for d in (0.0, 30.0):
            t = noise_curves.simulate(system, sizes=(1, 2, 4), photons=ph, frames=a.frames, seed=2, distance_arcsec=d,
                                      crop_n=crop)
            for n in (1, 2, 4):
                r = [x for x in t if x["n_sub"] == n]
                cells = "  ".join(f"{x['sim_rms_mas']:.3g}/{x['analytic_rms_mas']:.3g}="
                                  f"{x['sim_rms_mas'] / x['analytic_rms_mas']:.2f}" for x in r)
                snr = ", ".join(f"{x['snr']:.2g}" for x in r)
                print(f"  {d:>4.0f}″ {n}x{n}: {cells}  (SNR {snr})")


if __name__ == "__main__":
    main()
