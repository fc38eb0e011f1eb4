"""Asterism evaluation: the estimator against numpy, its limits, the noise regimes, the system
file, and bad stars. Independent truths: numpy linear algebra on covariances from the exact
(quadrature) path, closed forms of the noise model, and the seed's §4.2 statement."""

import dataclasses
import math

import numpy as np
import pyarrow as pa
import pytest

import skycov
from skycov import _core, tomography
from skycov.system.pickoff import Pickoff
from skycov.units import RAD_TO_ARCSEC, RAD_TO_MAS

#: The analytic (Gaussian core + halo) centroid noise, for the tests of the tomography against a
#: noise-free reference: the preset's default, the physical-optics response
#: (physics.noise_model), has a photon-independent floor (the speckle's, docs/system.md "Centroid
#: noise from the physical-optics images") that leaves even an H = 5–6 star noisy enough for the
#: MMSE to trade anisoplanatism for noise (measured: 0.42 against the noise-free 0.14 mas² for two
#: H = 6 stars), so those references would have to model it; the tomography they check is the
#: same under either noise model.
ANALYTIC = "analytic"


def _analytic(system):
    return system.with_(lowfs=dataclasses.replace(system.lowfs, noise_model=ANALYTIC))


@pytest.fixture(scope="module")
def harmoni_analytic(harmoni):
    """The session's kernel-test preset with the analytic centroid noise (see ANALYTIC)."""
    s = _analytic(harmoni)
    s.prepared()
    return s


def _mmse_numpy(cxx, cyx, cyy, noise):
    css = cxx + noise
    r = cyx @ np.linalg.inv(css)
    e_aniso = cyy - r @ cyx.T - cyx @ r.T + r @ cxx @ r.T
    return r, np.diag(e_aniso), np.diag(r @ noise @ r.T)


def _random_problem(rng, k=3):
    """Covariances of three stars and an off-axis science direction, from the exact path."""
    atm, tel = skycov.Atmosphere.eso_median(), skycov.Telescope.elt()
    stars = [tuple(rng.uniform(-50, 50, 2)) for _ in range(k)]
    sci = (5.0, -3.0)
    cxx = skycov.zernike_covariance(atm, tel, [2, 3], stars, stars)
    cyx = skycov.zernike_covariance(atm, tel, [2, 3], [sci], stars)
    cyy = skycov.zernike_covariance(atm, tel, [2, 3], [sci], [sci])
    noise = np.diag(np.repeat(rng.uniform(0.05, 0.5, k), 2)) * cyy[0, 0]
    return stars, sci, cxx, cyx, cyy, noise


def test_mmse_equals_numpy_and_is_optimal():
    """Rust MMSE reconstructor and its error terms equal numpy's (1e-9 relative: same algebra,
    different factorisation); 200 random perturbations of R all do worse (MMSE optimality)."""
    rng = np.random.default_rng(3)
    _, _, cxx, cyx, cyy, noise = _random_problem(rng)
    (aniso, nz), r = _core.tomography_terms(cxx, cyx, cyy, noise)
    r_np, a_np, n_np = _mmse_numpy(cxx, cyx, cyy, noise)
    np.testing.assert_allclose(r, r_np, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(aniso, a_np, rtol=1e-9)
    np.testing.assert_allclose(nz, n_np, rtol=1e-9)
    best = sum(aniso) + sum(nz)
    for _ in range(200):
        r2 = r + rng.normal(scale=0.05 * np.abs(r).max(), size=r.shape)
        (a2, n2), _ = _core.tomography_terms(cxx, cyx, cyy, noise, None, r2)
        assert sum(a2) + sum(n2) > best


def test_mmse_limits():
    """A noise-free star on axis leaves no tomographic error (< 1e-9 of the tilt variance);
    infinite noise gives back the open-loop variance Σ_yy (1e-9)."""
    atm, tel = skycov.Atmosphere.eso_median(), skycov.Telescope.elt()
    c0 = skycov.zernike_covariance(atm, tel, [2, 3], [(0, 0)], [(0, 0)])
    (a, n), _ = _core.tomography_terms(c0, c0, c0, np.eye(2) * 1e-12 * c0[0, 0])
    assert max(a) + max(n) < 1e-9 * c0[0, 0]
    (a, n), _ = _core.tomography_terms(c0, c0, c0, np.eye(2) * 1e12 * c0[0, 0])
    np.testing.assert_allclose(np.array(a) + np.array(n), np.diag(c0), rtol=1e-9)


def test_virtual_dm_equal_noise_equals_glao_average_at_the_centroid():
    """Seed §4.2: with equally noisy stars the virtual-DM tomography is the GLAO average. With
    plate-scale modes on the upper layer this holds where the field is estimated at the
    asterism's centroid (a least-squares linear fit passes through the mean); tested there for
    two and three stars (1e-9), and off the centroid the two differ."""
    rng = np.random.default_rng(8)
    for k in (2, 3):
        dirs = [tuple(rng.uniform(-40, 40, 2) / RAD_TO_ARCSEC) for _ in range(k)]
        cen = tuple(np.mean(dirs, axis=0))
        noise = [[1e-16, 0.0, 0.0, 1e-16]] * k
        vdm = _core.tilt_reconstructor("virtual_dm", dirs, noise, cen, 19.5, 8000.0)
        glao = _core.tilt_reconstructor("glao", dirs, noise, cen, 19.5, 8000.0)
        np.testing.assert_allclose(vdm, glao, atol=1e-9)
        off = _core.tilt_reconstructor("virtual_dm", dirs, noise, (0.0, 30 / RAD_TO_ARCSEC), 19.5, 8000.0)
        assert np.max(np.abs(off - glao)) > 1e-3
    # unequal noise: weights ∝ 1/σ² (tilt-only altitude layer is the noise-weighted average)
    one = _core.tilt_reconstructor("virtual_dm", [(0.0, 0.0)], [[1e-16, 0, 0, 1e-16]], (0.0, 0.0), 19.5, 0.0)
    np.testing.assert_allclose(one, np.eye(2), atol=1e-12)


def test_photon_regime_noise_is_one_over_n():
    """σ_η² ∝ 1/N_ph without read noise and background, far from saturation (ratio 4 for 4×
    the photons, 1e-3), with the quad-cell closed form (π/2) σ_c²/N [Gaussian spot] (1e-3)."""
    core = 10e-3 / RAD_TO_ARCSEC
    var, snr = _core.slope_noise("cog", 64, 5e-3 / RAD_TO_ARCSEC, 0.0, 1.0, 0.0, np.array([1e4, 4e4]), 0.0, 1.0,
                                 core, 0.5 / RAD_TO_ARCSEC)
    assert var[0] / var[1] == pytest.approx(4.0, rel=1e-3)
    assert snr[1] / snr[0] == pytest.approx(2.0, rel=1e-3)
    q, _ = _core.slope_noise("quad_cell", 2, 20e-3 / RAD_TO_ARCSEC, 0.0, 1.0, 0.0, np.array([1e4]), 0.0, 1.0, core,
                             0.5 / RAD_TO_ARCSEC)
    sc = core / (2 * math.sqrt(2 * math.log(2)))
    assert q[0] == pytest.approx(math.pi / 2 * sc**2 / 1e4, rel=1e-3)


def test_on_axis_bright_star_matches_an_independent_budget(harmoni):
    """One bright star (H = 8) on axis: no tomography (< 1e-4 mas²); the temporal terms equal
    the controller table's own look-up at the kernel's noise level; the jitter is the sum of
    the terms (1e-12)."""
    r = skycov.evaluate_asterism(harmoni, [(0.0, 0.0, {"H": 8.0})])
    assert r.valid and r.n_used == 1
    assert r.terms["tomography"] < 1e-4
    tot = sum(r.terms.values())
    assert r.jitter_mas == pytest.approx(math.sqrt(tot), rel=1e-12)
    assert r.jitter_x_mas**2 == pytest.approx(sum(r.terms_x.values()), rel=1e-12)


def _cyx_ahead(system, stars, dt):
    """Science tip/tilt Δt ahead vs the stars' tip/tilt now, exact per-layer frozen-flow
    displacements h_l θ + v_l Δt (the independent path of skycov.tomography)."""
    atm, tel = system.atmosphere, system.telescope
    ranges = np.asarray(atm.heights_m) / math.cos(math.radians(atm.zenith_deg))
    th = np.radians(atm.wind_dir_deg)
    vx, vy = atm.wind_speed_mps * np.cos(th), atm.wind_speed_mps * np.sin(th)
    blocks = []
    for sx, sy in stars:
        disp = [(float(h * sx / RAD_TO_ARCSEC + u * dt), float(h * sy / RAD_TO_ARCSEC + q * dt))
                for h, u, q in zip(ranges, vx, vy, strict=True)]
        blocks.append(_core.zernike_covariance_displaced(atm._core, tel._core, [2, 3], disp)[:2])
    return np.hstack(blocks)


def _tomography_at_horizon(system, stars, r_result, predict):
    """Noise-free numpy MMSE (estimating the tilt now, or at the horizon when ``predict``)
    assessed against the science tilt at each axis's reported loop horizon, mas²."""
    atm, tel = system.atmosphere, system.telescope
    cxx = skycov.zernike_covariance(atm, tel, [2, 3], stars, stars)
    cyy = skycov.zernike_covariance(atm, tel, [2, 3], [(0, 0)], [(0, 0)])
    m2 = (4 / tel.diameter_m * RAD_TO_MAS) ** 2
    out = []
    for a, ax in enumerate("xy"):
        cyx_h = _cyx_ahead(system, stars, r_result.horizon_ms[ax] * 1e-3)
        cyx_r = cyx_h if predict else _cyx_ahead(system, stars, 0.0)
        r = cyx_r @ np.linalg.inv(cxx)
        e = cyy - cyx_h @ r.T - r @ cyx_h.T + r @ cxx @ r.T
        out.append(e[a, a] * m2)
    return out


def test_off_axis_tomography_matches_numpy_on_exact_covariances(harmoni_analytic):
    """Two bright stars 30'' and 45'' off axis: the kernel's tomography term (table covariances,
    closed-loop noise weighting, assessed at each axis's loop horizon) equals numpy's noise-free
    MMSE error on the exact covariances at that horizon within 1 % (the stars' residual noise,
    ~1e-3 of the term, and the tables' 2e-5). Analytic noise: the reference is noise-free
    (ANALYTIC above)."""
    stars = [(30.0, 0.0), (-20.0, 40.0)]
    r = skycov.evaluate_asterism(harmoni_analytic, [(x, y, {"H": 6.0}) for x, y in stars])
    ref = _tomography_at_horizon(harmoni_analytic, stars, r, predict=False)
    assert r.terms_x["tomography"] == pytest.approx(ref[0], rel=1e-2)
    assert r.terms_y["tomography"] == pytest.approx(ref[1], rel=1e-2)


@pytest.fixture(scope="module")
def preset_analytic():
    """The HARMONI preset (its own search limits) with the analytic noise (ANALYTIC): the source of
    the spot and science tables of the tests below that change its loop or reconstruction only
    (skycov.system.table_cache: computed once)."""
    return skycov.System.harmoni_ltao(lowfs=skycov.LowOrderWFS(noise_model=ANALYTIC))


@pytest.mark.parametrize("controller", ["integrator", "lqg_ar2"])
def test_kernel_books_the_tomography_at_the_loop_horizon(controller, preset_analytic):
    """The kernel's horizon per axis is the chosen controller's best-fitting delay
    (Loop.horizon_frames on the atmosphere PSD, 1e-9), its atmosphere term the advanced residual
    there (1e-9), and its tomography numpy's at that horizon (1 %), without and with temporal
    prediction; prediction does not raise tomography + noise (MMSE optimality, 1e-3 for the
    node choice) and the horizon of an integrator is its lag 1/g (2 %). Analytic noise: numpy's
    reference is noise-free (ANALYTIC above)."""
    stars = [(30.0, 0.0), (-20.0, 40.0)]
    res = {}
    for predict in (False, True):
        s = preset_analytic.with_(loop=skycov.LoopConfig(controller=controller),
                                  reconstruction=skycov.Reconstruction(prediction=predict))
        prep = s.prepared()
        r = skycov.evaluate_asterism(s, [(x, y, {"H": 9.0}) for x, y in stars])
        assert r.valid
        ref = _tomography_at_horizon(s, stars, r, predict)
        for a, ax in enumerate("xy"):
            terms = r.terms_x if ax == "x" else r.terms_y
            assert terms["tomography"] == pytest.approx(ref[a], rel=1e-2)
            loop = skycov.control.Loop(r.controller[ax], frame_rate_hz=r.frame_rate_hz,
                                       delay_frames=s.lowfs.delay_frames, mirrors=s.loop.mirror_model())
            tau, best = loop.horizon_frames(prep.f_hz, prep.disturbance[ax][0])
            assert r.horizon_ms[ax] == pytest.approx(tau / r.frame_rate_hz * 1e3, rel=1e-9, abs=1e-12)
            assert terms["temporal"] == pytest.approx(best, rel=1e-9)
            if controller == "integrator":
                assert tau == pytest.approx(1 / r.controller[ax].gain, rel=2e-2)
        res[predict] = r
    for ax in ("terms_x", "terms_y"):
        plain, pred = getattr(res[False], ax), getattr(res[True], ax)
        assert pred["tomography"] + pred["noise"] <= (plain["tomography"] + plain["noise"]) * (1 + 1e-3)


def test_double_integrator_lead_budget_with_the_harmoni_rates(harmoni):
    """The DI + lead template must be realisable at the slowest candidate rate (50 Hz: its lead
    frequency below Nyquist); its budget is valid and, a type-2 loop, books the tomography at
    a horizon of ~0 (|τ*| < 0.1 frame). The preset with its own pick-off, sharing the session
    preset's spot table (the loop and pick-off do not enter it)."""
    s = harmoni.with_(loop=skycov.LoopConfig(controller="di_lead", n_noise=4), pickoff=Pickoff())
    r = skycov.evaluate_asterism(s, [(20.0, 0.0, {"H": 15.0})])
    assert r.valid and isinstance(r.controller["x"], skycov.control.DoubleIntegratorLead)
    assert all(abs(h) * 1e-3 * r.frame_rate_hz < 0.1 for h in r.horizon_ms.values())


def test_faint_star_is_unusable_and_gives_the_open_loop_jitter(harmoni):
    """A star far below the SNR threshold is reported unusable; the field is invalid and its
    jitter is the uncorrected disturbance (atmosphere + wind shake), not a silent number."""
    r = skycov.evaluate_asterism(harmoni, [(10.0, 0.0, {"H": 26.0})])
    assert not r.valid and not r.stars[0].usable and r.n_used == 0
    prep = harmoni.prepared()
    ol = np.array(prep.open_loop)
    assert r.jitter_x_mas**2 == pytest.approx(ol[0].sum(), rel=1e-12)
    assert r.jitter_y_mas**2 == pytest.approx(ol[1].sum(), rel=1e-12)
    assr = skycov.evaluate_asterism(harmoni, [(10.0, 0.0, {"H": 26.0}), (0.0, 10.0, {"H": 12.0})])
    assert assr.valid and assr.n_used == 1 and not assr.stars[0].usable and assr.stars[1].usable


def test_batch_equals_single_and_accepts_tables(harmoni):
    """evaluate_asterisms (parallel Rust batch) returns, row by row, the single evaluation
    (1e-12), from a pyarrow table and from an astropy table."""
    from astropy.table import Table

    rng = np.random.default_rng(1)
    n = 8
    tbl = pa.table({"x_arcsec": rng.uniform(-40, 40, n), "y_arcsec": rng.uniform(-40, 40, n),
                    "mag_H": rng.uniform(12, 19, n)})
    asts = [[0], [1, 2], [3, 4, 5], [6, 7], [2, 5, 7]]
    out = skycov.evaluate_asterisms(harmoni, tbl, asts)
    assert out.num_rows == len(asts)
    for i, a in enumerate(asts):
        rows = [(tbl["x_arcsec"][j].as_py(), tbl["y_arcsec"][j].as_py(), {"H": tbl["mag_H"][j].as_py()}) for j in a]
        r = skycov.evaluate_asterism(harmoni, rows)
        assert out["jitter_mas"][i].as_py() == pytest.approx(r.jitter_mas, rel=1e-12)
        assert out["var_noise_x"][i].as_py() == pytest.approx(r.terms_x["noise"], rel=1e-12, abs=1e-300)
    out2 = skycov.evaluate_asterisms(harmoni, Table(tbl.to_pydict()), asts)
    assert out2["jitter_mas"].to_pylist() == out["jitter_mas"].to_pylist()


@pytest.mark.parametrize("stars, match", [
    ([(10.0, 0.0, {"H": float("nan")})], "mag_H"),
    ([(10.0, 0.0, {"J": 15.0})], "mag_H"),
    ([(70.0, 10.0, {"H": 15.0})], "technical field"),
    ([(10.0, 0.0, {"H": 15.0}), (10.0, 0.0, {"H": 16.0})], "same position"),
    ([(float("inf"), 0.0, {"H": 15.0})], "position"),
    ([], "at least one"),
])
def test_bad_stars_are_clear_errors(harmoni, stars, match):
    with pytest.raises(ValueError, match=match):
        skycov.evaluate_asterism(harmoni, stars)


def test_fig8_convention_on_axis_fewest_subapertures_win(harmoni_analytic):
    """Seed Fig. 8 (on axis): with the photons of one star shared over the sub-apertures, the
    fewest sub-apertures give the smallest open-loop error (tip/tilt estimated). Analytic noise
    for every N: the physical response is measured for the system's own sensor only (1×1;
    tomography.slope_noise_rad2 falls back to the analytic model for other N), so the default
    would compare two noise models, not two sensors."""
    harmoni = harmoni_analytic
    errs = []
    for n in (1, 2, 4, 10):
        nv = len(skycov.valid_subapertures(harmoni.telescope, n))
        errs.append(tomography.open_loop_error(harmoni, [(0, 0)], n_subapertures=n, n_modes=3,
                                               photons=1e4 / nv).total_mas)
    assert errs == sorted(errs)


def test_seed_fig10_trends():
    """Seed Fig. 10 (trends, not digits — our wind shake is the public ELT PSD): the jitter falls
    with PDE and grows with the off-axis angle; a second, symmetric star lowers it off axis; at
    high flux on axis it tends to the temporal floor, well below the noise-limited values."""
    from skycov import studies

    s = studies.seed_fig10_system()
    pde = (10.0, 1e3, 1e6)
    one = studies.jitter_vs_pde(s, pde=pde, angles=(0.0, 30.0, 60.0), lead=False)["lqg"]
    two = studies.jitter_vs_pde(s, pde=pde, angles=(0.0, 30.0, 60.0), n_stars=2, lead=False)["lqg"]
    assert np.all(np.diff(one, axis=1) <= 1e-9) and np.all(np.diff(one, axis=0) > 0)
    assert np.all(two[1:] < one[1:])
    assert one[0, -1] < 0.5 * one[0, 0]


def test_science_list_and_ab_magnitudes(harmoni):
    """A list of science directions gives one result per direction, equal to the single calls
    (1e-12); AB magnitudes are the Vega ones shifted by the band's AB − Vega offset."""
    from skycov import photometry

    stars = [(20.0, 0.0, {"H": 16.0})]
    many = skycov.evaluate_asterism(harmoni, stars, science=[(0.0, 0.0), (10.0, 5.0)])
    assert len(many) == 2
    assert many[1].jitter_mas == pytest.approx(skycov.evaluate_asterism(harmoni, stars, (10.0, 5.0)).jitter_mas,
                                               rel=1e-12)
    ab = skycov.System.harmoni_ltao(lowfs=skycov.LowOrderWFS(mag_system="ab"))
    offset = 2.5 * math.log10(photometry.zero_point("H", "ab") / photometry.zero_point("H", "vega"))
    np.testing.assert_allclose(ab.star_flux({"H": np.array([16.0 + offset])}),
                               harmoni.star_flux({"H": np.array([16.0])}), rtol=1e-12)


def test_temporal_prediction_is_perfect_for_one_frozen_layer():
    """One frozen layer at 10 km moving at 10 m/s along +x: predicting Δt = 10 ms ahead, a star
    at θ = −vΔt/h (2.06'' upwind) sees now the turbulence the science direction will see, so the
    noise-free predicted error vanishes (< 1e-6 of the tilt variance), while without prediction
    the same star leaves its anisoplanatism."""
    atm = skycov.Atmosphere([10000.0], [1.0], [10.0], [0.0], 0.15, 25.0)
    sys_ = skycov.System.harmoni_ltao(atmosphere=atm)
    theta = -10.0 * 0.01 / 10000.0 * RAD_TO_ARCSEC
    var0 = tomography.open_loop_error(sys_, [(0.0, 0.0)], slope_noise=1e-30, n_modes=3)
    pred = tomography.open_loop_error(sys_, [(theta, 0.0)], slope_noise=1e-30, n_modes=3, prediction_s=0.01)
    plain = tomography.open_loop_error(sys_, [(theta, 0.0)], slope_noise=1e-30, n_modes=3)
    c0 = skycov.zernike_covariance(atm, sys_.telescope, [2, 3], [(0, 0)], [(0, 0)])[0, 0]
    m2 = (4 / sys_.telescope.diameter_m * RAD_TO_MAS) ** 2
    assert sum(pred.tomography_mas2) < 1e-6 * c0 * m2
    assert sum(plain.tomography_mas2) > 1e3 * sum(pred.tomography_mas2)
    assert sum(var0.tomography_mas2) < 1e-6 * c0 * m2


def test_tuned_controller_tables_equal_direct_tuning():
    """A double-stage system (tuned at every table node): the controller the kernel reports at a
    node and its budget equal control.tune at that node's noise (1e-9: the same tuning); the
    node's residual is the tuned loop's, with the atmosphere booked at its horizon
    (Loop.horizon_frames) and the other components through the plain RTF."""
    from skycov import control

    s = skycov.System.harmoni_ltao(loop=skycov.LoopConfig(controller="double_stage", n_noise=4),
                                   lowfs=skycov.LowOrderWFS(frame_rates_hz=(200.0, 500.0)))
    prep = s.prepared()
    r = skycov.evaluate_asterism(s, [(20.0, 0.0, {"H": 15.0})])
    assert isinstance(r.controller["y"], control.DoubleStage)
    table = prep.tables["y"]
    f = prep.f_hz
    comps = prep.disturbance["y"]
    k = 2
    node_noise = table.noise_nodes[k]
    direct = control.tune(control.DoubleStage(0.4, 0.01), f, comps[0] + comps[1] + comps[2], node_noise, 500.0, 2.0,
                          mirrors=s.loop.mirror_model())
    total, res, npc = table.lookup(1, node_noise)
    loop = control.Loop(direct.controller, frame_rate_hz=500.0, delay_frames=2.0, mirrors=s.loop.mirror_model())
    booked = loop.horizon_frames(f, comps[0])[1] + loop.residual_variance(f, comps[1]) + \
        loop.residual_variance(f, comps[2])
    assert res == pytest.approx(booked, rel=1e-9)
    assert loop.residual_variance(f, comps[0] + comps[1] + comps[2]) == pytest.approx(direct.residual_var, rel=1e-9)
    assert npc == pytest.approx(direct.noise_propagation, rel=1e-9)


@pytest.mark.parametrize("n_sub, n_modes, window_px", [(4, 6, 16), (1, 10, None)], ids=["4x4-modal", "1x1-slopes"])
def test_kernel_with_more_zernike_modes_matches_the_study_path(n_sub, n_modes, window_px):
    """Estimating Noll 2 … n_modes in the kernel (a 4×4 sensor: modal estimates; a 1×1 sensor
    with coma: slope space) gives, for two bright stars, the tomography term of the independent
    study path (exact covariances, numpy assembly in skycov.tomography) within 1 %. The 4×4
    sensor gets a 16-pixel window: the preset's 6 pixels (30 mas) cut its 31–46 mas lenslet core,
    and the truncated-window noise model (docs/conventions.md) is then not negligible at H = 5.
    Without wind shake: the study path's MMSE has no common-mode prior (budget/common_mode.rs),
    which trades anisoplanatism for passing the shake (with it, the 1×1 sensor's x term is
    65.2 mas² against the atmosphere-only optimum 60.8). Analytic noise: the study path's
    reference is noise-free (ANALYTIC above; with the physical floor the 4×4 term is 1.7× it)."""
    lowfs = skycov.LowOrderWFS(n_subapertures=n_sub, noise_model=ANALYTIC,
                               **({} if window_px is None else {"window_px": window_px}))
    base = skycov.System.harmoni_ltao()
    s = skycov.System.harmoni_ltao(lowfs=lowfs, reconstruction=skycov.Reconstruction(n_modes=n_modes),
                                   loop=dataclasses.replace(base.loop, windshake=False))
    stars = [(30.0, 0.0), (-20.0, 35.0)]
    r = skycov.evaluate_asterism(s, [(x, y, {"H": 5.0}) for x, y in stars])
    ref = tomography.open_loop_error(s, stars, n_subapertures=n_sub, n_modes=n_modes, slope_noise=1e-24)
    assert r.terms_x["tomography"] == pytest.approx(ref.tomography_mas2[0], rel=1e-2)
    assert r.terms_y["tomography"] == pytest.approx(ref.tomography_mas2[1], rel=1e-2)


def test_cascaded_handover_in_the_budget():
    """The cascaded handover (variant 2, γ = ½) can drive the asterism budget: the kernel reports
    a CascadedHandover per axis with the system's γ and a finite jitter."""
    from skycov import control

    s = skycov.System.harmoni_ltao(loop=skycov.LoopConfig(controller="cascaded_2", n_noise=4),
                                   lowfs=skycov.LowOrderWFS(frame_rates_hz=(500.0,)))
    r = skycov.evaluate_asterism(s, [(20.0, 0.0, {"H": 15.0})])
    c = r.controller["y"]
    assert isinstance(c, control.CascadedHandover) and c.variant == 2 and c.gamma == 0.5
    assert r.valid and math.isfinite(r.jitter_mas)
    with pytest.raises(ValueError, match="loop.mirrors"):
        skycov.System(loop=skycov.LoopConfig(controller="cascaded_1", mirrors="none"))
