"""Coverage versus observing conditions (skycov.conditions): the physics of the sweep on common
random numbers, the Wilson interval against scipy, one preparation per (profile, zenith), bad
inputs named."""

import dataclasses
import math

import numpy as np
import pytest
from scipy import stats

import skycov
from skycov import conditions
from skycov.coverage import wilson_interval
from skycov.system import schema


def lean_system():
    """The HARMONI preset with 3 candidate frame rates and a coarser controller noise grid: a
    third of the preparation time, the same physics (tests prepare several systems)."""
    s = skycov.System.harmoni_ltao()
    return s.with_(lowfs=dataclasses.replace(s.lowfs, frame_rates_hz=(100.0, 200.0, 500.0)),
                   loop=dataclasses.replace(s.loop, n_noise=24))


@pytest.fixture(scope="module")
def small_sweep():
    """ESO Q1 and Q4 × zenith 0 and 60° × b = 90 and 30°, 1500 common fields per cell, with the
    preparations counted."""
    made = []
    real = schema.Prepared

    class Counting(real):
        def __init__(self, system):
            made.append(system.atmosphere.name)
            super().__init__(system)

    mp = pytest.MonkeyPatch()
    mp.setattr(schema, "Prepared", Counting)
    try:
        res = conditions.sweep(lean_system(), profiles=("eso-q1", "eso-q4"), zeniths=(0.0, 60.0),
                               latitudes=(90.0, 30.0), thresholds=(1.0, 2.0, 5.0), n_fields=1500, seed=3)
    finally:
        mp.undo()
    return res, made


def test_one_preparation_per_profile_and_zenith(small_sweep):
    # 2 profiles × 2 zenith angles = 4 systems, each prepared once and reused over the 2 latitudes
    res, made = small_sweep
    assert len(made) == 4 and res.table.num_rows == 8


def test_coverage_falls_with_zenith_angle_and_from_q1_to_q4(small_sweep):
    # Physics: at z the line of sight sees r0·cos(z)^(3/5) and ranges h/cos z (more tilt
    # anisoplanatism, a worse NGS spot), and Q4 has r0 = 0.097 m against Q1's 0.234 m (ESO-258292):
    # on the same fields (common random numbers) the coverage must not rise with either, at every
    # threshold and latitude. Tolerance 0: the same fields, a worse atmosphere.
    res, _ = small_sweep
    for b in (90.0, 30.0):
        for t in (1.0, 2.0, 5.0):
            for p in ("eso-q1", "eso-q4"):
                c0, c60 = res.coverage(t, profile=p, latitude_deg=b)
                assert c60 <= c0
            for z in (0.0, 60.0):
                q1 = res.coverage(t, profile="eso-q1", latitude_deg=b, zenith_deg=z)[0]
                q4 = res.coverage(t, profile="eso-q4", latitude_deg=b, zenith_deg=z)[0]
                assert q4 <= q1
    # and more stars at b = 30° than at the pole (Besançon counts): more coverage
    for p in ("eso-q1", "eso-q4"):
        for z in (0.0, 60.0):
            assert res.coverage(2.0, profile=p, zenith_deg=z, latitude_deg=30.0)[0] >= \
                res.coverage(2.0, profile=p, zenith_deg=z, latitude_deg=90.0)[0]


def test_pinned_numbers_of_the_small_sweep(small_sweep):
    # Regression pins (coverage fractions of this small seeded run: 1500 fields, seed 3; the lean
    # preset with the residual floor of issue #13 — 1.074 mas of telescope jitter per axis, so no
    # field reaches 1 mas): Q1 at zenith at the pole and Q4 at 60°, to ±0.004 (6 fields of 1500:
    # the spread a reordering of floating-point sums may move a field across a threshold, never
    # more). Re-pinned 2026-12-22 for the physical-optics centroid noise (the default noise model
    # since 3545ab6): Q1 at 2 / 5 mas 0.6587 → 0.4220 / 0.7787 → 0.7087, Q4 at 60° 0.0373 → 0.0167
    # / 0.0567 → 0.0400. Check of the move: the same sweep with noise_model = "analytic" gives the
    # old pins exactly (0.658667, 0.778667; 0.037333, 0.056667); the physical noise is 2.6–5.5× the
    # analytic one (tests/test_jitter_table.py, tests/test_simulate.py), so every cell falls, and
    # Q1's −24 points at 2 mas is the size of the preset's headline move at 2 mas (51 → 31 %,
    # docs/coverage.md). (Previous re-pin, 2026-12-21: the common-mode wind-shake prior and the
    # continuous-residual noise of the M4/M5 loop, Q1 at 2 mas 0.6727 → 0.6587.) Re-pinned again
    # 2026-12-22 for the budget's disturbance rejection made the continuous residual's (the
    # intersample ripple of M4, docs/controllers.md "The disturbances"): Q1 at 2 / 5 mas 0.4220 →
    # 0.4140 / 0.7087 → 0.6973, Q4 at 60° 0.0167 → 0.0160 / 0.0400 → 0.0380 — every disturbance
    # term gains the ripple Σ_{m≠0}|A_m|² ≥ 0, so no cell rises; −0.8 points at 2 mas, the size of
    # the default's move at 10⁵ fields (30.4 → 30.0 %). Re-pinned 2026-12-22 for the preset's LO
    # window 6 → 4 px (TIPTOP HarmoniLTAO_3.ini's WindowRadiusWCoG = 2, docs/system.md): Q1 at 2 /
    # 5 mas 0.4140 → 0.6153 / 0.6973 → 0.7780, Q4 at 60° 0.0160 → 0.0280 / 0.0380 → 0.0440. Why:
    # the 20 mas window admits less of the LTAO residual's speckle (floor 1.22 against 3.37 mas
    # per frame at 30″) and 16 pixels of read noise and sky instead of 36, so no cell falls
    # (Q1 at 2 mas +20 points, the median-profile default +13.7 at 10⁵ fields: 30.0 → 43.7 %).
    # Check of the move: the same sweep with lowfs.window_px = 6 gives the old pins exactly
    # (0.414, 0.697333; 0.016, 0.038). Re-pinned 2026-12-22 (session 22) for the window response's
    # exact long-exposure calibration and its floor measured to ≤ 5 % (frames until the floor's SE
    # is met, docs/validation.md "Per-axis physical response"): Q1 at 2 / 5 mas 0.615333 → 0.606 /
    # 0.778 → 0.777333, Q4 at 60° 0.028 → 0.028667 / 0.052 → 0.053333. Check of the move: the same
    # sweep with the former response (calibration_screens = 128, floor_rel_se = None) gives the
    # old pins exactly; the 64-frame floor of the fixed seed sat below its converged value at the
    # off-axis nodes (10 seeds at 30″: 1.115 mas² at 64 frames, 1.189 converged), so Q1's cells lose
    # 14 fields of 1500 — the size of the default's −0.1 point at 10⁵ fields.
    res, _ = small_sweep
    q1 = [res.coverage(t, profile="eso-q1", zenith_deg=0.0, latitude_deg=90.0)[0] for t in (1.0, 2.0, 5.0)]
    q4 = [res.coverage(t, profile="eso-q4", zenith_deg=60.0, latitude_deg=90.0)[0] for t in (1.0, 2.0, 5.0)]
    assert q1 == pytest.approx(PINNED_Q1, abs=0.004)
    assert q4 == pytest.approx(PINNED_Q4, abs=0.004)


PINNED_Q1 = [0.0, 0.606, 0.777333]  # the exact calibration + floor target: was [0.0, 0.615333, 0.778]
PINNED_Q4 = [0.0, 0.028667, 0.053333]  # the same: was [0.0, 0.028, 0.052]
# LO window 6 → 4 px (2026-12-22): Q1 was [0.0, 0.414, 0.697333], Q4 [0.0, 0.016, 0.038]; Q4 at 5 mas
# 0.044 → 0.052 with the per-axis window response (same day): each axis's own gain and the
# tangential axis's lower noise booked in the star's 2×2 block instead of the axes' mean (the
# MMSE weights the quieter axis; docs/validation.md "Per-axis physical response")


def test_cell_interval_is_wilson_as_scipy_computes_it(small_sweep):
    # The interval of each cell is the Wilson score interval at 95 % (Wilson 1927) of k covered
    # fields out of n: scipy.stats.binomtest(...).proportion_ci(method="wilson") to 1e-12
    res, _ = small_sweep
    for r in res.table.to_pylist():
        for t in (1.0, 2.0, 5.0):
            k = round(r[f"coverage_{t:g}mas"] * r["n_fields"])
            ci = stats.binomtest(k, r["n_fields"]).proportion_ci(confidence_level=0.95, method="wilson")
            assert r[f"coverage_{t:g}mas_lo"] == pytest.approx(ci.low, abs=1e-12)
            assert r[f"coverage_{t:g}mas_hi"] == pytest.approx(ci.high, abs=1e-12)


def test_wilson_closed_form():
    # Closed form (p̂ + z²/2n ± z√(p̂(1−p̂)/n + z²/4n²))/(1 + z²/n), z = Φ⁻¹(0.975), at k = 7, n = 50
    k, n, z = 7, 50, stats.norm.ppf(0.975)
    p = k / n
    c = (p + z * z / (2 * n)) / (1 + z * z / n)
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    lo, hi = wilson_interval(k, n)
    assert (float(lo), float(hi)) == pytest.approx((c - h, c + h), abs=1e-14)


def test_seeing_column_follows_the_zenith_law(small_sweep):
    # r0 along the line of sight is r0·cos(z)^(3/5) (docs/conventions.md): at 60°, 0.5^0.6 of zenith
    res, _ = small_sweep
    for p in ("eso-q1", "eso-q4"):
        r0 = {r["zenith_deg"]: r["r0_los_m"] for r in res.table.to_pylist() if r["profile"] == p}
        assert r0[60.0] / r0[0.0] == pytest.approx(0.5 ** 0.6, rel=1e-12)


def test_bundled_latitudes_are_the_star_count_tables():
    # the star counts tabulate b = 30, 40, 60, 90° (skycov.starfield's columns)
    assert conditions.LATITUDES == (30.0, 40.0, 60.0, 90.0)


@pytest.mark.parametrize("kw, needle", [
    ({"profiles": ["eso-q5"]}, "invalid profiles = 'eso-q5': unknown profile; the bundled ones are eso-median"),
    ({"zeniths": [90.0]}, "invalid zeniths[0] = 90.0: must be < 80.0"),
    ({"zeniths": [-1.0]}, "invalid zeniths[0] = -1.0: must be ≥ 0.0"),
    ({"latitudes": [50.0]}, "invalid latitudes = 50.0: a latitude the bundled star counts tabulate: 30, 40, 60, 90"),
    ({"L0_m": 0.0}, "invalid L0_m = 0.0: an outer scale in metres > 0"),
    ({"L0_m": -5.0}, "invalid L0_m = -5.0"),
    ({"thresholds": []}, "invalid thresholds = []"),
    ({"out_dir": "x"}, "invalid out_dir = 'x': set by the study itself"),
    ({"keepout_arcsec": 99.0}, "invalid keepout_arcsec = 99.0"),
])
def test_bad_inputs_are_named_before_any_preparation(kw, needle, monkeypatch):
    def no_prep(self):
        raise AssertionError("prepared before the inputs were checked")

    monkeypatch.setattr(schema.System, "prepared", no_prep)
    with pytest.raises(ValueError) as e:
        conditions.sweep(skycov.System.harmoni_ltao(), n_fields=10, **kw)
    assert needle in str(e.value)


def test_write_carries_system_and_command(small_sweep, tmp_path):
    import pyarrow.parquet as pq

    res, _ = small_sweep
    res.config["command"] = "skycov sweep --test"
    paths = res.write(tmp_path)
    meta = pq.read_schema(tmp_path / "sweep.parquet").metadata
    assert skycov.System.from_dict(__import__("tomllib").loads(meta[b"system_toml"].decode())).name == "harmoni_ltao"
    assert meta[b"command"] == b"skycov sweep --test"
    csv = (tmp_path / "sweep.csv").read_text().splitlines()
    assert len(csv) == 9 and csv[0].startswith("profile,zenith_deg,L0_m,latitude_deg")
    assert all(p.exists() for p in paths) and (tmp_path / "sweep.png").stat().st_size > 10_000
    assert np.isfinite(res.table["median_jitter_mas"].to_numpy()).any()
