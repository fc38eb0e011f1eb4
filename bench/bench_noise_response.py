"""The budget's physical noise model against the full photon-drawing simulation (issue #12 item 2):
for the HARMONI preset (H, 5 mas pixels, 6×6 CoG, 1 e⁻, F² = 1.3, dark + sky at 800 Hz) on axis
and at 30″, 1×1 and 2×2 sensors, the rms of `noise_curves.physical_curve` (the window response
exactly as the preparation measures it: PSD cropped to 256² with the Strehl factor, 64 frames,
its seed) and of the analytic model, over the simulated rms (`noise_curves.simulate_size` on the
whole 512² PSD, Poisson photons, another seed), with the model's SNR; the table of
docs/validation.md "Budget noise from the physical-optics images".

    python bench/bench_noise_response.py [--frames 400]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from skycov import noise_curves
from skycov.system import System


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=400)
    a = ap.parse_args()
    system = System.harmoni_ltao()
    ph = np.array([10.0, 1e2, 1e3, 1e4])
    rate = 800.0
    t0 = time.perf_counter()
    print("position sensor: PDE → budget/sim (analytic/sim) [SNR], sim rms ± SE mas")
    for d in (0.0, 30.0):
        psd, dk = noise_curves.residual_psd(system, d)
        for n in (1, 2):
            s = noise_curves.sensor_system(system, n)
            sim = noise_curves.simulate_size(s, psd, dk, photons=ph, frames=a.frames, seed=11, frame_rate_hz=rate)
            v = 0.5 * (sim["var_x"] + sim["var_y"])
            se = 0.5 * np.hypot(sim["var_se_x"], sim["var_se_y"])
            var, _, r = noise_curves.physical_curve(s, psd, dk, ph, rate, crop_n=256)
            va, snr = noise_curves.analytic_curve(s, ph, d, rate)
            cells = "  ".join(f"{ph[k]:.0e}: {np.sqrt(var[k] / v[k]):.2f} ({np.sqrt(va[k] / v[k]):.2f}) [{snr[k]:.2g}] "
                              f"{np.sqrt(v[k]) * 206264806.2:.3g}±{se[k] / (2 * np.sqrt(v[k])) * 206264806.2:.2g}"
                              for k in range(ph.size))
            floor = 0.5 * (r["floor_r"] + r["floor_t"])
            print(f"  {d:>4.0f}″ {n}x{n}: {cells}  floor {np.sqrt(floor) * 206264806.2:.3g} mas "
                  f"(sim {np.sqrt(0.5 * sum(sim['floor_var'])) * 206264806.2:.3g})")
    print(f"{time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
