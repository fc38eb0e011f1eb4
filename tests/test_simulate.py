"""End-to-end Monte Carlo of the tip/tilt loop (skycov.simulate, core end_to_end) against
independent truth: the loop's noise propagation closed form, the von Kármán tilt covariance of the
covariance module (used ONLY as the reference here: the simulation measures tilt on its own
screens), and the analytic budget on a case where its assumptions hold (discrete loop, bright star
on axis). Tolerances come from the Monte Carlo's own standard errors (batch means within a run,
the spread across seeds between runs); seeds are fixed, so every number below is reproducible."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import skycov
from skycov.simulate import TERMS, simulate_asterism
from skycov.units import RAD_TO_ARCSEC, RAD_TO_MAS

BRIGHT = [(0.0, 0.0, {"H": 12.0})]


@pytest.fixture(scope="module")
def discrete():
    """HARMONI with the integrator and the discrete loop (no M4/M5): the loop of the closed forms."""
    s = skycov.System.harmoni_ltao()
    return s.with_(loop=dataclasses.replace(s.loop, controller="integrator", mirrors="none"))


def test_noise_only_run_propagates_noise_by_the_integrator_closed_form(discrete):
    # Independent truth: an integrator of gain g with a 2-frame delay passes white measurement
    # noise of per-frame variance σ²_n to the residual as g(1+g)/((1−g)(2+g)) σ²_n (Parseval on
    # h_ol = g z⁻²/(1 − z⁻¹); docs/controllers.md). σ²_n is measured in the same run (the
    # reconstructed tilt's noise R(m − m_true) per frame), g is the budget's chosen gain.
    # Tolerance 3 batch-means SE (20 s at the chosen rate: SE ≈ 1 % of the variance).
    # Measured (seed 5): within 1 SE on both axes.
    r = simulate_asterism(discrete, BRIGHT, duration_s=20.0, seed=5, terms=("noise",), total=False)
    g = r.budget.controller["x"].gain
    npc = g * (1 + g) / ((1 - g) * (2 + g))
    m = r.terms["noise"]
    for ax, ms, se, s2 in (("x", m.x, m.se_x, r.estimate_noise[0]), ("y", m.y, m.se_y, r.estimate_noise[1])):
        assert se < 0.03 * ms
        assert abs(ms - npc * s2) < 3 * se, (ax, ms, se, npc * s2)
        # the budget's noise term is the same closed form on its own σ²_n: within 2 σ of the run
        b = r.budget_x["noise"] if ax == "x" else r.budget_y["noise"]
        assert abs(ms - b) < 2 * se + 0.02 * b, (ax, ms, se, b)
    # pinned: 800 Hz, g = 0.5, NPC 0.6
    assert r.frame_rate_hz == 800.0 and g == pytest.approx(0.5, abs=1e-4)


def test_bright_on_axis_integrator_matches_the_budget(discrete):
    # Independent truth for the loop: the budget's total for a bright star on axis (tomography
    # ~0, noise small; wind shake dominates tilt) must be reproduced by the time-domain loop
    # on screens + wind-shake series within the MC's 2 σ (batch means over 30 s). Every input
    # on. Measured (seed 2): x 0.0144 ± 0.0016 vs 0.0153, y 1.79 ± 0.32 vs 1.77 (60 s).
    r = simulate_asterism(discrete, BRIGHT, duration_s=30.0, seed=2, terms=())
    t = r.total
    for ms, se, b in ((t.x, t.se_x, r.budget_total("x")), (t.y, t.se_y, r.budget_total("y"))):
        assert abs(ms - b) < 2 * se, (ms, se, b)
    assert r.used == [0]


def test_open_loop_tilt_and_anisoplanatism_are_von_karman(discrete):
    # Independent truth: the von Kármán Z-tilt variance C(0) and the anisoplanatic difference
    # 2(C(0) − C(θ)) per axis between the science (on axis) and a star 30″ off axis, from the
    # covariance module's table (reference only). The GLAO reconstructor of one star is the
    # star's own tilt, so the run's "reconstruction" error φ_sci − φ_star is the difference.
    # Turbulence only, 10 seeds × 2 s (independent screens) → mean ± SE across seeds;
    # tolerance 3 SE. Measured: in the run's log below.
    s = discrete.with_(reconstruction=dataclasses.replace(discrete.reconstruction, kind="glao"))
    stars = [(30.0, 0.0, {"H": 12.0})]
    ol, rec = [], []
    for seed in range(10):
        r = simulate_asterism(s, stars, duration_s=2.0, seed=100 + seed, terms=("turbulence",), burn_in_s=0.0,
                              total=False)
        ol.append(r.open_loop)
        rec.append(r.reconstruction)
    cov = s.prepared().core.covariance
    th = 30.0 / RAD_TO_ARCSEC
    c = np.asarray(cov.matrix([0.0, 0.0, th, 0.0], [0.0, 0.0, th, 0.0]))
    k = (4.0 / s.telescope.diameter_m * RAD_TO_MAS) ** 2  # m² of Noll coefficient → mas²
    var = 0.5 * (c[0, 0] + c[1, 1]) * k
    diff = [(c[0, 0] + c[2, 2] - 2 * c[0, 2]) * k, (c[1, 1] + c[3, 3] - 2 * c[1, 3]) * k]
    ol, rec = np.array(ol), np.array(rec)
    n = len(ol)
    mc = ol.mean(axis=1)
    assert abs(mc.mean() - var) < 3 * mc.std(ddof=1) / np.sqrt(n), (mc.mean(), mc.std(ddof=1) / np.sqrt(n), var)
    for ax in range(2):
        m, se = rec[:, ax].mean(), rec[:, ax].std(ddof=1) / np.sqrt(n)
        assert abs(m - diff[ax]) < 3 * se, (ax, m, se, diff[ax])


def test_bad_inputs_are_refused_by_name(discrete):
    with pytest.raises(ValueError, match="invalid terms = 'seeing'"):
        simulate_asterism(discrete, BRIGHT, duration_s=1.0, terms=("seeing",))
    with pytest.raises(ValueError, match="invalid duration_s"):
        simulate_asterism(discrete, BRIGHT, duration_s=-1.0, terms=())
    with pytest.raises(ValueError, match="invalid duration_s"):
        simulate_asterism(discrete, BRIGHT, duration_s=0.01, terms=())  # fewer than 10 frames a batch
    with pytest.raises(ValueError, match="invalid sub_steps"):
        simulate_asterism(discrete, BRIGHT, duration_s=1.0, terms=(), sub_steps=0)
    with pytest.raises(ValueError, match="invalid stars"):
        simulate_asterism(discrete, [(0.0, 0.0, {"H": 30.0})], duration_s=1.0, terms=())
    assert TERMS == ("turbulence", "noise", "windshake", "vibration")


def test_wind_shake_through_the_loop_matches_the_budget_with_the_common_mode_prior():
    # Issue #12 item 4: the telescope's wind shake is common to every star and the science; the
    # MMSE prior holds it (budget/common_mode.rs), so the reconstructor passes it with G ≈ 1 and
    # the budget books what still leaks, ∫|1 − G H|² S. Case: the preset (LQG-AR2, M4/M5), two
    # bright stars 30″ / 45″ off axis, x axis (its shake is far below the loop's bandwidth). With
    # a prior without the shake the MC measured 0.161 ± 0.020 mas² against a budget of 0.0439
    # (docs/validation.md, 20 s, seed 1: G_xx = 0.998, G_xy = −2e-3 left the shake unseen).
    # Wind shake only, 10 s, seed 3: the MC within 3 SE of the budget's term (measured 0.0417 ±
    # 0.0038 vs 0.0442, −0.7 SE; the earlier design's 0.161 would be 30 SE off), and G within 2e-3 of I
    # (measured G_xx = 1.00097, G_yx = −1.06e-3: two stars, the MMSE's anisoplanatic weights).
    s = skycov.System.harmoni_ltao()
    stars = [(30.0, 0.0, {"H": 12.0}), (-20.0, 40.0, {"H": 13.0})]
    r = simulate_asterism(s, stars, duration_s=10.0, seed=3, terms=("windshake",), total=False)
    m = r.terms["windshake"]
    budget = r.budget_x["windshake"]
    assert abs(m.x - budget) < 3 * m.se_x, (m.x, m.se_x, budget)
    g = np.asarray(r.common_gain)
    assert np.abs(g - np.eye(2)).max() < 2e-3, g
