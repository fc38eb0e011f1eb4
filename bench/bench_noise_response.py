"""The budget's physical noise model against the full photon-drawing simulation (issue #12 item 2):
for the HARMONI preset (H, 5 mas pixels, its CoG window, 1 e⁻, F² = 1.3, dark + sky at 800 Hz) on
axis and at 30″, 1×1 and 2×2 sensors, per axis (x radial, y tangential: the star at (d, 0)), the
variance of `noise_curves.physical_curve` (the window response exactly as the preparation
measures it: PSD cropped to 256² with the Strehl factor, the exact long-exposure gain calibration,
64 frames and more where the floor's standard error is above the preparation's target, its seed)
over the simulated variance (`noise_curves.simulate_size` on the whole 512² PSD, Poisson photons,
another seed, the gain calibrated on the exact long exposure too: `--sim-screens 32` for the noise
curves' finite one), with the model's SNR and the analytic model's ratio; the table of
docs/validation.md "Budget noise from the physical-optics images".

    python bench/bench_noise_response.py [--frames 400] [--sim-screens 0]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from skycov import noise_curves
from skycov.system import System
from skycov.units import RAD_TO_MAS


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=400)
    ap.add_argument("--sim-screens", type=int, default=0)
    ap.add_argument("--distances", default="0,30")
    a = ap.parse_args()
    system = System.harmoni_ltao()
    ph = np.array([10.0, 1e2, 1e3, 1e4])
    rate = 800.0
    m2 = RAD_TO_MAS ** 2
    t0 = time.perf_counter()
    print("position sensor axis: PDE → budget/sim variance (analytic/sim) [SNR] sim variance ± SE mas²; "
          "floor budget ± SE / sim ± SE mas² (frames)")
    for d in (float(x) for x in a.distances.split(",")):
        psd, dk = noise_curves.residual_psd(system, d)
        for n in (1, 2):
            s = noise_curves.sensor_system(system, n)
            sim = noise_curves.simulate_size(s, psd, dk, photons=ph, frames=a.frames, seed=11, frame_rate_hz=rate,
                                             calibration_screens=a.sim_screens)
            var, _, r = noise_curves.physical_curve(s, psd, dk, ph, rate, crop_n=256, per_axis=True)
            # the SNR of the star at its distance (the analytic spot's: the usability criterion)
            va, snr = noise_curves.analytic_curve(s, ph, d, rate)
            for k, (ax, name) in enumerate((("x", "r"), ("y", "t"))):
                v, se = np.asarray(sim[f"var_{ax}"]), np.asarray(sim[f"var_se_{ax}"])
                cells = "  ".join(f"{ph[i]:.0e}: {var[k][i] / v[i]:.2f} ({va[i] / v[i]:.2f}) [{snr[i]:.2g}] "
                                  f"{v[i] * m2:.4g}±{se[i] * m2:.2g}" for i in range(ph.size))
                print(f"  {d:>4.0f}″ {n}x{n} {ax}: {cells}  floor {r[f'floor_{name}'] * m2:.4g}±"
                      f"{r[f'floor_se_{name}'] * m2:.2g} / {sim['floor_var'][k] * m2:.4g}±"
                      f"{sim['floor_var_se'][k] * m2:.2g} ({r['frames']}); gain {r[f'calibrated_gain_{name}']:.4f} / "
                      f"{sim['gain'][k]:.4f}", flush=True)
    print(f"{time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
