"""The cascaded-1 tables on the HARMONI preset (docs/validation.md, the faint star on axis): the
smallest system that reached Python with a negative variance — one frame rate (50 Hz), a 4-node
noise grid — now books variances, each node's noise propagation equal to an independent image
sum of its loop, and the faint star's budget is a variance again."""

import dataclasses

import numpy as np
import pytest
from numpy.polynomial.legendre import leggauss

import skycov
from skycov import control
from skycov.asterism import evaluate_asterism


def image_sum_npc(loop, panels=256):
    """NPC = 2T ∫_0^{f_s/2} Σ_m |A_m(f)|² / |h_wfs(f)|² df (Åström & Wittenmark §7.5): a unit
    sample sequence of measurement noise at f gives the continuous correction Σ_m A_m/h_wfs(f)
    (A_m the loop's tone response, measured through the frame average h_wfs = sinc(fT));
    white noise of unit variance per frame has the two-sided density T. Gauss–Legendre (32
    points) on log-spaced panels over [1e-6, f_s/2]."""
    fs = loop.frame_rate_hz
    x, w = leggauss(32)
    edges = np.geomspace(1e-6, fs / 2, panels + 1)
    a, b = edges[:-1, None], edges[1:, None]
    f = (0.5 * (a + b) + 0.5 * (b - a) * x).ravel()
    wt = (0.5 * (b - a) * w).ravel()
    a0, ripple = loop.tone_response(f)
    return 2 / fs * np.sum(wt * (np.abs(a0) ** 2 + ripple) / np.sinc(f / fs) ** 2)


@pytest.fixture(scope="module")
def system():
    base = skycov.System.harmoni_ltao()
    return base.with_(loop=dataclasses.replace(base.loop, controller="cascaded_1", n_noise=4),
                      lowfs=dataclasses.replace(base.lowfs, frame_rates_hz=(50.0,)))


def test_every_node_books_the_image_sum_of_its_loop(system):
    # Before the fix the 50 Hz nodes held noise propagations of −7116 … −58 000 (a neutral
    # Jordan block at z = 1 taken for a stable mode; control/neutral_tests.rs), and a first
    # fix on Krylov bases 0.053 for a true 1.26 (a fast mode dropped). Now every feasible
    # node's NPC is its loop's image sum within 1e-3 relative (measured 1.0e-4 … 2.8e-4 over
    # the 7 nodes: the two routes differ by that on this topology, 1e-7 for the integrator).
    prep = system.prepared()
    mir = system.loop.mirror_model()
    checked = 0
    for a, table in enumerate(prep.core.tables):
        nodes = np.asarray(table.noise_nodes)
        _, res, npc = table.lookup_many(np.zeros(nodes.size, dtype=np.int64), nodes)
        for k in range(nodes.size):
            c = prep.core.node_controller(a, k)
            if c is None:
                continue
            lp = control.Loop(control._from_core(c), 50.0, system.lowfs.delay_frames, mir)
            truth = image_sum_npc(lp)
            assert lp.noise_propagation() == pytest.approx(truth, rel=1e-3), (a, k)
            assert res[k] >= 0 and npc[k] >= 0, (a, k, res[k], npc[k])
            checked += 1
    assert checked >= 6


def test_the_faint_star_on_axis_has_a_budget_again(system):
    # The case of the matrix that stopped in units.one_axis_rms (math domain error): every
    # term ≥ 0 and a noise term on both axes at H 17.5 (measured x 0.051, y 0.033 mas² at
    # 50 Hz with the 4-node grid; > 0.01 asserted).
    r = evaluate_asterism(system, [(0.0, 0.0, {"H": 17.5})])
    assert r.valid and r.frame_rate_hz == 50.0
    for terms in (r.terms_x, r.terms_y):
        assert all(v >= 0 for v in terms.values()), terms
        assert terms["noise"] > 0.01, terms
    assert np.isfinite(r.jitter_mas)
