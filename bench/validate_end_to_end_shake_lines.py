"""The wind-shake term of the end-to-end Monte Carlo against the budget's (issue 12 item 3): the
expectation of the Monte Carlo's own random-phase series through the loop, computed exactly.

The series (core ``psd::timeseries``) is a sum of lines at k·Δf, Δf = (2·rate·sub_steps)/N with N
the power of two ≥ 2·(frames + burn-in)·sub_steps, each with a complex-normal amplitude of
variance S(k·Δf)·Δf (S interpolated linearly on the preparation's grid). Its expected mean-square
residual through a linear loop is therefore Σ_k S(k·Δf) Δf R(k·Δf) exactly (R the loop's
continuous-residual rejection, ``Loop.rejection2``; any window, in steady state), while the
budget books the trapezoid ∫ S R df on the preparation's 1500-point log grid. Their ratio is what
a Monte Carlo averaged over infinitely many seeds would show against the budget. The seeds'
spread is known exactly too: line k contributes c_k E_k, c_k = S(k·Δf) Δf R(k·Δf), E_k ~ Exp(1)
independent (|complex normal|²), so one seed's standard deviation is √Σ c_k² (the run's window,
20 s of the series' 20.48 s period, leaves the lines nearly orthogonal) and the effective
number of lines (Σ c_k)²/Σ c_k². Prints a Markdown row per axis: budget, the trapezoid
recomputed on the node's loop (the node identified by it), the line sum, the ratio, and the
exact standard error of a mean over ``--seeds`` seeds. Then the seeds' own realisations: the
series of seeds 1..``--seeds`` rebuilt as the Monte Carlo draws them (its key per axis and
component), their periodogram P_k on the lines (Σ_k P_k = the series' mean square over its
period) and Σ_k P_k R(k·Δf), what each seed's wind-shake term should measure through the loop
(up to the window's 20 s of the 20.48 s period).

    python bench/validate_end_to_end_shake_lines.py [--controller lqg_ar2] [--case "1 bright on axis"]
        [--duration 20] [--burn-in 0.2] [--sub-steps 4]
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np
from validate_end_to_end import CASES

import skycov
from skycov import _core, control
from skycov.asterism import evaluate_asterism

M64 = (1 << 64) - 1


def mix64(z: int) -> int:
    """The core's SplitMix64 finaliser (math/rng.rs), for the Monte Carlo's series keys."""
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & M64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & M64
    return z ^ (z >> 31)


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--controller", default="lqg_ar2")
    p.add_argument("--case", default="1 bright on axis")
    p.add_argument("--duration", type=float, default=20.0)
    p.add_argument("--burn-in", type=float, default=0.2)
    p.add_argument("--sub-steps", type=int, default=16,
                   help="the run's instants per frame (SimulationResult.sub_steps; 16: the default at 800 Hz)")
    p.add_argument("--seeds", type=int, default=10, help="seeds of the mean whose exact SE is printed")
    args = p.parse_args()
    base = skycov.System.harmoni_ltao(pickoff=skycov.Pickoff.none())
    s = base.with_(loop=dataclasses.replace(base.loop, controller=args.controller, mirrors="elt"))
    stars = [(x, y, {"H": m}) for x, y, m in CASES[args.case]]
    r = evaluate_asterism(s, stars)
    prep = s.prepared()
    rate = float(r.frame_rate_hz)
    ri = int(np.argmin(np.abs(prep.frame_rates_hz - rate)))
    n_noise = len(prep.core.tables[0].noise_nodes)
    mir = s.loop.mirror_model()
    f = prep.f_hz
    total = round(args.duration * rate) + round(args.burn_in * rate)
    npow = 1 << (2 * total * args.sub_steps - 1).bit_length()
    df = 2.0 * rate * args.sub_steps / npow
    lines = df * np.arange(1, int(f[-1] / df) + 1)
    print(f"<!-- {args.controller} {args.case}: {rate:g} Hz, series Δf = {df:.6g} Hz ({npow} samples), "
          f"{np.count_nonzero(lines <= 1.0)} lines ≤ 1 Hz -->")
    print(f"| axis | budget | trapezoid on the node | line sum (the series' expectation) | line sum / budget | "
          f"exact SE of a {args.seeds}-seed mean | lines (effective) |")
    print("|---|---|---|---|---|---|---|")
    rows = []
    for a, ax in enumerate(("x", "y")):
        shake = prep.disturbance[ax][1]
        budget = (r.terms_x if ax == "x" else r.terms_y)["windshake"]
        best = None
        for j in range(n_noise):
            c = prep.core.node_controller(a, ri * n_noise + j)
            if c is None:
                continue
            lp = control.Loop(control._from_core(c), rate, s.lowfs.delay_frames, mir)
            trap = float(np.trapezoid(shake * lp.rejection2(f), f))
            if best is None or abs(trap / budget - 1) < abs(best[0] / budget - 1):
                best = (trap, lp)
        trap, lp = best
        s_lines = np.interp(lines, f, shake, left=0.0, right=0.0)
        c = s_lines * df * lp.rejection2(lines)
        line_sum = float(np.sum(c))
        sd = float(np.sqrt(np.sum(c**2)))
        se = sd / np.sqrt(args.seeds)
        print(f"| {ax} | {budget:.5g} | {trap:.5g} ({trap / budget - 1:+.1e}) | {line_sum:.5g} | "
              f"{line_sum / budget - 1:+.2%} | {se:.3g} ({se / line_sum:.1%}) | {line_sum**2 / sd**2:.1f} |",
              flush=True)
        # the seeds' realisations (end_to_end::loop_sim::shake_series: component 1, the wind shake)
        rej = lp.rejection2(lines)
        per_seed = []
        for seed in range(1, args.seeds + 1):
            key = mix64(seed ^ mix64(0x5EED0000 + a * 4 + 1))
            x = _core.psd_timeseries(np.ascontiguousarray(f), np.ascontiguousarray(shake),
                                     2.0 * rate * args.sub_steps, npow, key, False)
            pk = 2.0 * np.abs(np.fft.rfft(x)[1:lines.size + 1]) ** 2 / npow**2
            per_seed.append(float(np.sum(pk * rej)))
        m = float(np.mean(per_seed))
        rows.append(f"| {ax} | {', '.join(f'{v:.4g}' for v in per_seed)} | {m:.4g} | {m / line_sum - 1:+.1%} "
                    f"({(m - line_sum) / se:+.1f} SE) |")
    print(f"\n| axis | seeds 1–{args.seeds}: Σ_k P_k R_k of each seed's series | mean | mean / expectation |")
    print("|---|---|---|---|")
    print("\n".join(rows))


if __name__ == "__main__":
    main()
