"""Covariance core against closed forms: Noll (1976), the finite-L0 tilt law, the small-angle
anisoplanatism law, and symmetry. Truths are computed here with scipy, independently of the
Rust quadrature."""

import math

import numpy as np
import pytest
from scipy.special import gamma

import skycov
from conftest import RAD2_PER_M2

INF = float("inf")


def noll_closed_form(j1, j2, d_over_r0):
    """Noll 1976 / Wang & Markey 1978 Kolmogorov covariance in rad², from the
    Weber–Schafheitlin integral ∫_0^∞ x^-14/3 J_{n+1}(x) J_{n'+1}(x) dx (DLMF 10.22.57):
    C = 8π^{8/3} c (D/r0)^{5/3} √((n+1)(n'+1)) (−1)^{(n+n'−2m)/2} WS, for equal m and parity."""
    (n1, m1), (n2, m2) = skycov.zernike.noll_to_nm(j1), skycov.zernike.noll_to_nm(j2)
    if m1 != m2 or (m1 != 0 and (j1 - j2) % 2):
        return 0.0
    mu, nu, lam = n1 + 1, n2 + 1, 14 / 3
    ws = gamma(lam) * gamma((mu + nu - lam + 1) / 2) / (
        2**lam * gamma((-mu + nu + lam + 1) / 2) * gamma((mu + nu + lam + 1) / 2) * gamma((mu - nu + lam + 1) / 2)
    )
    c = (24 / 5 * gamma(6 / 5)) ** (5 / 6) * gamma(11 / 6) ** 2 / (2 * math.pi ** (11 / 3))
    sign = (-1) ** ((n1 + n2 - 2 * m1) // 2)
    return 8 * math.pi ** (8 / 3) * c * d_over_r0 ** (5 / 3) * math.sqrt((n1 + 1) * (n2 + 1)) * sign * ws


def test_von_karman_constant():
    """The PSD constant c = (24/5 Γ(6/5))^{5/6} Γ(11/6)² / (2π^{11/3}), to 1e-12 relative."""
    c = (24 / 5 * gamma(6 / 5)) ** (5 / 6) * gamma(11 / 6) ** 2 / (2 * math.pi ** (11 / 3))
    assert skycov._core.vk_constant() == pytest.approx(c, rel=1e-12)


def test_kolmogorov_same_direction_matches_noll_all_pairs_to_j21():
    """Every pair j, j' ≤ 21, same direction, L0 = inf, against Noll's closed form: relative
    1e-6 of √(C_jj C_j'j') (the issue's bound; the quadrature reaches ~4e-8)."""
    d, r0 = 8.0, 0.12
    atm = skycov.Atmosphere([0.0, 3000.0], [0.7, 0.3], [5, 5], [0, 0], r0_m=r0, L0_m=INF)
    tel = skycov.Telescope(d, 0.0)
    modes = list(range(2, 22))
    c = skycov.zernike_covariance(atm, tel, modes, [(0, 0)], [(0, 0)]) * RAD2_PER_M2
    truth = np.array([[noll_closed_form(a, b, d / r0) for b in modes] for a in modes])
    scale = np.sqrt(np.outer(np.diag(truth), np.diag(truth)))
    err = np.abs(c - truth) / scale
    assert err.max() < 1e-6, f"worst {err.max():.2e} at {np.unravel_index(err.argmax(), err.shape)}"
    # Noll 1976, Table IV: Δ1 − Δ3 = 1.0299 − 0.134 = 0.896 (D/r0)^{5/3} rad² for both tilts, i.e.
    # 0.448 per axis; 0.448879 with the exact constant.
    assert c[0, 0] / (d / r0) ** (5 / 3) == pytest.approx(0.448879, abs=1e-6)


def test_noll_tilt_coefficient_is_above_nolls_printed_rounding():
    """Noll's printed Δ1 − Δ3 = 1.0299 − 0.582 = 0.4479 is rounded (c = 0.023): ours is 0.448879."""
    v = noll_closed_form(2, 2, 1.0)
    assert v == pytest.approx(0.448879, rel=2e-6)
    assert v > 0.4479


@pytest.mark.parametrize("ratio", [1e-4, 3e-4, 1e-3])
def test_finite_outer_scale_tilt_law(ratio):
    """Small D/L0: tilt variance ratio 1 − 1.4234 (D/L0)^{1/3} [Sasiela; Conan 2000]. The
    deficit itself must match to 1e-4 relative (1.4234 is rounded to 5 digits, and higher
    orders are O((D/L0)²))."""
    tel = skycov.Telescope(10.0, 0.0)
    atm_inf = skycov.Atmosphere([0.0], [1.0], r0_m=0.1, L0_m=INF)
    atm = atm_inf.with_(L0_m=tel.diameter_m / ratio)
    v_inf = skycov.zernike_covariance(atm_inf, tel, [2], [(0, 0)], [(0, 0)])[0, 0]
    v = skycov.zernike_covariance(atm, tel, [2], [(0, 0)], [(0, 0)])[0, 0]
    deficit = 1 - v / v_inf
    assert deficit == pytest.approx(1.4234 * ratio ** (1 / 3), rel=1e-4)


def test_finite_outer_scale_leaves_higher_orders_unchanged_to_second_order():
    """Modes with n ≥ 2 change by O((D/L0)²) only: the relative change divided by (D/L0)²
    stays bounded (≤ 20) as D/L0 goes from 1e-2 to 1e-4, whereas tilt changes by (D/L0)^{1/3}."""
    tel = skycov.Telescope(10.0, 0.0)
    modes = [4, 5, 7, 9, 11, 16, 22]
    atm_inf = skycov.Atmosphere([0.0], [1.0], r0_m=0.1, L0_m=INF)
    v_inf = np.diag(skycov.zernike_covariance(atm_inf, tel, modes, [(0, 0)], [(0, 0)]))
    for ratio in (1e-2, 1e-3, 1e-4):
        v = np.diag(skycov.zernike_covariance(atm_inf.with_(L0_m=10.0 / ratio), tel, modes, [(0, 0)], [(0, 0)]))
        change = (1 - v / v_inf) / ratio**2
        assert np.all(change > 0) and np.all(change < 20), change


@pytest.mark.parametrize("theta_arcsec", [0.05, 0.2])
def test_small_angle_anisoplanatism_law(theta_arcsec):
    """Differential Z-tilt, one layer, Kolmogorov, hθ ≪ D: both axes together
    1.5773 (hθ/D)² (D/r0)^{5/3} rad², split 3:1 parallel:perpendicular [Sasiela 1994].
    Tolerance 1e-3: the next term is O((hθ/D)²) ≈ 1e-6 here and 1.5773 has 5 digits."""
    d, r0, h = 10.0, 0.1, 10e3
    atm = skycov.Atmosphere([h], [1.0], r0_m=r0, L0_m=INF)
    tel = skycov.Telescope(d, 0.0)
    c0 = skycov.zernike_covariance(atm, tel, [2, 3], [(0, 0)], [(0, 0)])
    c1 = skycov.zernike_covariance(atm, tel, [2, 3], [(0, 0)], [(theta_arcsec, 0)])
    par = 2 * (c0[0, 0] - c1[0, 0]) * RAD2_PER_M2
    perp = 2 * (c0[1, 1] - c1[1, 1]) * RAD2_PER_M2
    norm = (h * theta_arcsec / 206264.806 / d) ** 2 * (d / r0) ** (5 / 3)
    assert (par + perp) / norm == pytest.approx(1.5773, rel=1e-3)
    assert par / perp == pytest.approx(3.0, rel=1e-3)


def test_symmetry_between_directions(eso, elt):
    """C_ij(α, β) = C_ji(β, α) to 1e-12 of √(C_ii C_jj): the same integral with Δ → −Δ."""
    modes = [2, 3, 4, 5, 6, 7, 8, 9, 10]
    a = [(10.0, -5.0), (-30.0, 40.0)]
    b = [(0.0, 0.0), (55.0, 12.0), (-20.0, -60.0)]
    cab = skycov.zernike_covariance(eso, elt, modes, a, b)
    cba = skycov.zernike_covariance(eso, elt, modes, b, a)
    var = np.diag(skycov.zernike_covariance(eso, elt, modes, [(0, 0)], [(0, 0)]))
    nm = len(modes)
    for ia in range(len(a)):
        for ib in range(len(b)):
            blk_ab = cab[ia * nm:(ia + 1) * nm, ib * nm:(ib + 1) * nm]
            blk_ba = cba[ib * nm:(ib + 1) * nm, ia * nm:(ia + 1) * nm]
            np.testing.assert_allclose(blk_ab, blk_ba.T, rtol=0, atol=1e-12 * var.max())


def test_lgs_cone_reduces_high_layer_correlation():
    """Cone effect: for a single layer at h, an LGS at H sees a footprint shrunk by (1 − h/H);
    the same-direction LGS tilt variance equals the NGS variance of a telescope of diameter
    D(1 − h/H) (exact scaling of the definition), to 1e-7 relative (the two quadrature grids
    differ; each is accurate to ~1e-8)."""
    h, big_h, d = 10e3, 90e3, 39.0
    atm = skycov.Atmosphere([h], [1.0], r0_m=0.15, L0_m=25.0)
    lgs = skycov.zernike_covariance(atm, skycov.Telescope(d, 0.0), [2, 3, 4], [(0, 0)], [(0, 0)],
                                    source_height_m=big_h)
    ngs_small = skycov.zernike_covariance(atm, skycov.Telescope(d * (1 - h / big_h), 0.0), [2, 3, 4],
                                          [(0, 0)], [(0, 0)])
    np.testing.assert_allclose(lgs, ngs_small, rtol=1e-7, atol=1e-12 * lgs.max())
