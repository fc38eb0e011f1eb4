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


def pointwise_mean(loop, panels=64, points=8):
    """(1/T)∫₀^T Var c(t) dt from the pointwise variances Var c(θT) (forms from the mirrors'
    exponential at each instant, no frame Gramian): composite Gauss–Legendre over the frame
    (M4 rings ten periods per 50 Hz frame)."""
    x, w = leggauss(points)
    th = ((np.arange(panels)[:, None] + 0.5 * (x + 1)) / panels).ravel()
    wt = np.tile(0.5 * w / panels, panels)
    return float(np.sum(wt * loop.noise_variance_at(th)))


def test_every_node_books_the_image_sum_of_its_loop(system):
    # Before the fix the 50 Hz nodes held noise propagations of −7116 … −58 000 (a neutral
    # Jordan block at z = 1 taken for a stable mode; control/neutral_tests.rs), and a first
    # fix on Krylov bases 0.053 for a true 1.26 (a fast mode dropped). Now every feasible
    # node's NPC is (1) the frame mean of its pointwise variances within 2e-8 (a time-domain
    # route without the frame Gramian, whose rounding on the 50 Hz frame left +1.2e-4 until
    # 2026-12-22; measured ≤ 4.9e-9 over the 8 nodes, the composite GL in θ) and (2) the image
    # sum of its tone responses within 5e-4: `tone_response` folds 32 images each side, whose
    # tail at 50 Hz leaves the image sum off by ≤ 3.5e-4 (2.2e-4 on the node of
    # control/neutral_tests.rs, where 400 images agree to 1.3e-7).
    prep = system.prepared()
    mir = system.loop.mirror_model()
    checked = 0
    worst_pt = worst_is = 0.0
    for a, table in enumerate(prep.core.tables):
        nodes = np.asarray(table.noise_nodes)
        _, res, npc = table.lookup_many(np.zeros(nodes.size, dtype=np.int64), nodes)
        for k in range(nodes.size):
            c = prep.core.node_controller(a, k)
            if c is None:
                continue
            lp = control.Loop(control._from_core(c), 50.0, system.lowfs.delay_frames, mir)
            got = lp.noise_propagation()
            pt, im = pointwise_mean(lp), image_sum_npc(lp)
            worst_pt = max(worst_pt, abs(pt / got - 1))
            worst_is = max(worst_is, abs(im / got - 1))
            assert got == pytest.approx(pt, rel=2e-8), (a, k)
            assert got == pytest.approx(im, rel=5e-4), (a, k)
            assert res[k] >= 0 and npc[k] >= 0, (a, k, res[k], npc[k])
            checked += 1
    print(f"pointwise ≤ {worst_pt:.2e}, 32-image sum ≤ {worst_is:.2e} over {checked} nodes")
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
