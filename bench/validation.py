"""Numbers for docs/validation.md: each physics check of the covariance core with the error
obtained (the pass/fail versions live in tests/). Run: python bench/validation.py"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

import skycov

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_covariance_closed_forms import noll_closed_form  # noqa: E402  (the test's own truth)

INF = float("inf")
K = (2 * np.pi / 500e-9) ** 2


def noll():
    d, r0 = 8.0, 0.12
    atm = skycov.Atmosphere([0.0], [1.0], r0_m=r0, L0_m=INF)
    tel = skycov.Telescope(d, 0.0)
    modes = list(range(2, 22))
    c = skycov.zernike_covariance(atm, tel, modes, [(0, 0)], [(0, 0)]) * K
    truth = np.array([[noll_closed_form(a, b, d / r0) for b in modes] for a in modes])
    scale = np.sqrt(np.outer(np.diag(truth), np.diag(truth)))
    print(f"Noll closed form, j,j' <= 21: worst |error|/sqrt(CiiCjj) = {np.max(np.abs(c - truth) / scale):.2e}")
    print(f"  tilt coefficient: {c[0, 0] / (d / r0) ** (5 / 3):.7f} (closed form {noll_closed_form(2, 2, 1):.7f})")


def outer_scale():
    tel = skycov.Telescope(10.0, 0.0)
    a = skycov.Atmosphere([0.0], [1.0], r0_m=0.1, L0_m=INF)
    modes = [2, 4, 7, 11]
    v0 = np.diag(skycov.zernike_covariance(a, tel, modes, [(0, 0)], [(0, 0)]))
    for ratio in (1e-5, 1e-4, 1e-3, 1e-2):
        v = np.diag(skycov.zernike_covariance(a.with_(L0_m=10 / ratio), tel, modes, [(0, 0)], [(0, 0)]))
        deficit = 1 - v[0] / v0[0]
        higher = (1 - v[1:] / v0[1:]) / ratio**2
        print(f"D/L0 = {ratio:g}: tilt deficit {deficit:.6f} vs 1.4234 (D/L0)^1/3 = {1.4234 * ratio ** (1 / 3):.6f} "
              f"(rel. {deficit / (1.4234 * ratio ** (1 / 3)) - 1:+.1e}); n>=2 change/(D/L0)^2: "
              + ", ".join(f"{x:.3f}" for x in higher))


def aniso():
    d, r0, h = 10.0, 0.1, 10e3
    atm = skycov.Atmosphere([h], [1.0], r0_m=r0, L0_m=INF)
    tel = skycov.Telescope(d, 0.0)
    c0 = skycov.zernike_covariance(atm, tel, [2, 3], [(0, 0)], [(0, 0)])
    for th in (0.05, 0.2, 1.0):
        c1 = skycov.zernike_covariance(atm, tel, [2, 3], [(0, 0)], [(th, 0)])
        par, perp = 2 * (c0[0, 0] - c1[0, 0]) * K, 2 * (c0[1, 1] - c1[1, 1]) * K
        norm = (h * th / 206264.80624709636 / d) ** 2 * (d / r0) ** (5 / 3)
        print(f"anisoplanatism h*theta/D = {h * th / 206264.8 / d:.1e}: coefficient {(par + perp) / norm:.5f} "
              f"(1.5773), parallel/perpendicular {par / perp:.5f} (3)")


def table():
    atm = skycov.Atmosphere.eso_median()
    tel = skycov.Telescope.elt()
    rng = np.random.default_rng(7)
    for modes, n in (([2, 3], 400), (list(range(2, 22)), 40)):
        t = skycov.CovarianceTable(atm, tel, modes, max_separation_arcsec=180)
        s = rng.uniform(0, 180, n)
        ang = rng.uniform(0, 2 * np.pi, n)
        dx, dy = s * np.cos(ang), s * np.sin(ang)
        blocks = t.blocks(dx, dy)
        var = np.diag(skycov.zernike_covariance(atm, tel, modes, [(0, 0)], [(0, 0)]))
        scale = np.sqrt(np.outer(var, var))
        worst = max(np.max(np.abs(blocks[k] - skycov.zernike_covariance(atm, tel, modes, [(0, 0)], [(dx[k], dy[k])]))
                           / scale) for k in range(n))
        print(f"table vs exact, ESO median, modes {modes[0]}..{modes[-1]} ({t.n_nodes} nodes to 180\"), "
              f"{n} random separations: worst {worst:.2e} of sqrt(CiiCjj)")


def slopes():
    for eps in (0.0, 0.28):
        d = skycov.slope_matrix(skycov.Telescope(39, eps), 1, modes=[2, 8])
        print(f"N=1, eps={eps}: gamma_T = {d[0, 0]:.15f}, D_x(Z8) = {d[0, 1]:.15f} "
              f"(sqrt8(1+3eps^2) = {math.sqrt(8) * (1 + 3 * eps**2):.15f})")
    tel = skycov.Telescope.elt()
    for n in (1, 2, 4, 10, 20):
        subs = skycov.valid_subapertures(tel, n)
        print(f"N = {n:2d}: {len(subs):3d} valid sub-apertures (fill >= 0.5, eps = 0.28), "
              f"min fill {subs['fill'].min():.3f}")


if __name__ == "__main__":
    noll()
    outer_scale()
    aniso()
    table()
    slopes()
