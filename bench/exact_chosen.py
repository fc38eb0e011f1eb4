"""The asterism search with the exact loop-filtered tomography for its chosen asterism
(reconstruction.tomography = "exact_chosen") against "horizon" and "exact" (results in
docs/validation.md §Loop horizon and docs/performance.md):
python bench/exact_chosen.py [--fields 10000] [--latitude 90] [--systems harmoni,test]

Per system and booking: the preparation time, the search's speed over the fields (one thread:
RAYON_NUM_THREADS=1 is set here before skycov loads), and per field the chosen asterism and the
reported jitter. Systems: the HARMONI preset (ESO 35-layer median, lqg_ar2, M4/M5) and the same
preset on the four-layer test atmosphere of tests/test_control_horizon.py (the case whose M4/M5
LQG-AR2 the horizon bookkeeping books +27 % high, docs/validation.md).
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("RAYON_NUM_THREADS", "1")

import time  # noqa: E402

import numpy as np  # noqa: E402

import skycov  # noqa: E402
from skycov.coverage.evaluate import evaluate_fields  # noqa: E402
from skycov.starfield import random_fields  # noqa: E402

BOOKINGS = ("horizon", "exact_chosen", "exact")


def test_atmosphere():
    """The four layers of tests/test_control_horizon.py (distinct winds; not the bundled profile)."""
    return skycov.Atmosphere([0.0, 3000.0, 9000.0, 16000.0], [0.5, 0.2, 0.2, 0.1],
                             wind_speed_mps=[6.0, 12.0, 25.0, 18.0], wind_dir_deg=[10.0, 75.0, 200.0, 300.0],
                             r0_m=0.15, L0_m=25.0, zenith_deg=0.0)


def run(name, base, stars, ids):
    out = {}
    for tomo in BOOKINGS:
        t0 = time.perf_counter()
        s = base.with_(reconstruction=skycov.Reconstruction(tomography=tomo))
        s.prepared()
        t_prep = time.perf_counter() - t0
        t0 = time.process_time()
        f = evaluate_fields(s, stars, ids)
        t_search = time.process_time() - t0
        out[tomo] = f
        print(f"{name}, {tomo}: prepare {t_prep:.1f} s, search {len(ids) / t_search:,.0f} fields/s "
              f"({t_search:.2f} s CPU)", flush=True)
    ex, ch, ho = (out[k] for k in ("exact", "exact_chosen", "horizon"))
    valid = ex["valid"].to_numpy()
    pairs = zip(ex["best_star_ids"].to_pylist(), ch["best_star_ids"].to_pylist(), strict=True)
    same = np.array([a == b for a, b in pairs])
    j_ex, j_ch, j_ho = (t["jitter_mas"].to_numpy() for t in (ex, ch, ho))
    differ = valid & ~same
    print(f"{name}: {valid.sum()} valid of {len(ids)} fields (exact_chosen {ch['valid'].to_numpy().sum()}, "
          f"horizon {ho['valid'].to_numpy().sum()}); chosen asterism differs from exact's in {differ.sum()}")
    rel = j_ch[valid] / j_ex[valid] - 1
    print(f"  jitter exact_chosen / exact − 1: max {rel.max():.2e}, min {rel.min():.2e}; "
          f"over the same asterism max |.| {np.abs(rel[same[valid]]).max():.2e}")
    if differ.any():
        print(f"  where the asterism differs: +{(j_ch[differ] / j_ex[differ] - 1).min():.2e} … "
              f"+{(j_ch[differ] / j_ex[differ] - 1).max():.2e}")
    gap = j_ho[valid] / j_ex[valid] - 1
    print(f"  jitter horizon / exact − 1: median {np.median(gap):+.2e}, {gap.min():+.2e} … {gap.max():+.2e}")


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--fields", type=int, default=10000)
    p.add_argument("--seed", type=int, default=7)
    p.add_argument("--latitude", type=float, default=90.0, help="galactic latitude of the fields (deg)")
    p.add_argument("--systems", default="harmoni,test", help="harmoni and/or test (the test atmosphere)")
    args = p.parse_args()
    stars = random_fields(args.fields, seed=args.seed, latitude_deg=args.latitude)
    ids = np.arange(args.fields, dtype=np.uint64)
    harmoni = skycov.System.harmoni_ltao()
    if "harmoni" in args.systems:
        run("HARMONI", harmoni, stars, ids)
    if "test" in args.systems:
        run("test atmosphere", harmoni.with_(atmosphere=test_atmosphere()), stars, ids)


if __name__ == "__main__":
    main()
