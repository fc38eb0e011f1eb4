"""The low-order sensor's hardware limits: the pick-off arms ([pickoff]) — the core search honours
max_ngs and the smallest separation (checked against an exhaustive enumeration written here), the
coverage run takes its defaults from the system, evaluate_asterism refuses what the arms cannot do
— and the per-rate SNR threshold (lowfs.snr_min_per_rate), which decides a star's usability at
each rate in the kernel, the search and the reports. Bad values are named."""

import dataclasses
import itertools
import math

import numpy as np
import pyarrow as pa
import pytest

import skycov
from skycov.coverage import run
from skycov.system.pickoff import Pickoff
from skycov.units import RAD_TO_ARCSEC

BANDS = ("V", "R", "I", "J", "H", "K")


def _field(rng, n):
    """n bright stars (H 13–16, usable at every rate) in the 60'' field, ≥ 2.5'' apart (no
    keep-out merging at 2''), with a pair ≈ 3–4'' apart (closer than the 5'' arms)."""
    pts = []
    while len(pts) < n - 1:
        r, t = 50 * math.sqrt(rng.uniform()), rng.uniform(0, 2 * math.pi)
        p = (r * math.cos(t), r * math.sin(t))
        if all(math.dist(p, q) > 2.5 for q in pts):
            pts.append(p)
    a = rng.uniform(0, 2 * math.pi)
    d = rng.uniform(3.0, 4.0)
    pts.append((pts[0][0] + d * math.cos(a), pts[0][1] + d * math.sin(a)))
    mags = rng.uniform(13.0, 16.0, size=n)
    return [(x, y, {b: float(m) for b in BANDS}) for (x, y), m in zip(pts, mags, strict=True)]


@pytest.fixture(scope="module")
def preset(harmoni_preset):
    """The HARMONI preset with its own pick-off limits (2 stars, 5''), prepared once (the
    session's, tests/conftest.py)."""
    return harmoni_preset


def test_search_is_the_exhaustive_minimum_over_the_allowed_asterisms(preset):
    # Independent truth: every asterism of 1 … max_ngs = 2 stars with no pair closer than 5''
    # enumerated here (itertools), evaluated by the batch kernel; the core search's best jitter
    # equals the minimum to 1e-12 (relative: the search orders an asterism's stars by flux, the
    # batch by index — the same solve in another order), on 6 random fields of 5 stars each
    # with one pair at 3–4''. The pair is refused: the search never picks it.
    system = preset
    assert (system.pickoff.max_ngs, system.pickoff.min_separation_arcsec) == (2, 5.0)
    prep = system.prepared()
    rng = np.random.default_rng(5)
    for _ in range(6):
        stars = _field(rng, 5)
        allowed = [c for k in (1, 2) for c in itertools.combinations(range(5), k)
                   if all(math.dist(stars[i][:2], stars[j][:2]) >= 5.0 for i, j in itertools.combinations(c, 2))]
        assert (0, 4) not in allowed  # the close pair
        t = skycov.evaluate_asterisms(system, stars, allowed)
        jit = t["jitter_mas"].to_numpy()
        want = float(np.min(jit))
        x, y, mags = skycov.asterism.stars_from(stars)
        arrays = skycov.asterism.kernel_stars(system, x, y, mags)
        b = prep.core.search_fields(arrays, np.array([0, 5], dtype=np.int64), (0.0, 0.0), 2.0 / RAD_TO_ARCSEC, 8, 2)
        got = math.sqrt(0.5 * sum(b[f"{k}_{a}"][0] for k in skycov.asterism.TERMS for a in "xy"))
        assert got == pytest.approx(want, rel=1e-12)
        chosen = tuple(sorted(int(i) for i in b["best_stars"][0] if i >= 0))
        assert chosen == allowed[int(np.argmin(jit))]
        # without the separation the close pair is allowed again (search default overridden)
        free = prep.core.search_fields(arrays, np.array([0, 5], dtype=np.int64), (0.0, 0.0), 2.0 / RAD_TO_ARCSEC, 8, 2,
                                       min_separation_rad=0.0)
        assert free["n_ngs"][0] >= 1


def test_evaluate_asterism_refuses_what_the_arms_cannot_do(preset):
    m = {b: 14.0 for b in BANDS}
    with pytest.raises(ValueError, match=r"3 guide stars; the system's pick-off arms track at most "
                                         r"pickoff.max_ngs = 2"):
        skycov.evaluate_asterism(preset, [(0, 0, m), (20, 0, m), (0, 20, m)])
    with pytest.raises(ValueError, match=r"stars 0 and 1 are 3'' apart; two pick-off arms cannot come closer than "
                                         r"pickoff.min_separation_arcsec = 5''"):
        skycov.evaluate_asterism(preset, [(0, 0, m), (3, 0, m)])
    # two stars 5'' apart are allowed (the limit is "closer than")
    assert skycov.evaluate_asterism(preset, [(0, 0, m), (5, 0, m)]).valid
    annulus = skycov.System.harmoni_ltao(pickoff=Pickoff(field_inner_radius_arcsec=10.0))
    with pytest.raises(ValueError, match=r"invalid stars\[0\] position = \(3, 4\) arcsec: inside the technical field's "
                                         r"inner radius pickoff.field_inner_radius_arcsec = 10''"):
        skycov.evaluate_asterism(annulus, [(3, 4, m)])


def test_coverage_defaults_come_from_the_system():
    # configure() is cheap (no preparation): the defaults of max_ngs and the annulus's inner
    # radius are the system's [pickoff]; asking for more stars than the arms is refused
    s = skycov.System.harmoni_ltao(pickoff=Pickoff(max_ngs=2, field_inner_radius_arcsec=10.0))
    cfg = run.configure(s, n_fields=10)
    assert (cfg["max_ngs"], cfg["inner_radius_arcsec"]) == (2, 10.0)
    with pytest.raises(ValueError, match=r"invalid max_ngs = 3: at most the system's pick-off arms, "
                                         r"pickoff.max_ngs = 2"):
        run.configure(s, n_fields=10, max_ngs=3)
    free = skycov.System.harmoni_ltao(pickoff=Pickoff.none())
    assert run.configure(free, n_fields=10)["max_ngs"] == 4


@pytest.mark.parametrize("kw, msg", [
    ({"max_ngs": 0}, r"invalid pickoff.max_ngs = 0: the number of pick-off arms, 1 to 4"),
    ({"max_ngs": 5}, r"invalid pickoff.max_ngs = 5"),
    ({"min_separation_arcsec": -1.0}, r"invalid pickoff.min_separation_arcsec = -1"),
    ({"field_inner_radius_arcsec": 60.0}, r"invalid pickoff.field_inner_radius_arcsec = 60.0: below the technical "
                                          r"field's radius field_radius_arcsec = 60 arcsec"),
    ({"field_inner_radius_arcsec": -2.0}, r"invalid pickoff.field_inner_radius_arcsec = -2"),
    ({"snr_threshold_per_rate": {"500": 3.0}}, r"invalid pickoff.snr_threshold_per_rate = \{'500': 3.0\}: moved to "
                                                r"lowfs.snr_min_per_rate"),
])
def test_bad_pickoff_values_are_named(kw, msg):
    with pytest.raises(ValueError, match=msg):
        skycov.System.harmoni_ltao(pickoff=Pickoff(**kw))


def test_pickoff_round_trips_through_toml(tmp_path):
    s = skycov.System.harmoni_ltao(pickoff=Pickoff(max_ngs=1, field_inner_radius_arcsec=5.0,
                                                   min_separation_arcsec=8.0))
    p = tmp_path / "s.toml"
    s.to_toml(p)
    assert "[pickoff]" in p.read_text()
    back = skycov.System.from_toml(p)
    assert back.pickoff == s.pickoff
    p.write_text(p.read_text().replace("max_ngs = 1", "max_ngs = 0"))
    with pytest.raises(ValueError, match=r"invalid pickoff.max_ngs = 0"):
        skycov.System.from_toml(p)


def _with_thresholds(system, table):
    return system.with_(lowfs=dataclasses.replace(system.lowfs, snr_min_per_rate=table))


def test_a_fast_rate_threshold_excludes_a_star_the_slow_rates_accept(preset):
    # A bright star B (H 12, SNR 62 at 800 Hz) and a fainter one M (H 16 and 16.5: SNR 4.9 and
    # 3.5 at 800 Hz, above the preset's lowfs.snr_min = 3, so the default uses both at 800 Hz).
    # The threshold 20 at 800 Hz only (the other rates keep 3) leaves the kernel two choices:
    # B alone at 800 Hz, or both at a slower rate. Whichever it takes, every star's `usable` in
    # the report is SNR ≥ that rate's threshold (exact: the report's SNR is the one compared),
    # n_used counts them, and the jitter is no better than the default's (fewer options) and
    # no worse than B alone. Both outcomes occur over the two magnitudes (the test sees each
    # branch). The search over the field equals the best of its three asterisms evaluated one
    # by one (relative 1e-12, as above). The brute force over rates and stars is the core's
    # test search::tests::a_per_rate_threshold_picks_the_rate_and_stars_of_the_brute_force.
    # With the analytic centroid noise: the threshold logic checked here is the same under either
    # model (the SNR compared is the analytic one under both, docs/system.md), but which branch
    # the kernel takes is not — with the physical default's speckle floor on B the strict system
    # takes B alone at 800 Hz for every M of H 15 … 17.5 (measured 2026-12-22), so the test would
    # no longer see the slower rate's branch.
    preset = preset.with_(lowfs=dataclasses.replace(preset.lowfs, noise_model="analytic"))
    strict = _with_thresholds(preset, {"800": 20.0})
    outcomes = set()
    # (B, M) pairs: B at H 12 with M at 16 takes B alone at 800 Hz; B at H 14.5 with M at 16.5
    # both at 500 Hz (measured 2026-12-22 after the continuous-residual rejection, whose ripple
    # made the slow rates costlier: with B at H 12 the slow branch no longer occurs for any M).
    for bm, m in ((12.0, 16.0), (14.5, 16.5)):
        stars = [(10.0, 0.0, {b: bm for b in BANDS}), (-12.0, 15.0, {b: m for b in BANDS})]
        base = skycov.evaluate_asterism(preset, stars)
        assert base.valid and base.frame_rate_hz == 800.0 and base.n_used == 2
        assert 3.0 <= base.stars[1].snr < 20.0
        got = skycov.evaluate_asterism(strict, stars)
        thr = 20.0 if got.frame_rate_hz == 800.0 else 3.0
        assert [st.usable for st in got.stars] == [st.snr >= thr for st in got.stars]
        assert got.n_used == sum(st.usable for st in got.stars)
        outcomes.add((got.frame_rate_hz == 800.0, got.n_used))
        b_alone = skycov.evaluate_asterism(strict, stars[:1])
        assert base.jitter_mas <= got.jitter_mas <= b_alone.jitter_mas
        x, y, mags = skycov.asterism.stars_from(stars)
        arrays = skycov.asterism.kernel_stars(strict, x, y, mags)
        t = skycov.evaluate_asterisms(strict, stars, [(0,), (1,), (0, 1)])
        b = strict.prepared().core.search_fields(arrays, np.array([0, 2], dtype=np.int64), (0.0, 0.0),
                                                 2.0 / RAD_TO_ARCSEC, 8, 2)
        found = math.sqrt(0.5 * sum(b[f"{k}_{a}"][0] for k in skycov.asterism.TERMS for a in "xy"))
        assert found == pytest.approx(float(np.min(t["jitter_mas"].to_numpy())), rel=1e-12)
        assert b["n_usable"][0] == 2  # M is usable at some rate either way
    assert outcomes == {(True, 1), (False, 2)}


def test_a_table_of_snr_min_at_every_rate_reproduces_the_default_bit_for_bit(preset):
    # The per-rate path of the core (one threshold per rate) with lowfs.snr_min at every rate is
    # the single-threshold path: the same search, bit for bit (==), on a small coverage run
    # (200 random fields at the pole, seed 3) — every jitter, star choice and usable count.
    same = _with_thresholds(preset, {f"{r:g}": preset.lowfs.snr_min for r in preset.lowfs.frame_rates_hz})
    assert same.lowfs.snr_min_at_rates == [3.0] * len(preset.lowfs.frame_rates_hz)
    assert preset.lowfs.snr_min_at_rates is None
    a = run.run_coverage(preset, n_fields=200, seed=3).fields
    b = run.run_coverage(same, n_fields=200, seed=3).fields
    assert a.column_names == b.column_names and a.num_rows == 200
    for col in a.column_names:
        x, y = a[col], b[col]
        if pa.types.is_floating(x.type):
            assert np.array_equal(x.to_numpy(), y.to_numpy(), equal_nan=True), col
        else:
            assert x.to_pylist() == y.to_pylist(), col
    assert 0 < int(np.sum(a["valid"].to_numpy())) < 200  # a run with valid and invalid fields


@pytest.mark.parametrize("table, msg", [
    ({"650": 3.0}, r"invalid lowfs.snr_min_per_rate = '650': keys are candidate frame rates in Hz "
                   r"\(lowfs.frame_rates_hz: 50, 100, 150, 200, 300, 400, 500, 800\)"),
    ({"fast": 3.0}, r"invalid lowfs.snr_min_per_rate = 'fast': keys are candidate frame rates"),
    ({"800": -1.0}, r"invalid lowfs.snr_min_per_rate.800 = -1.0: must be ≥ 0"),
    ({"800": float("nan")}, r"invalid lowfs.snr_min_per_rate.800 = nan: a finite number"),
    ({"800": "high"}, r"invalid lowfs.snr_min_per_rate.800 = 'high': a number"),
    ({800: 4.0, "800.0": 5.0}, r"invalid lowfs.snr_min_per_rate = '800.0': one threshold per rate; "
                               r"800 Hz is given twice"),
    ([5.0] * 8, r"invalid lowfs.snr_min_per_rate = \[5.0, .*a table \{frame rate in Hz: SNR threshold\}"),
])
def test_bad_snr_tables_are_named(table, msg):
    lowfs = dataclasses.replace(skycov.System.harmoni_ltao().lowfs, snr_min_per_rate=table)
    with pytest.raises(ValueError, match=msg):
        skycov.System.harmoni_ltao(lowfs=lowfs)


def test_snr_table_round_trips_through_toml_and_the_old_key_names_the_new(tmp_path):
    lowfs = dataclasses.replace(skycov.System.harmoni_ltao().lowfs, snr_min_per_rate={800: 5.0, "500": 4})
    s = skycov.System.harmoni_ltao(lowfs=lowfs)
    assert s.lowfs.snr_min_per_rate == {"500": 4.0, "800": 5.0}
    assert s.lowfs.snr_min_at_rates == [3.0] * 6 + [4.0, 5.0]
    p = tmp_path / "s.toml"
    s.to_toml(p)
    back = skycov.System.from_toml(p)
    assert back.lowfs.snr_min_per_rate == s.lowfs.snr_min_per_rate
    p.write_text(p.read_text() + '\n[pickoff.snr_threshold_per_rate]\n800 = 5.0\n')
    with pytest.raises(ValueError, match=r"invalid pickoff.snr_threshold_per_rate = \{'800': 5.0\}: moved to "
                                         r"lowfs.snr_min_per_rate"):
        skycov.System.from_toml(p)
