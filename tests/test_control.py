"""Loops and controllers against closed forms, python-control, scipy and time-domain runs."""

import math

import control as ct
import numpy as np
import pytest
from scipy.linalg import solve_discrete_are

from skycov import control

FS = 500.0


def ar2_psd(a1, a2, var, fs=FS, n=200_001):
    """One-sided PSD of the discrete AR2 process x_{k+1} = a1 x_k + a2 x_{k-1} + v (exact:
    2 σ² T / |e^{iω} − a1 − a2 e^{−iω}|², ω = 2πfT) on a fine grid of (0, fs/2]."""
    f = np.linspace(0, fs / 2, n)[1:]
    w = 2 * np.pi * f / fs
    return f, 2 * var / fs / np.abs(np.exp(1j * w) - a1 - a2 * np.exp(-1j * w)) ** 2


def ar2_series(a1, a2, var, n, rng):
    x = np.zeros(n)
    v = rng.standard_normal(n) * np.sqrt(var)
    for k in range(2, n):
        x[k] = a1 * x[k - 1] + a2 * x[k - 2] + v[k]
    return x


@pytest.mark.parametrize("g", [0.1, 0.4, 0.7, 0.95])
def test_integrator_two_frame_delay_closed_forms(g):
    """Discrete loop, d = 2: noise propagation g(1+g)/((1−g)(2+g)) (H2 norm of g/(z²−z+g)),
    gain margin 1/g: to 1e-9 and 1e-6 dB."""
    loop = control.Loop(control.Integrator(g), FS, 2)
    assert loop.noise_propagation() == pytest.approx(g * (1 + g) / ((1 - g) * (2 + g)), rel=1e-9)
    assert loop.margins().gain_db == pytest.approx(20 * np.log10(1 / g), abs=1e-6)
    assert loop.is_stable()


@pytest.mark.parametrize("g", [0.3, 1.0, 1.8])
def test_integrator_one_frame_delay_closed_form(g):
    """d = 1: noise propagation g/(2 − g), stable for g < 2."""
    assert control.Loop(control.Integrator(g), FS, 1).noise_propagation() == pytest.approx(g / (2 - g), rel=1e-9)


def test_stability_boundaries():
    """Closed-loop poles: stable for g < 1 (d = 2) and g < 2 (d = 1); unstable loops refuse
    to give a residual or a noise propagation."""
    assert control.Loop(control.Integrator(0.999), FS, 2).is_stable()
    assert not control.Loop(control.Integrator(1.001), FS, 2).is_stable()
    assert control.Loop(control.Integrator(1.999), FS, 1).is_stable()
    assert not control.Loop(control.Integrator(2.001), FS, 1).is_stable()
    bad = control.Loop(control.Integrator(1.2), FS, 2)
    with pytest.raises(ValueError, match="unstable"):
        bad.noise_propagation()
    f, s = ar2_psd(1.9, -0.905, 1.0)
    with pytest.raises(ValueError, match="unstable"):
        bad.residual_variance(f, s)


def _python_control_loop(loop):
    """The same open loop built in python-control from the controller's state-space and z^-d."""
    a, b, c, d = loop.state_space()
    dt = 1 / loop.frame_rate_hz
    ctrl = ct.ss(a, b.reshape(-1, 1), c.reshape(1, -1), [[d]], dt) if a.size else ct.tf([d], [1], dt)
    delay = ct.tf([1], [1] + [0] * int(loop.delay_frames), dt)
    return ct.series(ctrl, delay)


@pytest.mark.parametrize("ctrl", [control.Integrator(0.3), control.Integrator(0.6, leak=0.01),
                                  control.DoubleIntegratorLead(0.05, 40.0, 8.0),
                                  control.LQG((1.95, -0.96), 1.0, 5.0)])
def test_margins_equal_python_control(ctrl):
    """Gain margin (dB, Hz) and phase margin (deg, Hz) equal python-control's
    stability_margins on the same open loop: 1e-3 dB / 1e-3 deg, 1e-3 relative in frequency."""
    loop = control.Loop(ctrl, FS, 2)
    assert loop.is_stable()
    gm, pm, _sm, wpc, wgc, _wms = ct.stability_margins(_python_control_loop(loop))
    m = loop.margins()
    assert m.gain_db == pytest.approx(20 * np.log10(gm), abs=1e-3)
    assert m.gain_hz == pytest.approx(wpc / (2 * np.pi), rel=1e-3)
    assert m.phase_deg == pytest.approx(pm, abs=1e-3)
    assert m.phase_hz == pytest.approx(wgc / (2 * np.pi), rel=1e-3)


def test_dare_equals_scipy():
    """Doubling solution of the discrete Riccati equation equals scipy's, for a random stable
    case and the LQG filter equation of a near-integrator AR2 model (1e-9 relative)."""
    rng = np.random.default_rng(3)
    a = rng.standard_normal((4, 4)) * 0.4
    b = rng.standard_normal((4, 2))
    q = np.eye(4) * 0.5
    r = np.eye(2) * 2.0
    np.testing.assert_allclose(control.solve_dare(a, b, q, r), solve_discrete_are(a, b, q, r), rtol=1e-9, atol=1e-12)
    a_ar = np.array([[1.999, -0.9991], [1.0, 0.0]])
    args = (a_ar.T, np.array([[1.0], [0.0]]), np.diag([1.0, 0.0]), np.array([[3.0]]))
    np.testing.assert_allclose(control.solve_dare(*args), solve_discrete_are(*args), rtol=1e-9)


def test_ar_fit_recovers_an_exact_ar2():
    """Yule–Walker on the exact AR2 PSD returns its coefficients and innovation variance."""
    f, s = ar2_psd(1.9, -0.905, 2.5)
    lqg = control.LQG.ar2(f, s, FS, measurement_var=1.0)
    np.testing.assert_allclose(lqg.ar_coefs, (1.9, -0.905), rtol=1e-5)
    assert lqg.innovation_var == pytest.approx(2.5, rel=1e-4)


def test_lqg_names_its_two_variances_and_the_old_keyword_is_deprecated():
    """Issue #10: the LQG's AR driving noise is ``innovation_var`` and its sensor noise
    ``measurement_var``; ``noise_var`` (the README's keyword before) still works with a
    DeprecationWarning and gives the same controller. Truth, the scalar Kalman predictor in
    closed form for AR1 a = 0.9, Q = innovation_var = 1, R = measurement_var = 2, d = 1: the
    filter DARE P = a²PR/(P + R) + Q has the positive root P = (c + √(c² + 4QR))/2,
    c = Q − R(1 − a²) (= 1.7578), the gain is M = P/(P + R); with x̂_{k|k−1} = a x̂_{k−1|k−1} =
    u_{k−1} and z_k = e_k + u_{k−1} the controller is u_k = a(u_{k−1} + M e_k),
    C(z) = aM/(1 − a z⁻¹). Its noise propagation on the discrete loop h = z⁻¹C, the mean of
    |h/(1 + h)|² over the unit circle (midpoint rule, 4096 points: spectrally accurate for this
    smooth periodic integrand), must equal the core's to 1e-6 (its quadrature)."""
    f, s = ar2_psd(1.9, -0.905, 2.5)
    new = control.LQG.ar2(f, s, FS, measurement_var=0.7)
    with pytest.warns(DeprecationWarning, match="noise_var is deprecated, use measurement_var"):
        old = control.LQG.ar2(f, s, FS, noise_var=0.7)
    assert old == new and new.measurement_var == 0.7
    with pytest.warns(DeprecationWarning, match="LQG.noise_var is deprecated"):
        assert new.noise_var == 0.7
    with pytest.raises(TypeError, match="give measurement_var only"):
        control.LQG.ar1(f, s, FS, 0.7, noise_var=0.7)
    with pytest.raises(TypeError, match="missing measurement_var"):
        control.LQG.fit(1, f, s, FS)
    a, q, r = 0.9, 1.0, 2.0
    c = q - r * (1 - a * a)
    p = (c + math.sqrt(c * c + 4 * q * r)) / 2
    assert p == pytest.approx(1.7578, abs=1e-4)
    m = p / (p + r)
    lqg = control.Loop(control.LQG((a,), innovation_var=q, measurement_var=r), FS, 1)
    z = np.exp(2j * np.pi * (np.arange(4096) + 0.5) / 4096)
    h = a * m / (1 - a / z) / z
    assert lqg.noise_propagation() == pytest.approx(np.mean(np.abs(h / (1 + h)) ** 2), rel=1e-6)


def test_lqg_beats_the_best_integrator_on_an_ar2_disturbance():
    """For an AR2 disturbance plus white noise the LQG (exact model) total error is below the
    best integrator's (gain scanned finely): the LQG is the minimum-variance linear controller."""
    f, s = ar2_psd(1.95, -0.955, 1.0)
    noise = 20.0
    best = min(
        control.Loop(control.Integrator(g), FS, 2).residual_variance(f, s)
        + noise * control.Loop(control.Integrator(g), FS, 2).noise_propagation()
        for g in np.linspace(0.02, 0.95, 94)
    )
    lqg = control.Loop(control.LQG.ar2(f, s, FS, noise), FS, 2)
    total = lqg.residual_variance(f, s) + noise * lqg.noise_propagation()
    assert total < best
    assert control.Loop(control.LQG.ar1(f, s, FS, noise), FS, 2).is_stable()


@pytest.mark.parametrize("mirrors, tol, delay", [(None, 0.03, 2.0), (control.EltM4M5(), 0.05, 2.0),
                                                 (control.EltM4M5(), 0.05, 1.65)])
def test_time_domain_reproduces_frequency_domain(mirrors, tol, delay):
    """Long stationary runs (2¹⁷ frames): residual variance of an AR2 disturbance matches
    ∫|RTF|²PSD and the noise-only run, the continuous correction sampled at 8 instants per
    frame, matches NPC·σ² (the continuous residual's noise propagation). Discrete loop: 3 %
    (statistical error of the variance estimate ~1 %). Hybrid loop: 5 % for the disturbance,
    3 % for the noise (statistics; the 8-point midpoint rule's bias is < 0.1 %, checked below
    with `noise_variance_at`). A fractional delay (1.65 frames) exercises the command
    switching inside a frame."""
    rng = np.random.default_rng(11)
    n = 2**17
    loop = control.Loop(control.Integrator(0.4), FS, delay, mirrors=mirrors)
    x = ar2_series(1.9, -0.905, 1.0, n, rng)
    f, s = ar2_psd(1.9, -0.905, 1.0)
    r, u = loop.simulate(x)
    assert np.var(r[2000:]) == pytest.approx(loop.residual_variance(f, s), rel=tol)
    r, u8 = loop.simulate(np.zeros(n), rng.standard_normal(n), instants=8)
    assert len(r) == 8 * n and len(u8) == n
    assert np.mean(r[16000:] ** 2) == pytest.approx(loop.noise_propagation(), rel=0.03)
    midpoints = loop.noise_variance_at((np.arange(8) + 0.5) / 8).mean()
    assert midpoints == pytest.approx(loop.noise_propagation(), rel=1e-3)
    assert len(u) == n


def test_hybrid_loop_with_ideal_mirrors_contains_the_discrete_loop():
    """With an ideal M4 (50 kHz) taking everything (low-pass and M5 at 1 mHz), a command held
    for a frame after one frame of latency and averaged by the sensor is exactly z^-2: every
    pole of the discrete loop (|p| = 1/√2 for g = 0.5) is a pole of the sampled hybrid loop, to
    5e-3 (the M4's residual lag 2ξ/ω ≈ 4.5 µs moves them by ~1e-3); the other hybrid poles belong
    to the slow M5 path and to M4."""
    fast = control.EltM4M5(low_pass_hz=1e-3, m4_hz=5e4, m4_damping=0.7, m5_hz=1e-3)
    hyb = control.Loop(control.Integrator(0.5), FS, 2, mirrors=fast).closed_loop_poles()
    disc = control.Loop(control.Integrator(0.5), FS, 2).closed_loop_poles()
    for p in disc:
        if abs(p) > 1e-9:
            assert np.min(np.abs(hyb - p)) < 5e-3, (p, hyb)


def test_bad_loop_input():
    with pytest.raises(ValueError, match="frame_rate_hz"):
        control.Loop(control.Integrator(0.4), 0.0, 2)
    with pytest.raises(ValueError, match="delay_frames"):
        control.Loop(control.Integrator(0.4), FS, -1)
    with pytest.raises(ValueError, match="delay_frames"):
        control.Loop(control.Integrator(0.4), FS, 1.5)  # discrete loop needs whole frames
    with pytest.raises(ValueError, match="nu0_hz"):
        control.Loop(control.DoubleIntegratorLead(0.1, 300.0, 4.0), FS, 2)
    with pytest.raises(ValueError, match="measurement_var"):
        control.Loop(control.LQG((0.9,), 1.0, -1.0), FS, 2)
    loop = control.Loop(control.Integrator(0.4), FS, 2)
    with pytest.raises(ValueError, match="f_hz"):
        loop.residual_variance([1.0, 1.0, 2.0], [1.0, 1.0, 1.0])
    with pytest.raises(ValueError, match="psd"):
        loop.residual_variance([1.0, 2.0], [1.0, float("nan")])
    with pytest.raises(ValueError, match="noise"):
        loop.simulate([0.0, 1.0], [0.0])


def test_tuned_integrator_matches_a_fine_gain_scan():
    """control.tune on an AR2 disturbance + noise is at least as good as the best of a 0.002-step
    gain scan done here through the public API and within 5e-3 of it (the optimum sits on the
    GM = 6 dB boundary, where one scan step changes the total by ~3e-3), and meets its margins."""
    f, s = ar2_psd(1.95, -0.955, 1.0)
    noise = 20.0
    best = np.inf
    for g in np.arange(0.002, 0.999, 0.002):
        lp = control.Loop(control.Integrator(g), FS, 2)
        m = lp.margins()
        if m.gain_db < 6 or m.phase_deg < 30:
            continue
        best = min(best, lp.residual_variance(f, s) + noise * lp.noise_propagation())
    t = control.tune(control.Integrator(0.1), f, s, noise, FS, 2)
    assert t.total_var <= best * (1 + 1e-4)
    assert t.total_var == pytest.approx(best, rel=5e-3)
    m = t.loop.margins()
    assert m.gain_db >= 6 - 1e-2 and m.phase_deg >= 30 - 1e-2


@pytest.mark.parametrize("template", [control.DoubleIntegratorLead(0.05, 25.0, 5.0), "lqg2"])
def test_tuned_controllers_respect_margins_and_beat_the_integrator(template):
    """HARMONI-like tilt disturbance (wind shake + ESO turbulence) on the hybrid ELT loop: the
    tuned DI+lead and LQG-AR2 meet GM ≥ 6 dB, PM ≥ 30° and do better than the tuned integrator
    (seed Table 1 ordering)."""
    import skycov
    from skycov import psd

    atm, tel = skycov.Atmosphere.eso_median(L0_m=50.0), skycov.Telescope.elt()
    f = np.geomspace(1e-3, FS / 2, 1500)
    s = psd.turbulence_tilt(atm, tel, f)[1] + psd.windshake_elt(f)[1]
    mir = control.EltM4M5()
    if template == "lqg2":
        template = control.LQG.ar2(f, s, FS, 1.0)
    integ = control.tune(control.Integrator(0.3), f, s, 1.0, FS, 2, mirrors=mir)
    t = control.tune(template, f, s, 1.0, FS, 2, mirrors=mir)
    m = t.loop.margins()
    assert t.loop.is_stable() and m.gain_db >= 6 - 1e-2 and m.phase_deg >= 30 - 1e-2
    assert t.total_var < integ.total_var


def test_infeasible_margins_are_a_clear_error():
    f, s = ar2_psd(1.9, -0.905, 1.0)
    with pytest.raises(ValueError, match="GM ≥ 80"):
        control.tune(control.Integrator(0.1), f, s, 1.0, FS, 2, min_gain_margin_db=80)


def test_offload_transient_shape():
    """Documented shape: raised-cosine ramp to the amplitude over rise_s from start_s, back to 0
    one period later."""
    from skycov import psd

    x = psd.offload_transient(duration_s=8.0, frame_rate_hz=100.0, amplitude_mas=400.0, rise_s=0.5,
                              period_s=4.0, start_s=1.0)
    assert x[:100].max() == 0.0
    assert x[125] == pytest.approx(200.0)          # half-way up the ramp
    assert x[200] == pytest.approx(400.0)
    assert x[525] == pytest.approx(200.0)          # coming back down one period later
    assert x[-1] == pytest.approx(0.0)
    with pytest.raises(ValueError, match="rise_s"):
        psd.offload_transient(1.0, 100.0, rise_s=10.0, period_s=5.0)


def test_double_stage_without_offload_is_an_integrator_on_m4():
    """Independent paths through the two-input sampled plant and the one-input one: with
    g5 → 0 the double stage is an integrator on M4 alone, i.e. the split loop with its low-pass
    at ~0 Hz (everything to M4): same open loop (1e-9) and same closed-loop poles (1e-6)."""
    mir = control.EltM4M5()
    ds = control.Loop(control.DoubleStage(0.4, 1e-12), FS, 2, mirrors=mir)
    m4 = control.Loop(control.Integrator(0.4), FS, 2, mirrors=control.EltM4M5(low_pass_hz=1e-12))
    f = np.array([0.3, 3.0, 30.0, 200.0])
    np.testing.assert_allclose(ds.open_loop(f), m4.open_loop(f), rtol=1e-9)
    pd = np.sort_complex(ds.closed_loop_poles()[np.abs(ds.closed_loop_poles()) > 1e-9])
    pm = np.sort_complex(m4.closed_loop_poles()[np.abs(m4.closed_loop_poles()) > 1e-9])
    for p in pm:
        assert np.min(np.abs(pd - p)) < 1e-6


def test_double_stage_time_domain_and_frequency_domain_agree():
    """Double stage on the ELT mirrors: AR2 disturbance residual (2¹⁷ frames) within 10 % of
    ∫|RTF|²PSD and noise (continuous correction at 8 instants per frame) within 3 % of the NPC
    (statistics ~1 %). The looser residual bound is
    physics, not statistics: the off-load samples M4's position once per frame, which aliases
    M4's ringing (resonance at 500 Hz = the frame rate); the exact sampled loop's rejection near
    its 8 Hz resonance is 5 % above the continuous formula's (docs/controllers.md)."""
    rng = np.random.default_rng(2)
    n = 2**17
    loop = control.Loop(control.DoubleStage.eso_like(), FS, 2, mirrors=control.EltM4M5())
    x = ar2_series(1.9, -0.905, 1.0, n, rng)
    f, s = ar2_psd(1.9, -0.905, 1.0)
    assert np.var(loop.simulate(x)[0][2000:]) == pytest.approx(loop.residual_variance(f, s), rel=0.10)
    r, _ = loop.simulate(np.zeros(n), rng.standard_normal(n), instants=8)
    assert np.mean(r[16000:] ** 2) == pytest.approx(loop.noise_propagation(), rel=0.03)


def test_double_stage_needs_mirrors_and_eso_like_margins():
    with pytest.raises(ValueError, match="mirrors"):
        control.Loop(control.DoubleStage(0.3, 0.05), FS, 2)
    m = control.Loop(control.DoubleStage.eso_like(), FS, 2, mirrors=control.EltM4M5()).margins()
    # seed Table 1: 16 dB @ 73 Hz, 44.5° @ 13.1 Hz (the preset is fitted to these)
    assert m.gain_db == pytest.approx(16, abs=1.0) and m.phase_deg == pytest.approx(44.5, abs=1.5)


def test_transient_double_stage_peaks_above_the_fast_controllers():
    """Seed §3.4.2: on the M1-3 off-load the ESO double stage, limited in bandwidth, peaks
    higher than the double integrator + lead and the LQG + AR2 (ordering, not digits: ours is
    2–2.4× with the documented transient shape)."""
    import skycov
    from skycov import psd

    atm, tel = skycov.Atmosphere.eso_median(L0_m=50.0), skycov.Telescope.elt()
    f = np.geomspace(1e-3, FS / 2, 1500)
    s = psd.turbulence_tilt(atm, tel, f)[1] + psd.windshake_elt(f)[1]
    mir = control.EltM4M5()
    x = psd.offload_transient(3.0, FS, 400.0, rise_s=0.5, start_s=0.5)
    peak = lambda lp: np.max(np.abs(lp.simulate(x)[0]))  # noqa: E731
    ds = peak(control.Loop(control.DoubleStage.eso_like(), FS, 2, mirrors=mir))
    lead = peak(control.tune(control.DoubleIntegratorLead(0.05, 25.0, 5.0), f, s, 1.0, FS, 2, mirrors=mir).loop)
    lqg = peak(control.tune(control.LQG.ar2(f, s, FS, 1.0), f, s, 1.0, FS, 2, mirrors=mir).loop)
    assert ds > 1.5 * lead and ds > 1.5 * lqg


@pytest.fixture(scope="module")
def harmoni_tilt():
    import skycov
    from skycov import psd

    atm, tel = skycov.Atmosphere.eso_median(L0_m=50.0), skycov.Telescope.elt()
    f = np.geomspace(1e-3, 500.0, 2000)
    return f, psd.turbulence_tilt(atm, tel, f)[1] + psd.windshake_elt(f)[1]


@pytest.mark.parametrize("kind", ["integrator", "lqg2"])
def test_controller_table_matches_direct_tuning(kind, harmoni_tilt):
    """Prepared tables (8 frame rates × 64 noise levels) against control.tune at noise values
    between the nodes: within 1 % of the direct optimum (measured ≤ 0.5 %, docs/performance.md);
    the look-up's (total, residual, npc) are consistent and its controller meets the margins."""
    f, s = harmoni_tilt
    rates = [100, 150, 200, 300, 400, 500, 700, 1000]
    mir = control.EltM4M5()
    tpl = control.Integrator(0.3) if kind == "integrator" else control.LQG.ar2(f, s, 500.0, 1.0)
    tab = control.ControllerTable(tpl, f, s, rates, noise_var_range=(1e-2, 1e2), n_noise=64, mirrors=mir)
    nodes = tab.noise_nodes
    assert nodes[0] == pytest.approx(1e-2) and nodes[-1] == pytest.approx(1e2) and len(nodes) == 64
    for ri in (2, 5, 7):
        fr = rates[ri]
        for k in (3, 30, 60):
            s2 = math.sqrt(nodes[k] * nodes[k + 1])
            tot, res, npc = tab.lookup(ri, s2)
            assert tot == pytest.approx(res + s2 * npc, rel=1e-12)
            t = tpl if kind == "integrator" else control.LQG.ar2(f, s, fr, s2)
            direct = control.tune(t, f, s, s2, fr, 2, mirrors=mir)
            assert tot == pytest.approx(direct.total_var, rel=1e-2)
            c = tab.controller(ri, s2)
            m = control.Loop(c, fr, 2, mirrors=mir).margins()
            assert m.gain_db >= 6 - 0.05 and m.phase_deg >= 30 - 0.05
    tot, res, npc = tab.lookup_many(np.array([0, 7]), np.array([0.5, 5.0]))
    assert np.all(np.isfinite(tot))


def test_controller_table_rejects_bad_input(harmoni_tilt):
    f, s = harmoni_tilt
    # multi-parameter controllers are tuned per node; one that cannot form a loop is refused
    with pytest.raises(ValueError, match="mirrors"):
        control.ControllerTable(control.DoubleStage(0.3, 0.05), f, s, [500.0], n_noise=4)
    tab = control.ControllerTable(control.Integrator(0.3), f, s, [500.0], n_noise=8)
    with pytest.raises(ValueError, match="rate index"):
        tab.lookup(3, 1.0)
    with pytest.raises(ValueError, match="noise_max"):
        control.ControllerTable(control.Integrator(0.3), f, s, [500.0], noise_var_range=(1.0, 0.5))


def test_latency_in_seconds():
    """latency_s = 2 ms at 500 Hz is delay_frames = 2 (1 frame of WFS + DAC hold, 1 of latency);
    a fractional latency is accepted by the hybrid loop."""
    a = control.Loop(control.Integrator(0.4), FS, latency_s=2e-3, mirrors=control.EltM4M5())
    b = control.Loop(control.Integrator(0.4), FS, 2, mirrors=control.EltM4M5())
    assert a.delay_frames == pytest.approx(2.0)
    assert a.noise_propagation() == pytest.approx(b.noise_propagation(), rel=1e-12)
    c = control.Loop(control.Integrator(0.4), FS, latency_s=1.3e-3, mirrors=control.EltM4M5())
    assert c.is_stable() and c.delay_frames == pytest.approx(1.65)
    with pytest.raises(ValueError, match="latency_s"):
        control.Loop(control.Integrator(0.4), FS, latency_s=-1.0)


# ---- cascaded handover (seed §3.5) ----

def _seed_cascade_open_loop(variant, gamma, c, c4, c5, f, fs=FS, d=2):
    """Seed §3.5's open loops, written here from the paper (with +γ for the telescope signal and
    the off-load's own hold and latency on the M4 → M5 product, as for the double stage):
    1: h_wfs hl {[γC4 + (1−γ)C(1−h_low)] M4 (1 + hl C5 M5) + γ C5 M5 + (1−γ) C h_low M5}
    2: h_wfs hl [γ + (1−γ)C] (C4 M4 + C5 M5 + hl C4 M4 C5 M5); 3: as 2 with z^-(d−1) on the mix."""
    mir = control.EltM4M5()
    t = 1 / fs
    s = 2j * np.pi * f
    z = np.exp(s * t)
    zoh = (1 - np.exp(-s * t)) / (s * t)
    hl = zoh * np.exp(-s * (d - 1) * t)
    w4, w5, wl = 2 * np.pi * mir.m4_hz, 2 * np.pi * mir.m5_hz, 2 * np.pi * mir.low_pass_hz
    m4 = w4**2 / (s**2 + 2 * mir.m4_damping * w4 * s + w4**2)
    m5 = w5 / (s + w5)
    low = 1 / (1 + s / wl)
    cz, c4z, c5z = c(z), c4(z), c5(z)
    if variant == 1:
        a = gamma * c4z + (1 - gamma) * cz * (1 - low)
        corr = a * m4 * (1 + hl * c5z * m5) + gamma * c5z * m5 + (1 - gamma) * cz * low * m5
    else:
        mix = (gamma + (1 - gamma) * cz) * (z ** -(d - 1) if variant == 3 else 1)
        corr = mix * (c4z * m4 + c5z * m5 + hl * c4z * m4 * c5z * m5)
    return zoh * hl * corr


@pytest.mark.parametrize("variant", [1, 2, 3])
def test_cascaded_open_loop_equals_the_seed_formulas(variant):
    """Each variant's open loop equals seed §3.5's expression evaluated here (1e-9: both are
    exact complex arithmetic on the same rational functions)."""
    g, g4, g5, gamma = 0.3, 0.25, 0.04, 0.4
    loop = control.Loop(control.CascadedHandover(variant, control.Integrator(g), gamma, g4, g5), FS, 2,
                        mirrors=control.EltM4M5())
    f = np.array([0.05, 0.7, 6.0, 31.0, 120.0, 240.0])
    integ = lambda k: (lambda z: k / (1 - 1 / z))  # noqa: E731
    want = _seed_cascade_open_loop(variant, gamma, integ(g), integ(g4), integ(g5), f)
    np.testing.assert_allclose(loop.open_loop(f), want, rtol=1e-9)


@pytest.mark.parametrize("cascade", [
    control.CascadedHandover(1, control.DoubleIntegratorLead(0.045, 147.0, 30.8), 0.5, 0.435, 0.043),
    control.CascadedHandover(1, control.Integrator(0.3), 0.5, 0.2, 0.03),
    control.CascadedHandover(2, control.Integrator(0.033), 0.5, 0.53, 0.062),
    control.CascadedHandover(3, control.Integrator(0.025), 0.5, 0.49, 0.062),
], ids=["1-lead", "1-integrator", "2", "3"])
def test_cascaded_time_domain_matches_frequency_domain(cascade):
    """The exact sampled MIMO loop (one controller realisation driving three or two held
    commands, M4's position sampled for the off-load) against the frequency formulas: AR2
    residual (2¹⁷ frames) within 5 % of ∫|RTF|²PSD, noise (continuous correction at 8 instants
    per frame) within 3 % of the NPC (statistics ~1 %)."""
    rng = np.random.default_rng(5)
    n = 2**17
    loop = control.Loop(cascade, FS, 2, mirrors=control.EltM4M5())
    assert loop.is_stable()
    x = ar2_series(1.9, -0.905, 1.0, n, rng)
    f, s = ar2_psd(1.9, -0.905, 1.0)
    assert np.var(loop.simulate(x)[0][2000:]) == pytest.approx(loop.residual_variance(f, s), rel=0.05)
    r, _ = loop.simulate(np.zeros(n), rng.standard_normal(n), instants=8)
    assert np.mean(r[16000:] ** 2) == pytest.approx(loop.noise_propagation(), rel=0.03)


def test_cascaded_limits_reduce_to_single_path_loops():
    """Independent paths through the sampled models. Variant 1 with γ = 0 and g5 → 0 is the
    instrument's controller alone on the split mirrors; variant 2 with γ = 0 and g5 → 0 is C·C4
    (a double integrator, i.e. the lead with a = 1) on M4 alone (low-pass at ~0 Hz): same open
    loop (1e-9) and every pole of the single-path loop is a pole of the cascade (1e-6), except the
    lead's own pole z = (α − 1)/(α + 1), α = 1/tan(πν0T), which a = 1 cancels by its zero."""
    mir = control.EltM4M5()
    pairs = [
        (control.CascadedHandover(1, control.Integrator(0.4), 0.0, 0.3, 1e-13),
         control.Loop(control.Integrator(0.4), FS, 2, mirrors=mir)),
        (control.CascadedHandover(2, control.Integrator(0.2), 0.0, 0.25, 1e-13),
         control.Loop(control.DoubleIntegratorLead(0.05, 20.0, 1.0), FS, 2,
                      mirrors=control.EltM4M5(low_pass_hz=1e-12))),
    ]
    f = np.array([0.3, 3.0, 30.0, 200.0])
    for cascade, single in pairs:
        lp = control.Loop(cascade, FS, 2, mirrors=mir)
        np.testing.assert_allclose(lp.open_loop(f), single.open_loop(f), rtol=1e-9)
        pc = lp.closed_loop_poles()
        al = 1 / math.tan(math.pi * 20.0 / FS)
        for p in single.closed_loop_poles():
            if abs(p) > 1e-9 and abs(p - (al - 1) / (al + 1)) > 1e-6:
                assert np.min(np.abs(pc - p)) < 1e-6, p


def test_cascaded_variant_1_has_a_neutral_mode_the_residual_cannot_see():
    """Variant 1: the instrument's low-pass path and C5 both integrate into M5 with nothing fixing
    their split — a pole at z = 1 invisible to the residual (neutral), the loop otherwise stable.
    Variants 2 and 3 have none. The split drifts under noise while the residual stays stationary."""
    mir = control.EltM4M5()
    v1 = control.Loop(control.CascadedHandover(1, control.Integrator(0.3), 0.5, 0.2, 0.03), FS, 2, mirrors=mir)
    v2 = control.Loop(control.CascadedHandover(2, control.Integrator(0.033), 0.5, 0.53, 0.062), FS, 2, mirrors=mir)
    assert v1.is_stable() and v1.neutral_modes() == 1
    assert np.min(np.abs(v1.closed_loop_poles() - 1.0)) < 1e-9
    assert v2.is_stable() and v2.neutral_modes() == 0
    # an ordinary unstable loop is not mistaken for a neutral one
    assert control.Loop(control.Integrator(1.5), FS, 2).neutral_modes() == 0


@pytest.mark.parametrize("variant, inst", [(1, control.DoubleIntegratorLead(0.05, 25.0, 5.0)),
                                           (2, control.Integrator(0.3)), (3, control.Integrator(0.3))])
def test_tuned_cascades_respect_margins(variant, inst, harmoni_tilt):
    """Joint tuning (the seed did not do it) of the instrument controller, g4 and g5 at γ = 1/2:
    the margins hold, and variant 3 (one more frame of latency) is no better than variant 2."""
    f, s = harmoni_tilt
    t = control.tune(control.CascadedHandover(variant, inst), f, s, 1.0, FS, 2, mirrors=control.EltM4M5())
    assert t.margins.gain_db >= 6.0 and t.margins.phase_deg >= 30.0
    assert isinstance(t.controller, control.CascadedHandover) and t.controller.gamma == 0.5
    assert t.loop.is_stable()
    if variant == 3:
        t2 = control.tune(control.CascadedHandover(2, inst), f, s, 1.0, FS, 2, mirrors=control.EltM4M5())
        assert t.total_var >= t2.total_var * 0.999


def test_cascaded_bad_input():
    mir = control.EltM4M5()
    with pytest.raises(ValueError, match="variant"):
        control.CascadedHandover(4, control.Integrator(0.3))
    with pytest.raises(ValueError, match="instrument"):
        control.CascadedHandover(1, control.DoubleStage())
    with pytest.raises(ValueError, match="gamma"):
        control.Loop(control.CascadedHandover(2, control.Integrator(0.3), gamma=1.5), FS, 2, mirrors=mir)
    with pytest.raises(ValueError, match="mirrors"):
        control.Loop(control.CascadedHandover(2, control.Integrator(0.3)), FS, 2)
    with pytest.raises(ValueError, match="delay_frames"):
        control.Loop(control.CascadedHandover(3, control.Integrator(0.3)), FS, 2.5, mirrors=mir)


def _brute_force_continuous_npc(g, fs, d, n_fine=64, frames=800):
    """Noise propagation of the continuous residual by brute force: the response of the hybrid
    loop (integrator u_k = u_{k−1} + g e_k, u_k held over frame k + d, the ELT split mirrors
    G = h_low M5 + (1 − h_low) M4 realised by scipy from their transfer functions, the sensor
    averaging the correction over each frame) to one noise sample, on a grid of T/n_fine,
    and (1/T) ∫ c(t)² dt by the trapezoid rule. Integer d only."""
    from scipy.signal import cont2discrete, tf2ss

    t = 1 / fs
    wl, w5, w4, xi = 2 * np.pi * 10, 2 * np.pi * 10, 2 * np.pi * 500, 0.35
    # G = wl w5 / ((s + wl)(s + w5)) + (s/(s + wl)) w4² / (s² + 2ξw4 s + w4²)
    low_m5 = (np.array([wl * w5]), np.polymul([1, wl], [1, w5]))
    hp_m4 = (np.array([w4 * w4, 0]), np.polymul([1, wl], [1, 2 * xi * w4, w4 * w4]))
    num = np.polyadd(np.polymul(low_m5[0], hp_m4[1]), np.polymul(hp_m4[0], low_m5[1]))
    den = np.polymul(low_m5[1], hp_m4[1])
    a, b, c, dd = tf2ss(num, den)
    nx = a.shape[0]
    # augment with ∫c dt (the sensor's frame integral), exact under the hold
    aa = np.zeros((nx + 1, nx + 1))
    aa[:nx, :nx] = a
    aa[nx, :nx] = c[0]
    ba = np.vstack([b, dd])
    ad, bd, *_ = cont2discrete((aa, ba, np.eye(nx + 1), np.zeros((nx + 1, 1))), t / n_fine, "zoh")
    cc = np.append(c[0], 0.0)
    x = np.zeros(nx + 1)
    u_hist = [0.0] * (int(d) + 1)  # u_{k-1}, ..., u_{k-d}
    u = 0.0
    energy = 0.0
    for k in range(frames):
        held = u_hist[int(d) - 1]  # u_{k−d}: d frames after its measurement window ended
        x[nx] = 0.0
        vals = [cc @ x]
        for _ in range(n_fine):
            x = ad @ x + bd[:, 0] * held
            vals.append(cc @ x)
        vals = np.array(vals)
        energy += np.sum((vals[1:] ** 2 + vals[:-1] ** 2) / 2) * t / n_fine
        e = (1.0 if k == 0 else 0.0) - x[nx] / t
        u = u + g * e
        u_hist = [u] + u_hist[:-1]
    return energy / t


@pytest.mark.parametrize("g, fs", [(0.49, 800.0), (0.92, 100.0)])
def test_noise_propagation_is_the_continuous_residual_by_brute_force(g, fs):
    """The hybrid loop's noise propagation is the time average of the continuous correction's
    variance (sampled-data Parseval: (σ²/T) ∫ g_c² dt, g_c the response to one noise sample).
    Truth: the impulse response simulated on a T/64 grid with scipy's realisation of the
    mirrors (trapezoid on a continuous, piecewise-smooth c(t): measured 1.5e-5 at 100 Hz, 1e-7 at T/128;
    800 frames: the response has decayed below 1e-12 of its peak). Tolerance 1e-4. Pinned: the
    end-to-end matrix's integrators, 0.5305 and 1.0008, against the seed's
    2T∫_0^{1/2T}|NTF|² of 0.517 and 0.773 (and the frame-averaged correction's 0.455 and 0.942)."""
    loop = control.Loop(control.Integrator(g), fs, 2, mirrors=control.EltM4M5())
    truth = _brute_force_continuous_npc(g, fs, 2)
    assert loop.noise_propagation() == pytest.approx(truth, rel=1e-4)
    assert loop.noise_propagation() == pytest.approx({0.49: 0.5305, 0.92: 1.0008}[g], abs=1e-4)
