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
from skycov import _core, control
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
    # The gain is the budget's per axis (the physical noise is the window response measured per
    # axis, and the disturbances differ per axis, so the optimal gains differ), hence the closed
    # form per axis. Tolerance 3 batch-means SE (20 s at the chosen rate: SE ≈ 1.7 % of the variance).
    # Measured (seed 5, the preset's 4 px window since 2026-12-22): x 0.001974 ± 0.000035 vs NPC
    # σ²_n 0.002007 (−0.9 SE), y 0.001955 ± 0.000032 vs 0.001983 (−0.9 SE); the budget's terms
    # 0.002002 / 0.002002 mas² (6 px: x 0.01350 vs 0.01372, y 0.01800 vs 0.01826).
    r = simulate_asterism(discrete, BRIGHT, duration_s=20.0, seed=5, terms=("noise",), total=False)
    m = r.terms["noise"]
    gains = {}
    for ax, ms, se, s2 in (("x", m.x, m.se_x, r.estimate_noise[0]), ("y", m.y, m.se_y, r.estimate_noise[1])):
        g = gains[ax] = r.budget.controller[ax].gain
        npc = g * (1 + g) / ((1 - g) * (2 + g))
        assert se < 0.03 * ms
        assert abs(ms - npc * s2) < 3 * se, (ax, ms, se, npc * s2)
        # the budget's noise term is the same closed form on its own σ²_n: within 2 σ of the run
        b = r.budget_x["noise"] if ax == "x" else r.budget_y["noise"]
        assert abs(ms - b) < 2 * se + 0.02 * b, (ax, ms, se, b)
    # Regression pins of the budget's design: 800 Hz; g_y = g_x = 0.5 (NPC 0.6), the largest gain
    # of the integrator's grid. With the former 6 px window x's optimum was 0.431 (NPC 0.446): x
    # has far less wind shake than y, and the 6 px physical noise (σ²_n ≈ 0.031 mas² per frame)
    # pulled it below the bound; the preset's 4 px window (2026-12-22) measures σ²_n ≈ 0.0033 mas²
    # per frame (above: 9× less, the 20 mas window's smaller speckle floor and 16 pixels of read
    # noise), so both axes sit at the bound again, as with noise_model = "analytic".
    assert r.frame_rate_hz == 800.0
    assert gains["y"] == pytest.approx(0.5, abs=1e-4)
    assert gains["x"] == pytest.approx(0.5, abs=1e-4)  # LO window 6 → 4 px (2026-12-22): was 0.431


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


# --- the loop closed on simulated images (sensor="pixel", core end_to_end::pixel_sensor) ---


def _pixel_curve(system):
    """The physical-optics noise curve at the flux the loop's sensor receives from the bright star
    on axis at 800 Hz (the star's e⁻/s over the pupil / rate, 1×1), the background at that rate
    and the loop's cropped PSD: skycov.noise_curves (core physical_wfs::noise_curve: its own
    screens, seed and frames, tilt 0). Variances in mas²."""
    from skycov import noise_curves
    from skycov.simulate import PIXEL_PSD_N

    rate = 800.0
    flux = float(system.star_flux({"H": np.array([12.0])})[0])
    psd, dk = noise_curves.residual_psd(system, 0.0, crop_n=PIXEL_PSD_N)
    c = noise_curves.simulate_size(system, psd, dk, photons=[flux / rate], frames=3000, seed=11, frame_rate_hz=rate)
    k = RAD_TO_MAS**2  # the curve is in rad², the runs in mas²
    return {"var": (c["var_x"][0] * k, c["var_y"][0] * k), "var_se": (c["var_se_x"][0] * k, c["var_se_y"][0] * k),
            "floor": (c["floor_var"][0] * k, c["floor_var"][1] * k)}


@pytest.fixture(scope="module")
def pixel_curve(discrete):
    """:func:`_pixel_curve` of the discrete loop (the preset's 4 px window)."""
    return _pixel_curve(discrete)


@pytest.fixture(scope="module")
def discrete_6px(discrete):
    """The discrete loop with the former 6 px (30 mas) LO window: a spot table of its own (the
    window response reads the window; the field's PSDs in it are 0.8 of its 9 CPU-s), the science
    table shared with ``discrete`` (skycov.system.table_cache), and its noise curve."""
    s = discrete.with_(lowfs=dataclasses.replace(discrete.lowfs, window_px=6))
    return s, _pixel_curve(s)


def _integrator_response(g: float, n: int = 400) -> np.ndarray:
    """Impulse response noise → correction of the discrete integrator with a 2-frame delay:
    c_k = c_{k−1} + g (n_{k−2} − c_{k−2})."""
    t = np.zeros(n)
    for k in range(2, n):
        t[k] = t[k - 1] - g * t[k - 2] + (g if k == 2 else 0.0)
    return t


def test_pixel_noise_only_run_is_the_noise_curve_times_the_integrator_closed_form(discrete, pixel_curve):
    # Independent truth: the physical-optics slope-error variance σ²_po of the noise curve
    # (fixture pixel_curve); through the one-star reconstructor (R = the common-mode gain G) the
    # tilt estimate's noise is G_aa² σ²_a + G_ab² σ²_b, and the discrete integrator of gain g with
    # a 2-frame delay passes white noise to the residual by g(1+g)/((1−g)(2+g)) (Parseval, as
    # above). Noise only: the sensor's screens are drawn afresh every frame (white speckle).
    # Tolerance 2 SE, the MC's batch-means SE and the curve's variance SE in quadrature (4 s at
    # 800 Hz and 3000 curve frames: ≈ 3 % each).
    # The integrator's gain is the budget's per axis (they differ with the physical noise model).
    r = simulate_asterism(discrete, BRIGHT, duration_s=4.0, seed=5, terms=("noise",), total=False, sensor="pixel")
    (gxx, gxy), (gyx, gyy) = r.common_gain
    var, var_se = pixel_curve["var"], pixel_curve["var_se"]
    m = r.terms["noise"]
    npcs = []
    for ax, ms, se, ga, gb, a, b in (("x", m.x, m.se_x, gxx, gxy, 0, 1), ("y", m.y, m.se_y, gyy, gyx, 1, 0)):
        g = r.budget.controller[ax].gain
        npc = g * (1 + g) / ((1 - g) * (2 + g))
        assert np.sum(_integrator_response(g) ** 2) == pytest.approx(npc, rel=1e-9)  # the recurrence is the loop
        expect = npc * (ga**2 * var[a] + gb**2 * var[b])
        tol = 2 * np.hypot(se, npc * np.hypot(ga**2 * var_se[a], gb**2 * var_se[b]))
        assert abs(ms - expect) < tol, (ax, ms, se, expect, tol)
        npcs.append(npc)
    # measured (seed 5; 2026-12-22, each star on its own generator since the pixel sensor images the
    # stars in parallel): MC 0.001910 ± 0.000061 / 0.001898 ± 0.000079 mas² (x / y) against the
    # curve × NPC 0.001924 ± 0.000049 / 0.001941 ± 0.000053 (−0.2 / −0.5 SE), G = 1.0000, gains
    # 0.5 / 0.5; the budget's (physical, the default) noise terms 0.001971 / 0.002029 mas² are
    # within 3 % / 7 % of the images' (with the former 6 px window and noise_model = "analytic" the
    # budget was 5.1–5.5× below them,
    # docs/validation.md, "The loop closed on simulated images"). Pinned: 800 Hz.
    assert r.frame_rate_hz == 800.0
    print(f"pixel noise-only: MC x {m.x:.4g} ± {m.se_x:.2g}, y {m.y:.4g} ± {m.se_y:.2g}; curve × NPC "
          f"{npcs[0] * var[0]:.4g} ± {npcs[0] * var_se[0]:.2g}, {npcs[1] * var[1]:.4g} ± {npcs[1] * var_se[1]:.2g}; "
          f"G {gxx:.4f} {gyy:.4f}; budget {r.budget_x['noise']:.4g} {r.budget_y['noise']:.4g}")


@pytest.mark.parametrize("window_px", [4, 6])
def test_pixel_speckle_ar1_lies_between_white_and_linear_ar1(window_px, request):
    # Independent bracket for the AR(1) screens (speckle_correlation_s = τ, ρ = e^{−1/(rate τ)}):
    # the error splits into the noise-free image's speckle (the curve's floor σ²_s, correlated)
    # and the photon/detector part σ²_po − σ²_s (white, fresh every frame). Through the loop's
    # impulse response t (the recurrence above) white noise gives Σ t² = NPC; a linear functional
    # of AR(1) screens has correlation ρ^|i−j| and gives F(ρ) = Σ t_i t_j ρ^|i−j|; the centroid is
    # not linear in the phase (0.7 rad rms at H), whose higher-order terms decorrelate faster, so
    # the speckle passes between NPC and F(ρ): the run must lie in
    # [NPC σ²_po, NPC (σ²_po − σ²_s) + F(ρ) σ²_s] ± 2 SE (τ = 50 ms at 800 Hz: ρ = 0.9753, with
    # the budget's gain per axis), and — where the bracket resolves it — its mean over the axes
    # above the white case's by > 2 SE: the correlation is seen.
    # The preset's 4 px (20 mas) window admits little speckle on axis (σ²_s ≈ 6 % of σ²_po), so
    # its bracket is 1.2–2 SE wide in 4 s and the correlation cannot be resolved there: at 4 px
    # the bracket alone is asserted. Measured (seed 5, the per-star generators of 2026-12-22):
    # x 0.002009 ± 0.000065 in [0.001924, 0.002049], y 0.001936 ± 0.000068 in [0.001941, 0.002042]
    # mas² (was 0.001965 ± 0.000063 and 0.001844 ± 0.000081 on the loop's generator). The 6 px (30 mas)
    # window lets in the speckle halo (floor 3.4 against 1.2 mas per frame at 30″,
    # tests/test_sensitivity.py), which makes the bracket several SE wide: there the correlation
    # is asserted, and the bracket's width > 4 SE with it (what makes it resolvable). Measured
    # (seed 5, 6 px, the per-star generators of 2026-12-22): x 0.03008 ± 0.0039 in [0.01378,
    # 0.02619] (g 0.431: NPC 0.446, F 1.003; 1.0 SE above the linear bound), y 0.02787 ± 0.0029
    # in [0.01733, 0.02606] mas² (g 0.5: NPC 0.6, F 1.019); the axes' mean 5.6 SE above white,
    # the bracket 4.4 SE wide (4 px: 0.85 and 2.4 SE). On the loop's generator before: x 0.02405 ±
    # 0.0021, y 0.02384 ± 0.0023, 5.5 SE above white, 6.9 SE wide (this run's batch SEs are larger).
    discrete = request.getfixturevalue("discrete")
    if window_px == 4:
        system, curve = discrete, request.getfixturevalue("pixel_curve")
    else:
        system, curve = request.getfixturevalue("discrete_6px")
    assert system.lowfs.window_px == window_px
    tau = 0.05
    r = simulate_asterism(system, BRIGHT, duration_s=4.0, seed=5, terms=("noise",), total=False, sensor="pixel",
                          speckle_correlation_s=tau)
    assert r.frame_rate_hz == 800.0  # the curve's rate
    rho = np.exp(-1.0 / (r.frame_rate_hz * tau))
    m = r.terms["noise"]
    white, width = [], []
    for ms, se, a in ((m.x, m.se_x, 0), (m.y, m.se_y, 1)):
        t = _integrator_response(r.budget.controller["xy"[a]].gain)  # the budget's gain per axis
        lag = np.abs(np.subtract.outer(np.arange(t.size), np.arange(t.size)))
        f_rho = float(t @ (rho**lag) @ t)
        npc = float(np.sum(t**2))
        v, s2 = curve["var"][a], curve["floor"][a]
        lo, hi = npc * v, npc * (v - s2) + f_rho * s2
        print(f"AR(1) speckle {window_px} px axis {a}: MC {ms:.4g} ± {se:.2g}, white {lo:.4g}, linear AR(1) "
              f"{hi:.4g} (F {f_rho:.3f}, NPC {npc:.3f})")
        assert lo - 2 * se < ms < hi + 2 * se, (ms, se, lo, hi)
        white.append(lo)
        width.append(hi - lo)
    se_mean = 0.5 * np.hypot(m.se_x, m.se_y)
    print(f"AR(1) speckle {window_px} px: mean above white {0.5 * (m.x + m.y - sum(white)) / se_mean:.2f} SE, "
          f"bracket {0.5 * sum(width) / se_mean:.2f} SE wide")
    if window_px == 6:
        assert 0.5 * sum(width) > 4 * se_mean  # resolvable
        assert 0.5 * (m.x + m.y - sum(white)) > 2 * se_mean  # the correlation is seen


def test_pixel_sensor_refusals_name_the_field():
    s = skycov.System.harmoni_ltao()
    with pytest.raises(ValueError, match="invalid sensor = 'camera'"):
        simulate_asterism(s, BRIGHT, duration_s=1.0, terms=(), sensor="camera")
    ltao = s.with_(spot=dataclasses.replace(s.spot, model="ltao"))
    with pytest.raises(ValueError, match="invalid spot.model = 'ltao' for sensor = 'pixel'"):
        simulate_asterism(ltao, BRIGHT, duration_s=1.0, terms=(), sensor="pixel")
    two = s.with_(lowfs=dataclasses.replace(s.lowfs, n_subapertures=2))
    with pytest.raises(ValueError, match="invalid lowfs.n_subapertures = 2 for sensor = 'pixel'"):
        simulate_asterism(two, BRIGHT, duration_s=1.0, terms=(), sensor="pixel")
    with pytest.raises(ValueError, match="invalid speckle_correlation_s = -1"):
        simulate_asterism(s, BRIGHT, duration_s=1.0, terms=(), sensor="pixel", speckle_correlation_s=-1.0)


def test_instants_per_frame_converge_where_the_shake_is_rejected_deeply():
    # The science residual's mean square mixes the instants' quadrature of ⟨φ²⟩ − 2⟨φc⟩ with the
    # exact (1/T)∫c² (core end_to_end::loop_sim): where the loop rejects the 173 mas wind shake
    # on y down to ~0.015 mas² (the preset's LQG-AR2 at 800 Hz, a bright star on axis), too few
    # instants bias the residual high. Independent truth: the same run (same screens, same
    # draws) with twice the instants — the quadrature's error halves at least, so auto and 2×auto
    # agreeing bounds the default's bias; and the budget's ∫ rejection2 · S (the PSD quadrature)
    # within 2 batch-means SE. Measured (wind shake alone, 10 s, seed 2): y 0.016249 ± 0.0021 at
    # the default 16 instants, 0.016233 at 32 (1e-3), 0.02054 at the former 4 (+26 %, seed 3:
    # +32 %); the budget 0.014668 (+0.75 SE). Tolerances: 0.5 % between 16 and 32 (measured 0.1 %),
    # > 15 % for the former default's bias (measured 26 %).
    s = skycov.System.harmoni_ltao()
    runs = {ns: simulate_asterism(s, BRIGHT, duration_s=10.0, seed=2, sub_steps=ns, terms=("windshake",), total=False)
            for ns in (None, 4, 32)}
    auto = runs[None]
    assert auto.frame_rate_hz == 800.0 and auto.sub_steps == 16
    y = {ns: r.terms["windshake"].y for ns, r in runs.items()}
    assert abs(y[None] / y[32] - 1.0) < 5e-3, y
    assert y[4] > 1.15 * y[None], y
    m = auto.terms["windshake"]
    assert abs(m.y - auto.budget_y["windshake"]) < 2 * m.se_y, (m.y, m.se_y, auto.budget_y["windshake"])


def test_wind_shake_through_the_loop_matches_the_budget_with_the_common_mode_prior():
    # Issue #12 item 4: the telescope's wind shake is common to every star and the science; the
    # MMSE prior holds it (budget/common_mode.rs), so the reconstructor passes it with G ≈ 1 and
    # the budget books what still leaks, ∫|1 − G H|² S. Case: the preset (LQG-AR2, M4/M5), two
    # bright stars 30″ / 45″ off axis, x axis (its shake is far below the loop's bandwidth). With
    # a prior without the shake the MC measured 0.161 ± 0.020 mas² against a budget of 0.0439
    # (docs/validation.md, 20 s, seed 1: G_xx = 0.998, G_xy = −2e-3 left the shake unseen).
    # Wind shake only, 10 s, seed 3: the MC within 3 SE of the budget's term. Measured with the
    # physical noise and the 4 px window (the defaults) at 16 instants per frame: 0.08849 ±
    # 0.0081 vs 0.09148 mas² (−0.4 SE; x is not a deep rejection: 0.0885 at the former 4). With
    # the 6 px window 0.231 ± 0.031 vs 0.286; the leak is several times the analytic noise
    # model's (0.0427 ± 0.0039 vs 0.0451) because the larger centroid noise lowers the LQG's
    # bandwidth, so more shake passes 1 − H.
    # G against I at the MC's resolution: the part of the shake the reconstructor's G leaves unseen
    # reaches axis a as Σ_b (δ_ab − G_ab)² σ²_b (σ²_b the open-loop shake of axis b, measured in the
    # run; the shake is far below the bandwidth, so it passes the loop as is); it must stay below
    # the MC's SE on that axis, so that the MC test above checks the budget's booking, not a G it
    # cannot see. Measured: G_xx = 0.99499 (the larger noise pulls the MMSE's weight on the weak
    # x shake, σ²_x = 58 mas², from 1.001 with the analytic noise), G_yx = −6.3e-4, G_yy =
    # 0.99997 (σ²_y = 6.7e4 mas²); unseen 0.0015 / 1.0e-4 mas² against SEs 0.031 / 0.34.
    s = skycov.System.harmoni_ltao()
    stars = [(30.0, 0.0, {"H": 12.0}), (-20.0, 40.0, {"H": 13.0})]
    r = simulate_asterism(s, stars, duration_s=10.0, seed=3, terms=("windshake",), total=False)
    m = r.terms["windshake"]
    budget = r.budget_x["windshake"]
    assert abs(m.x - budget) < 3 * m.se_x, (m.x, m.se_x, budget)
    g = np.asarray(r.common_gain)
    ol = np.asarray(r.open_loop)  # the windshake-only run's open-loop science tilt (mas², x, y)
    unseen = ((np.eye(2) - g) ** 2) @ ol
    assert unseen[0] < m.se_x and unseen[1] < m.se_y, (g, ol, unseen, m.se_x, m.se_y)


def _mix64(z: int) -> int:
    """SplitMix64's finaliser (Steele, Lea & Flood 2014), the Monte Carlo's key derivation."""
    m = (1 << 64) - 1
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & m
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & m
    return z ^ (z >> 31)


def test_the_shake_term_is_its_own_realisation_through_the_loop():
    # The LQG-AR2 wind-shake lean of docs/validation.md's ten-seed rows, separated: a linear loop
    # driven by the Monte Carlo's random-phase series (lines k·Δf, Δf = 2·rate·sub_steps / N)
    # leaves the mean square Σ_k P_k R(k·Δf), P_k the series' own periodogram on its lines and R
    # the loop's continuous-residual rejection (Loop.rejection2) — exact for the realisation up
    # to the 10 s window of the series' 10.24 s period. Independent truth: the series rebuilt
    # here from its key (end_to_end::loop_sim::shake_series) and its FFT. Case: the preset,
    # one bright star on axis, wind shake only, seed 2, 10 s, 16 instants per frame: measured
    # x +0.2 %, y +0.4 % (seeds 1, 3: ≤ 1.0 %); tolerance 3 %. With the former default 4 instants the
    # y term is +27 % (seeds 1–3: +8, +27, +33 %, x ≤ 0.6 %): the instants' midpoint rule under-
    # samples M4's ringing in φ − c on y, whose open-loop shake is 6·10⁴ mas² (the residual is
    # 5e-7 of it), not the realisation and not the line set (docs/validation.md).
    s = skycov.System.harmoni_ltao()
    rate_s = 16
    r = simulate_asterism(s, [(0.0, 0.0, {"H": 12.0})], duration_s=10.0, seed=2, terms=("windshake",),
                          total=False, sub_steps=rate_s)
    m = r.terms["windshake"]
    prep = s.prepared()
    rate = r.frame_rate_hz
    ri = int(np.argmin(np.abs(prep.frame_rates_hz - rate)))
    n_noise = len(prep.core.tables[0].noise_nodes)
    f = prep.f_hz
    npow = 1 << (2 * (round(10.0 * rate) + round(0.2 * rate)) * rate_s - 1).bit_length()
    df = 2.0 * rate * rate_s / npow
    lines = df * np.arange(1, int(f[-1] / df) + 1)
    for a, (ax, got) in enumerate((("x", m.x), ("y", m.y))):
        shake = np.ascontiguousarray(prep.disturbance[ax][1])
        budget = (r.budget_x if ax == "x" else r.budget_y)["windshake"]
        # the node the budget chose: the one whose trapezoid ∫ S R df is the budget's term
        loops = [control.Loop(control._from_core(c), rate, s.lowfs.delay_frames, s.loop.mirror_model())
                 for j in range(n_noise) if (c := prep.core.node_controller(a, ri * n_noise + j)) is not None]
        lp = min(loops, key=lambda lp: abs(np.trapezoid(shake * lp.rejection2(f), f) / budget - 1))
        key = _mix64(2 ^ _mix64(0x5EED0000 + a * 4 + 1))
        x = _core.psd_timeseries(np.ascontiguousarray(f), shake, 2.0 * rate * rate_s, npow, key, False)
        pk = 2.0 * np.abs(np.fft.rfft(x)[1:lines.size + 1]) ** 2 / npow**2
        want = float(np.sum(pk * lp.rejection2(lines)))
        print(f"{ax}: Monte Carlo {got:.5g}, its realisation {want:.5g} ({got / want - 1:+.2%})")
        assert got == pytest.approx(want, rel=0.03), (ax, got, want)
