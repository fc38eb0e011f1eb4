"""The exact loop-filtered tomography against the loop-horizon bookkeeping on the HARMONI
preset (results in docs/validation.md and docs/performance.md): python bench/loop_filtered.py

1. The gap: per asterism (1–2 stars at 20–60″, bright and faint), the budget's tomography +
   temporal term per axis and the jitter with reconstruction.tomography = "exact" and
   "horizon" (ESO 35-layer median, lqg_ar2 at the preset's rates, M4/M5).
2. The kernel's speed with each (batch kernel, one thread: RAYON_NUM_THREADS=1 is set here
   before skycov loads; three-star asterisms, pick-off limits lifted as in bench/asterism.py).
"""

from __future__ import annotations

import os

os.environ.setdefault("RAYON_NUM_THREADS", "1")

import time  # noqa: E402

import pyarrow as pa  # noqa: E402
from asterism import batch_rate  # noqa: E402  (bench/asterism.py, this script's directory)

import skycov  # noqa: E402
from skycov.asterism import evaluate_asterism  # noqa: E402

ASTERISMS = {
    "1 star 20″ H 14": [(20.0, 0.0, 14.0)],
    "1 star 40″ H 14": [(0.0, 40.0, 14.0)],
    "1 star 60″ H 14": [(42.4, 42.4, 14.0)],
    "1 star 30″ H 17": [(30.0, 0.0, 17.0)],
    "1 star 50″ H 17.5": [(-50.0, 0.0, 17.5)],
    "2 stars 30″/45″ H 14/15": [(30.0, 0.0, 14.0), (-20.0, 40.0, 15.0)],
    "2 stars 30″/45″ H 17/17.5": [(30.0, 0.0, 17.0), (-20.0, 40.0, 17.5)],
    "2 stars 20″/60″ H 15/17": [(0.0, 20.0, 15.0), (60.0, 0.0, 17.0)],
}


def main():
    systems = {}
    for tomo in ("horizon", "exact"):
        t0 = time.perf_counter()
        systems[tomo] = skycov.System.harmoni_ltao(reconstruction=skycov.Reconstruction(tomography=tomo),
                                                   pickoff=skycov.Pickoff.none())
        systems[tomo].prepared()
        print(f"prepare ({tomo}): {time.perf_counter() - t0:.1f} s")
    print("| asterism | rate (Hz) | tomo+temporal x, y exact (mas²) | horizon vs exact x, y "
          "| jitter exact / horizon (mas) |")
    print("|---|---|---|---|---|")
    for name, stars in ASTERISMS.items():
        tbl = pa.table({"x_arcsec": [s[0] for s in stars], "y_arcsec": [s[1] for s in stars],
                        "mag_H": [s[2] for s in stars]})
        res = {k: evaluate_asterism(s, tbl) for k, s in systems.items()}
        if not all(r.valid for r in res.values()):
            print(f"| {name} | invalid | | | |")
            continue
        atm = {k: [t["tomography"] + t["temporal"] for t in (r.terms_x, r.terms_y)] for k, r in res.items()}
        gap = [atm["horizon"][i] / atm["exact"][i] - 1 for i in range(2)]
        e, h = res["exact"], res["horizon"]
        print(f"| {name} | {e.frame_rate_hz:g} / {h.frame_rate_hz:g} | {atm['exact'][0]:.3f}, {atm['exact'][1]:.3f} | "
              f"{gap[0]:+.1%}, {gap[1]:+.1%} | {e.jitter_mas:.3f} / {h.jitter_mas:.3f} |")
    for name, mr in (("bright mix H 12-19", (12.0, 19.0)), ("faint mix H 17-20", (17.0, 20.0))):
        # CPU time, best of 5 (one thread): the machine is shared
        rates = {k: batch_rate(s, mr, n_ast=20000, reps=5, clock=time.process_time)[0] for k, s in systems.items()}
        print(f"batch kernel, 1 thread, {name}: exact {rates['exact']:,.0f} /s, horizon {rates['horizon']:,.0f} /s")


if __name__ == "__main__":
    main()
