"""The preset's square CoG window against TIPTOP/MASTSEL's disc (issue #13): TIPTOP HarmoniLTAO_3.ini
sets ``WindowRadiusWCoG = 2`` on 5 mas pixels, which MASTSEL's full LO model applies as a binary disc
of radius 2 px around the spot (pixel centres within 2 px: the 4 × 4 square less its 4 corners, 12
pixels); skycov's CoG window is the 4 × 4 square (16 pixels). This compares the two on a noise-free
obstructed Airy spot in H (ELT, 39 m, ε = 0.28; λ/D = 8.7 mas), centred on the window, by linear error
propagation of the CoG (independent of skycov's core):

    σ²_x = Σ_w x_i² (F² I_i + F² b + σ_ron²) / (Σ_w I_i)² / g²,

g the CoG's gain (slope of the estimate for a 0.05 mas shift), F² = 1.3, σ_ron = 1 e⁻ and b ≈ 0.05
e⁻/pixel/frame (dark + sky at 800 Hz). The LTAO residual's speckle (the window response's floor) is
not in this spot: the comparison is of the photon, background and read-noise terms only.

    python bench/window_disc_vs_square.py
"""

from __future__ import annotations

import numpy as np
from scipy.special import j1

LAM_M, D_M, EPS, PIX_MAS = 1.65e-6, 39.0, 0.28, 5.0
LD_MAS = LAM_M / D_M * 206264.806e3
OS = 16  # sub-samples per pixel and axis


def airy(r_mas):
    """Obstructed Airy intensity (peak 1) at radius r."""
    v = np.maximum(np.pi * r_mas / LD_MAS, 1e-12)
    return ((2 * j1(v) / v - EPS**2 * 2 * j1(EPS * v) / (EPS * v)) / (1 - EPS**2)) ** 2


def image(shift_mas: float) -> np.ndarray:
    """4 × 4 pixels around the window centre, the spot shifted by ``shift_mas`` along x (sub-sample sums)."""
    c = (np.arange(4 * OS) + 0.5) / OS * PIX_MAS - 2 * PIX_MAS
    x, y = np.meshgrid(c, c)
    return airy(np.hypot(x - shift_mas, y)).reshape(4, OS, 4, OS).sum(axis=(1, 3))


def total() -> float:
    """The unbounded spot's flux in image()'s units (a 100 mas square at 0.25 mas, scaled to OS's cells)."""
    c = (np.arange(400 * 4) + 0.5) / 4 - 200.0
    x, y = np.meshgrid(c, c)
    return float(airy(np.hypot(x, y)).sum() * 0.25**2 / (PIX_MAS / OS) ** 2)


def main() -> None:
    xc = np.array([-1.5, -0.5, 0.5, 1.5])
    x, y = np.meshgrid(xc, xc)
    masks = {"square 4×4": np.ones((4, 4), bool), "disc R = 2 px": x**2 + y**2 <= 4.0}
    f2, ron, b, tot, d = 1.3, 1.0, (30.0 + 10.0) / 800.0, total(), 0.05
    print("| photons/frame | window | pixels | flux in window | gain | σ per axis (mas) |")
    print("|---|---|---|---|---|---|")
    for n in (30.0, 100.0, 1000.0):
        for name, m in masks.items():
            i0, i1 = image(0.0)[m] / tot * n, image(d)[m] / tot * n
            g = (i1 * x[m]).sum() / i1.sum() * PIX_MAS / d
            var = (x[m] ** 2 * (f2 * i0 + f2 * b + ron**2)).sum() / i0.sum() ** 2 * PIX_MAS**2 / g**2
            print(f"| {n:g} | {name} | {m.sum()} | {i0.sum() / n:.3f} | {g:.3f} | {np.sqrt(var):.3f} |")


if __name__ == "__main__":
    main()
