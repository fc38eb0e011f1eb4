"""The loop horizon and temporal prediction against an independent truth: the exact closed-loop
residual of the atmospheric tip under frozen flow, written here as a direct quadrature over the
spatial frequencies of each layer (nothing from the budget's bookkeeping is used).

For a linear estimate ŷ(t) = Σ_a R_a a(θ_a, t) of the science tip fed to a loop whose
correction is T = 1 − RTF, a layer moving at v_l contributes at spatial frequency f the
temporal frequency ν = −f·v_l, so the residual a(β, t) − (T ŷ)(t) is, per layer,

    E|r|² = w_l ∫ d²f W(f) |Q_2(f) e^{2πi h_l f·β} − T(ν) Σ_a (R_a2 Q_2 + R_a3 Q_3) e^{2πi h_l f·θ_a}|²

(W the von Kármán OPD spectrum, Q_j the Zernike transforms of Noll 1976). The budget instead
books tomography against the science tilt a horizon τ later plus ∫|1 − e^{2πiντ}T|²·PSD;
the residual is the same for any τ, the budget drops a cross term, and the loop horizon τ*
(the pure delay best fitting T) makes that term smallest: exact within ~1 % for integrator
loops, conservative (above the exact residual) for LQG loops. The core's exact bookkeeping
(reconstruction.tomography = "exact": C_ββ − 2ρ·X_T + ρᵀY_Tρ through the loop's impulse
response) is tested against the same quadrature at the end."""

import math

import numpy as np
import pytest
from scipy.special import jv

import skycov
from skycov import _core, control, psd
from skycov.units import RAD_TO_ARCSEC, RAD_TO_MAS


@pytest.fixture(scope="module")
def sky():
    return make_sky()


def make_sky():
    # four layers with distinct winds (not the bundled profile: an independent case)
    atm = skycov.Atmosphere([0.0, 3000.0, 9000.0, 16000.0], [0.5, 0.2, 0.2, 0.1],
                            wind_speed_mps=[6.0, 12.0, 25.0, 18.0], wind_dir_deg=[10.0, 75.0, 200.0, 300.0],
                            r0_m=0.15, L0_m=25.0, zenith_deg=0.0)
    tel = skycov.Telescope.elt()
    d = tel.diameter_m
    fr = np.geomspace(1e-4, 1.5, 500)
    dfr = np.gradient(fr)
    phi = np.linspace(0.0, 2 * math.pi, 360, endpoint=False)
    f, p = np.meshgrid(fr, phi, indexing="ij")
    lam = 5e-7
    w_opd = 0.022896 * atm.r0_m ** (-5 / 3) * (f**2 + atm.L0_m**-2) ** (-11 / 6) * (lam / (2 * math.pi)) ** 2
    # Noll (1976): Q_j = √(n+1) J_{n+1}(2πfR)/(πfR) · √2 cos/sin(mφ) (up to a common phase)
    radial = math.sqrt(2) * jv(2, 2 * math.pi * f * d / 2) / (math.pi * f * d / 2)
    q2, q3 = radial * math.sqrt(2) * np.cos(p), radial * math.sqrt(2) * np.sin(p)
    area = f * dfr[:, None] * (phi[1] - phi[0])
    return dict(atm=atm, tel=tel, fx=f * np.cos(p), fy=f * np.sin(p), w=w_opd * area, q2=q2, q3=q3,
                m2=(4 / d * RAD_TO_MAS) ** 2)


def _exact(sky, stars, r, loop):
    """Exact closed-loop residual variance of the science tip (mas²), science on axis."""
    atm = sky["atm"]
    th = np.radians(atm.wind_dir_deg)
    out = 0.0
    for h, wl, v, t in zip(atm.heights_m, atm.weights, atm.wind_speed_mps, th, strict=True):
        nu = -(sky["fx"] * v * math.cos(t) + sky["fy"] * v * math.sin(t))
        tf = 1.0 - loop.rtf(np.abs(nu).ravel() + 1e-9).reshape(nu.shape)
        tf = np.where(nu < 0, np.conj(tf), tf)
        est = 0.0
        for a, (sx, sy) in enumerate(stars):
            ph = np.exp(2j * math.pi * h * (sky["fx"] * sx + sky["fy"] * sy) / RAD_TO_ARCSEC)
            est = est + (r[0, 2 * a] * sky["q2"] + r[0, 2 * a + 1] * sky["q3"]) * ph
        out += wl * np.sum(sky["w"] * np.abs(sky["q2"] - tf * est) ** 2)
    return out * sky["m2"]


def _cyx(sky, stars, dt):
    """Science tip/tilt Δt ahead vs the stars' tip/tilt now (exact per-layer displacements)."""
    atm, tel = sky["atm"], sky["tel"]
    th = np.radians(atm.wind_dir_deg)
    vx, vy = atm.wind_speed_mps * np.cos(th), atm.wind_speed_mps * np.sin(th)
    blocks = []
    for sx, sy in stars:
        disp = [(float(h * sx / RAD_TO_ARCSEC + u * dt), float(h * sy / RAD_TO_ARCSEC + q * dt))
                for h, u, q in zip(atm.heights_m, vx, vy, strict=True)]
        blocks.append(_core.zernike_covariance_displaced(atm._core, tel._core, [2, 3], disp)[:2])
    return np.hstack(blocks)


def _booked(sky, stars, r, loop, tau_frames, f, tip):
    """The budget's bookkeeping at horizon τ: tomography vs the tip τ later + advanced temporal."""
    atm, tel = sky["atm"], sky["tel"]
    cxx = skycov.zernike_covariance(atm, tel, [2, 3], stars, stars)
    cyy = skycov.zernike_covariance(atm, tel, [2, 3], [(0, 0)], [(0, 0)])
    cyx = _cyx(sky, stars, tau_frames / loop.frame_rate_hz)
    tomo = (cyy - cyx @ r.T - r @ cyx.T + r @ cxx @ r.T)[0, 0] * sky["m2"]
    return tomo + loop.residual_variance(f, tip, advance_frames=tau_frames)


def _mmse(sky, stars, dt):
    atm, tel = sky["atm"], sky["tel"]
    cxx = skycov.zernike_covariance(atm, tel, [2, 3], stars, stars)
    return _cyx(sky, stars, dt) @ np.linalg.inv(cxx)


def test_quadrature_reproduces_the_tip_variance(sky):
    """Sanity of the independent quadrature: ∫W|Q_2|² equals skycov's tip variance (1e-3,
    the polar grid's resolution)."""
    var = np.sum(sky["w"] * sky["q2"] ** 2) * sky["m2"]
    ref = skycov.zernike_covariance(sky["atm"], sky["tel"], [2], [(0, 0)], [(0, 0)])[0, 0] * sky["m2"]
    assert var == pytest.approx(ref, rel=1e-3)


@pytest.mark.parametrize("stars", [[(30.0, 0.0)], [(-25.0, 20.0)], [(30.0, 0.0), (-20.0, 40.0)]],
                         ids=["one-star", "one-star-upwind", "two-stars"])
@pytest.mark.parametrize("rate, gain, mirrors", [(200.0, 0.5, False), (500.0, 0.25, False), (200.0, 0.3, True)],
                         ids=["200Hz", "500Hz", "200Hz-M4M5"])
def test_horizon_bookkeeping_matches_the_exact_closed_loop_residual(sky, stars, rate, gain, mirrors):
    """Integrator loops: the horizon τ* is the lag 1/g (1 %), and tomography at τ* + the
    advanced temporal term equals the exact residual within 2 % (observed ≤ 1.4 %, the
    two-star M4/M5 case; ≤ 0.2 % otherwise), for the non-predicting MMSE and the predicting
    one. Booking the tomography at τ = 0 (no horizon) misses the first-order
    anisoplanatism–lag term: off by 3–32 % here."""
    f = np.geomspace(1e-3, rate / 2, 3000)
    tip, _ = psd.turbulence_tilt(sky["atm"], sky["tel"], f)
    loop = control.Loop(control.Integrator(gain), frame_rate_hz=rate, delay_frames=2.0,
                        mirrors=control.EltM4M5() if mirrors else None)
    tau, best = loop.horizon_frames(f, tip)
    assert tau == pytest.approx(1 / gain, rel=2e-2)
    assert best == pytest.approx(loop.residual_variance(f, tip, advance_frames=tau), rel=1e-12)
    for r in (_mmse(sky, stars, 0.0), _mmse(sky, stars, tau / rate)):
        exact = _exact(sky, stars, r, loop)
        assert _booked(sky, stars, r, loop, tau, f, tip) == pytest.approx(exact, rel=2e-2)
    r0 = _mmse(sky, stars, 0.0)
    assert abs(_booked(sky, stars, r0, loop, 0.0, f, tip) / _exact(sky, stars, r0, loop) - 1) > 0.03


@pytest.mark.parametrize("noise_var", [0.05, 5.0])
def test_horizon_bookkeeping_is_conservative_for_lqg(sky, noise_var):
    """LQG (AR2) loops do not behave as a pure delay over the band where the anisoplanatic
    error lives (|T| ≠ 1 there), so the dropped cross term stays: the budget at τ* is above the
    exact residual (conservative, by 0–30 % in the cases of docs/validation.md) and closer to
    it than the τ = 0 bookkeeping."""
    rate = 500.0
    stars = [(30.0, 0.0), (-20.0, 40.0)]
    f = np.geomspace(1e-3, rate / 2, 3000)
    tip, _ = psd.turbulence_tilt(sky["atm"], sky["tel"], f)
    loop = control.Loop(control.LQG.fit(2, f, tip, rate, noise_var), frame_rate_hz=rate, delay_frames=2.0)
    tau, _ = loop.horizon_frames(f, tip)
    r0 = _mmse(sky, stars, 0.0)
    exact = _exact(sky, stars, r0, loop)
    at_tau = _booked(sky, stars, r0, loop, tau, f, tip)
    at_0 = _booked(sky, stars, r0, loop, 0.0, f, tip)
    assert exact <= at_tau < at_0


def test_prediction_never_loses_and_wins_with_two_stars(sky):
    """MMSE optimality at the horizon: the predicting reconstructor's exact residual is not above
    the non-predicting one's (1e-9), and for two stars around a sluggish loop it is lower."""
    rate, gain = 200.0, 0.2
    loop = control.Loop(control.Integrator(gain), frame_rate_hz=rate, delay_frames=2.0)
    f = np.geomspace(1e-3, rate / 2, 3000)
    tip, _ = psd.turbulence_tilt(sky["atm"], sky["tel"], f)
    dt = loop.horizon_frames(f, tip)[0] / rate
    for stars in ([(30.0, 0.0)], [(30.0, 0.0), (-20.0, 40.0)]):
        plain = _exact(sky, stars, _mmse(sky, stars, 0.0), loop)
        pred = _exact(sky, stars, _mmse(sky, stars, dt), loop)
        assert pred <= plain * (1 + 1e-9)
    assert pred < 0.98 * plain


def _core_exact(sky, stars, r, loop):
    """The core's exact loop-filtered tip residual (mas²) for the modal reconstructor row r[0]."""
    rad = [(x / RAD_TO_ARCSEC, y / RAD_TO_ARCSEC) for x, y in stars]
    return _core.loop_filtered_residual(sky["atm"]._core, sky["tel"]._core, loop._core, rad,
                                        [float(v) for v in r[0]], 0) * sky["m2"]


#: the loops of the table in docs/validation.md: (controller, rate, mirrors, stars)
_TABLE_LOOPS = {
    "int-0.5-200Hz-1star": (("int", 0.5), 200.0, False, [(30.0, 0.0)]),
    "int-0.25-200Hz-2stars": (("int", 0.25), 200.0, False, [(30.0, 0.0), (-20.0, 40.0)]),
    "int-0.3-200Hz-M4M5-2stars": (("int", 0.3), 200.0, True, [(30.0, 0.0), (-20.0, 40.0)]),
    "lqg-0.05-200Hz-1star": (("lqg", 0.05), 200.0, False, [(30.0, 0.0)]),
    "lqg-0.05-500Hz-2stars": (("lqg", 0.05), 500.0, False, [(30.0, 0.0), (-20.0, 40.0)]),
    "lqg-0.5-500Hz-M4M5-2stars": (("lqg", 0.5), 500.0, True, [(30.0, 0.0), (-20.0, 40.0)]),
}


@pytest.mark.parametrize("case", list(_TABLE_LOOPS), ids=list(_TABLE_LOOPS))
def test_exact_loop_filtered_tomography_matches_the_quadrature(sky, case):
    """The core's exact bookkeeping C_ββ − 2ρ·X_T + ρᵀY_Tρ (impulse response at the frame lags
    collapsed onto the frozen-flow table's horizons) against the direct spatial-frequency
    quadrature of the closed-loop residual, for every loop of docs/validation.md's table
    (integrators and the LQG rows where the horizon bookkeeping is up to +27 % high; the noisy
    LQG row is beyond the exact form's bound, next test). Tolerance
    1 %: the quadrature's polar grid reproduces the tilt variance to 1e-3 of ~100 mas², i.e.
    ~0.1 mas² absolute on a ~1 mas² residual is its stated floor, and the table interpolation is
    2e-5 of the variance per entry; observed ≤ 0.5 %."""
    (kind, par), rate, mirrors, stars = _TABLE_LOOPS[case]
    f = np.geomspace(1e-3, rate / 2, 3000)
    tip, _ = psd.turbulence_tilt(sky["atm"], sky["tel"], f)
    ctl = control.Integrator(par) if kind == "int" else control.LQG.fit(2, f, tip, rate, par)
    loop = control.Loop(ctl, frame_rate_hz=rate, delay_frames=2.0,
                        mirrors=control.EltM4M5() if mirrors else None)
    r = _mmse(sky, stars, 0.0)
    exact = _exact(sky, stars, r, loop)
    got = _core_exact(sky, stars, r, loop)
    assert got == pytest.approx(exact, rel=1e-2)


def test_exact_bookkeeping_refuses_a_response_longer_than_its_bound(sky):
    """The noisy LQG row (σ² = 5, 500 Hz: τ* at the 10-frame cap) rings for more than 2 s (its AR2
    model's slow pole): the exact form is refused with the bound named, and the kernel books such
    a node at its horizon (docs/system.md §Loop horizon)."""
    rate, stars = 500.0, [(30.0, 0.0), (-20.0, 40.0)]
    f = np.geomspace(1e-3, rate / 2, 3000)
    tip, _ = psd.turbulence_tilt(sky["atm"], sky["tel"], f)
    loop = control.Loop(control.LQG.fit(2, f, tip, rate, 5.0), frame_rate_hz=rate, delay_frames=2.0)
    with pytest.raises(ValueError, match="impulse response shorter than 1000 frames"):
        _core_exact(sky, stars, _mmse(sky, stars, 0.0), loop)


def test_exact_bookkeeping_pins_the_lqg_m4m5_row(sky):
    """The worst row of the horizon bookkeeping (LQG σ² = 0.5, 500 Hz, M4/M5, two stars: +27 %):
    the exact bookkeeping is within 1 % of the quadrature, whose value is pinned to 0.327 mas²
    (docs/validation.md, 1 %)."""
    rate, stars = 500.0, [(30.0, 0.0), (-20.0, 40.0)]
    f = np.geomspace(1e-3, rate / 2, 3000)
    tip, _ = psd.turbulence_tilt(sky["atm"], sky["tel"], f)
    loop = control.Loop(control.LQG.fit(2, f, tip, rate, 0.5), frame_rate_hz=rate, delay_frames=2.0,
                        mirrors=control.EltM4M5())
    r = _mmse(sky, stars, 0.0)
    exact = _exact(sky, stars, r, loop)
    assert exact == pytest.approx(0.327, rel=1e-2)
    assert _core_exact(sky, stars, r, loop) == pytest.approx(exact, rel=1e-2)


def test_bad_tomography_booking_is_named():
    """reconstruction.tomography: the value and what is allowed in the error; "exact" needs
    tip/tilt-only tables (n_modes = 3)."""
    with pytest.raises(ValueError, match=r"reconstruction\.tomography.*exactly.*exact, horizon"):
        skycov.Reconstruction(tomography="exactly").validate()
    with pytest.raises(ValueError, match=r"reconstruction\.tomography.*n_modes = 5"):
        skycov.Reconstruction(tomography="exact", n_modes=5).validate()
    skycov.Reconstruction(tomography="exact").validate()
