"""Independent brute-force checks of ``skycov.zernike_covariance`` (method="exact").

Everything here is derived from first principles with numpy/scipy only:

* Zernike polynomials (Noll 1976, unit rms on the unit disk), Noll ordering;
* the pupil transform M_j^(D)(f) = (1/πR²)∫_{|u|<R} Z_j(u/R) e^{−2πi f·u} d²u;
* the von Kármán phase PSD W(f) = c r0^(−5/3) (f² + L0^(−2))^(−11/6) rad² m² at 500 nm,
  OPD PSD = W (500 nm / 2π)²;
* the geometry: direction θ sees layer l at φ_l(r (1 − h_l/H) + h_l θ).

From the geometry, a_i(α) = ∫ φ̂(f) e^{+2πi f·h α} conj(M_i^(D_a)(f)) d²f, hence

    C_ij(α, β) = Σ_l w_l ∫ d²f W(f) conj(M_i^(D_a,l)(f)) M_j^(D_b,l)(f) e^{−2πi f·Δ_l},
    Δ_l = h_l (θ_β − θ_α),   D_x,l = D (1 − h_l / H_x).

The sign of the exponential is checked independently in the spatial domain (test 3).

The frequency integral is done numerically on a polar grid (f, φ): Gauss–Legendre panels in f
(with the substitution f = f_c t³ near the origin, which makes the f^(−2/3) singularity of the
tilt integrand for L0 = ∞ smooth), and the uniform trapezoid rule in φ (spectrally accurate
for periodic integrands).  The φ integral is *not* reduced to Bessel functions.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.special import gamma, jv

import skycov

LAM = 500e-9
ARCSEC = math.pi / 180.0 / 3600.0
INF = float("inf")
C_VK = (24.0 / 5.0 * gamma(6.0 / 5.0)) ** (5.0 / 6.0) * gamma(11.0 / 6.0) ** 2 / (2.0 * math.pi ** (11.0 / 3.0))

# Brute-force quadrature settings.  "fine" is what the library is compared with; "base" is a coarser
# rule (wider panels, fewer nodes, shorter f range, 2/3 of the φ points) whose distance to "fine"
# bounds the quadrature error (it must be < QUAD_TOL, far below REL_TOL).
QUAD_BASE = dict(x_core=2.0, core_panels=6, dx_panel=1.0, nodes=12, x_max=160.0, phi_factor=1.0)
QUAD_FINE = dict(x_core=2.0, core_panels=10, dx_panel=0.7, nodes=14, x_max=200.0, phi_factor=1.5)

REL_TOL = 1e-4          # library vs brute force, in units of sqrt(C_ii C_jj)
QUAD_TOL = 1e-6         # required self-consistency (base vs fine) of the brute force


# ---------------------------------------------------------------------------------------------
# Zernike definitions (Noll 1976)
# ---------------------------------------------------------------------------------------------
def noll_nm(j: int) -> tuple[int, int]:
    n = 0
    while (n + 1) * (n + 2) // 2 < j:
        n += 1
    k = j - n * (n + 1) // 2 - 1            # position within radial order n, 0..n
    ms = [0] + [m for m in range(2, n + 1, 2) for _ in (0, 1)] if n % 2 == 0 else \
        [m for m in range(1, n + 1, 2) for _ in (0, 1)]
    return n, ms[k]


def radial_poly(n: int, m: int, rho):
    rho = np.asarray(rho, dtype=float)
    out = np.zeros_like(rho)
    for s in range((n - m) // 2 + 1):
        c = (-1) ** s * math.factorial(n - s) / (
            math.factorial(s) * math.factorial((n + m) // 2 - s) * math.factorial((n - m) // 2 - s))
        out = out + c * rho ** (n - 2 * s)
    return out


def angular(j: int, m: int, theta):
    theta = np.asarray(theta, dtype=float)
    if m == 0:
        return np.ones_like(theta)
    return math.sqrt(2.0) * (np.cos(m * theta) if j % 2 == 0 else np.sin(m * theta))


def zernike(j: int, rho, theta):
    n, m = noll_nm(j)
    return math.sqrt(n + 1) * radial_poly(n, m, rho) * angular(j, m, theta)


def noll_radial_ft(j: int, f, diameter):
    """Radial (complex) factor of Noll's analytic M_j: sqrt(n+1)(−i)^m(−1)^((n−m)/2) 2J_{n+1}(x)/x."""
    n, m = noll_nm(j)
    x = math.pi * np.asarray(f, dtype=float) * diameter
    with np.errstate(invalid="ignore", divide="ignore"):
        g = np.where(x > 0, 2.0 * jv(n + 1, x) / np.where(x > 0, x, 1.0), 1.0 if n == 0 else 0.0)
    return math.sqrt(n + 1) * (-1j) ** m * (-1) ** ((n - m) // 2) * g


def noll_ft(j: int, f, phi, diameter):
    """Noll's analytic transform M_j(f, φ) (checked against a grid transform in test 1)."""
    n, m = noll_nm(j)
    return noll_radial_ft(j, f, diameter) * angular(j, m, phi)


def grid_ft(modes, f, phi, diameter, n_pix=1024):
    """Direct 2-D transform of Z_j sampled at pixel centres of an n_pix × n_pix grid over the
    pupil: M_j(f) ≈ (1/πR²) Σ Z_j(r/R) e^{−2πi f·r} ΔA (no Bessel functions involved)."""
    R = diameter / 2.0
    c = (np.arange(n_pix) + 0.5) / n_pix * 2.0 - 1.0          # units of R
    X, Y = np.meshgrid(c, c)
    inside = X ** 2 + Y ** 2 < 1.0
    x, y = X[inside], Y[inside]
    rho, th = np.hypot(x, y), np.arctan2(y, x)
    dA = (2.0 / n_pix) ** 2                                     # in units of R²
    Z = np.array([zernike(j, rho, th) for j in modes])          # (nm, npts)
    fx = np.asarray(f) * np.cos(phi)
    fy = np.asarray(f) * np.sin(phi)
    E = np.exp(-2j * np.pi * (np.outer(fx, x) + np.outer(fy, y)) * R)   # (nf, npts)
    return (Z @ E.T) * dA / math.pi                             # (nm, nf)


# ---------------------------------------------------------------------------------------------
# Brute-force covariance
# ---------------------------------------------------------------------------------------------
def _gl_panels(a, b, n_panels, nodes):
    t, w = np.polynomial.legendre.leggauss(nodes)
    edges = np.linspace(a, b, n_panels + 1)
    lo, hi = edges[:-1, None], edges[1:, None]
    x = 0.5 * (hi - lo) * t[None, :] + 0.5 * (hi + lo)
    wx = 0.5 * (hi - lo) * w[None, :]
    return x.ravel(), wx.ravel()


def f_quadrature(d_min, x_core, core_panels, dx_panel, nodes, x_max):
    """Nodes/weights in f (cycles/m) for ∫_0^f_max ... df, x = π f d_min.

    [0, x_core]: x = x_core t³ (t Gauss–Legendre) — smooths powers f^(k − 2/3) at f → 0;
    [x_core, x_max]: uniform Gauss–Legendre panels of width dx_panel (resolves the Bessel
    oscillations of period ~2π in x and the separation phase)."""
    t, wt = _gl_panels(0.0, 1.0, core_panels, nodes)
    x1, w1 = x_core * t ** 3, 3.0 * x_core * t ** 2 * wt
    n2 = int(math.ceil((x_max - x_core) / dx_panel))
    x2, w2 = _gl_panels(x_core, x_max, n2, nodes)
    x = np.concatenate([x1, x2])
    w = np.concatenate([w1, w2])
    s = 1.0 / (math.pi * d_min)
    return x * s, w * s


def brute_covariance(heights, weights, r0, L0, D, modes, dirs_a, dirs_b, Ha=INF, Hb=None,
                     quad=QUAD_BASE):
    """C[ia*nm+i, ib*nm+j] = Σ_l w_l ∫∫ f df dφ W(f) conj(M_i^a) M_j^b e^{−2πi f·Δ_l}  (m² OPD)."""
    Hb = Ha if Hb is None else Hb
    heights = np.asarray(heights, float)
    weights = np.asarray(weights, float)
    weights = weights / weights.sum()
    modes = list(modes)
    nm = len(modes)
    da = np.asarray(dirs_a, float).reshape(-1, 2) * ARCSEC
    db = np.asarray(dirs_b, float).reshape(-1, 2) * ARCSEC
    scale_a = 1.0 - heights / Ha
    scale_b = 1.0 - heights / Hb
    d_min = D * min(scale_a.min(), scale_b.min())

    f, wf = f_quadrature(d_min, quad["x_core"], quad["core_panels"], quad["dx_panel"], quad["nodes"],
                         quad["x_max"])
    inv_L0_2 = 0.0 if math.isinf(L0) else 1.0 / L0 ** 2
    W = C_VK * r0 ** (-5.0 / 3.0) * (f ** 2 + inv_L0_2) ** (-11.0 / 6.0) * (LAM / (2 * math.pi)) ** 2
    radial_w = wf * f * W                                       # includes the polar Jacobian f

    # φ grid: enough points to resolve e^{−2πi f Δ cos(φ−ψ)} at f_max for the largest Δ
    seps = (db[None, :, :] - da[:, None, :]).reshape(-1, 2)
    dmax = heights.max() * np.hypot(seps[:, 0], seps[:, 1]).max()
    z = 2 * math.pi * f.max() * dmax
    n_phi = int(quad["phi_factor"] * max(64, 1.25 * z + 48))
    n_phi += n_phi % 2
    phi = 2 * math.pi * np.arange(n_phi) / n_phi
    wphi = 2 * math.pi / n_phi
    cphi, sphi = np.cos(phi), np.sin(phi)

    nm_ = [noll_nm(j) for j in modes]
    ang = np.array([angular(j, m, phi) for j, (n, m) in zip(modes, nm_, strict=True)])   # (nm, nphi)
    ang_pair = (ang[:, None, :] * ang[None, :, :]).reshape(nm * nm, n_phi) * wphi

    out = np.zeros((len(da) * nm, len(db) * nm))
    for h, w, sa, sb in zip(heights, weights, scale_a, scale_b, strict=True):
        Ra = np.array([noll_radial_ft(j, f, D * sa) for j in modes])       # (nm, nf)
        Rb = np.array([noll_radial_ft(j, f, D * sb) for j in modes])
        rad_pair = (np.conj(Ra)[:, None, :] * Rb[None, :, :]) * (w * radial_w)  # (nm, nm, nf)
        rad_pair = rad_pair.reshape(nm * nm, -1)
        for ia in range(len(da)):
            for ib in range(len(db)):
                dx, dy = h * (db[ib] - da[ia])
                if dx == 0.0 and dy == 0.0:
                    phi_int = np.broadcast_to(ang_pair.sum(axis=1), (len(f), nm * nm))
                else:
                    E = np.exp(-2j * np.pi * np.outer(f, dx * cphi + dy * sphi))  # (nf, nphi)
                    phi_int = E @ ang_pair.T                                     # (nf, nm²)
                blk = np.einsum("pf,fp->p", rad_pair, phi_int).reshape(nm, nm)
                out[ia * nm:(ia + 1) * nm, ib * nm:(ib + 1) * nm] += blk.real
    return out


def variances(heights, weights, r0, L0, D, modes, H):
    """On-axis variances C_ii (m²) of each mode for sources at height H."""
    C = brute_covariance(heights, weights, r0, L0, D, modes, [(0, 0)], [(0, 0)], H, H)
    return np.diag(C)


def compare(lib, ref, var_a, var_b, n_dirs_a, n_dirs_b):
    """Max |lib − ref| / sqrt(C_ii^a C_jj^b) over all elements."""
    norm = np.sqrt(np.outer(np.tile(var_a, n_dirs_a), np.tile(var_b, n_dirs_b)))
    return float(np.max(np.abs(lib - ref) / norm))


def run_case(name, heights, weights, r0, L0, D, modes, dirs_a, dirs_b, Ha=INF, Hb=None, tel=None, atm=None):
    Hb = Ha if Hb is None else Hb
    if atm is None:
        atm = skycov.Atmosphere(heights_m=heights, weights=weights, r0_m=r0, L0_m=L0, zenith_deg=0.0)
    if tel is None:
        tel = skycov.Telescope(diameter_m=D, obstruction=0.0)
    lib = skycov.zernike_covariance(atm, tel, modes, dirs_a, dirs_b, source_height_m=Ha, source_height_b_m=Hb)
    ref = brute_covariance(heights, weights, r0, L0, D, modes, dirs_a, dirs_b, Ha, Hb)
    ref_fine = brute_covariance(heights, weights, r0, L0, D, modes, dirs_a, dirs_b, Ha, Hb, quad=QUAD_FINE)
    var_a = variances(heights, weights, r0, L0, D, modes, Ha)
    var_b = var_a if Hb == Ha else variances(heights, weights, r0, L0, D, modes, Hb)
    na, nb = len(np.reshape(dirs_a, (-1, 2))), len(np.reshape(dirs_b, (-1, 2)))
    assert lib.shape == ref.shape
    quad_err = compare(ref, ref_fine, var_a, var_b, na, nb)
    lib_err = compare(lib, ref_fine, var_a, var_b, na, nb)
    print(f"\n[{name}] brute-force quadrature error (base vs fine) = {quad_err:.2e}, "
          f"library vs brute force = {lib_err:.2e}  (units of sqrt(C_ii C_jj))")
    return lib, ref_fine, quad_err, lib_err


# ---------------------------------------------------------------------------------------------
# 1. pupil transform
# ---------------------------------------------------------------------------------------------
FT_MODES = list(range(2, 12))
FT_D = 8.0
FT_F = np.array([0.0, 0.3, 1.1, 2.5, 4.7, 0.3, 1.1, 2.5, 4.7, 0.7, 3.3, 6.1]) / FT_D   # f·D
FT_PHI = np.array([0.0, 0.3, 0.3, 0.3, 0.3, 1.9, 1.9, 4.0, 4.0, 2.7, 5.5, 0.9])


@pytest.fixture(scope="module")
def grid_transform():
    return grid_ft(FT_MODES, FT_F, FT_PHI, FT_D, n_pix=1024)


def test_zernike_definitions_unit_rms_and_orthogonal():
    """Sanity of the test's own Z_j (j = 2..11): Gram matrix over the unit disk equals the
    identity to 1e-12 (polar Gauss–Legendre × trapezoid quadrature is exact for polynomials)."""
    t, w = np.polynomial.legendre.leggauss(20)
    rho, wr = 0.5 * (t + 1), 0.5 * w
    th = 2 * np.pi * np.arange(32) / 32
    RHO, TH = np.meshgrid(rho, th, indexing="ij")
    wgt = (wr * rho)[:, None] * (2 * np.pi / 32) / np.pi
    Z = np.array([zernike(j, RHO, TH) for j in FT_MODES])
    G = np.einsum("iab,jab,ab->ij", Z, Z, wgt)
    assert np.max(np.abs(G - np.eye(len(FT_MODES)))) < 1e-12
    # orientation: j=2 is 2ρcosθ (x), j=3 is 2ρsinθ (y)
    assert np.allclose(zernike(2, 0.5, 0.0), 1.0) and np.allclose(zernike(3, 0.5, np.pi / 2), 1.0)


def test_library_fourier_transform_vs_grid(grid_transform):
    """skycov.zernike.fourier_transform(j, f, φ, D) vs a direct 2-D transform of Z_j sampled on
    a 1024×1024 pixel grid over the pupil (D = 8 m, j = 2..11, f·D ∈ [0, 6.1], 12 (f, φ) points,
    including f = 0).  Tolerance 1e-3 absolute (|M_j| ≤ ~0.7): the grid's pixelised pupil edge
    converges slowly (~N^(−3/2)); measured ≤ 1.2e-4 at N = 1024."""
    errs = []
    for k, j in enumerate(FT_MODES):
        lib = np.asarray(skycov.zernike.fourier_transform(j, FT_F, FT_PHI, FT_D))
        assert np.all(np.isfinite(lib)), f"non-finite M_{j}: {lib}"
        errs.append(np.max(np.abs(lib - grid_transform[k])))
    print(f"\nmax |M_lib − M_grid| per mode: {np.array2string(np.array(errs), precision=2)}")
    assert max(errs) < 1e-3


def test_noll_analytic_transform_vs_grid(grid_transform):
    """The test's own Noll analytic M_j (used by the brute-force covariance below), including
    the factor (−i)^m (−1)^((n−m)/2) that fixes the sign of odd-parity cross terms, agrees with
    the same grid transform to 1e-3 absolute (measured ≤ 1.2e-4, the grid's own error)."""
    errs = [np.max(np.abs(noll_ft(j, FT_F, FT_PHI, FT_D) - grid_transform[k])) for k, j in enumerate(FT_MODES)]
    print(f"\nmax |M_noll − M_grid| per mode: {np.array2string(np.array(errs), precision=2)}")
    assert max(errs) < 1e-3


# ---------------------------------------------------------------------------------------------
# 2. brute-force covariance, off axis
# ---------------------------------------------------------------------------------------------
def _assert_case(name, *args, **kw):
    lib, ref, quad_err, lib_err = run_case(name, *args, **kw)
    assert quad_err < QUAD_TOL, f"{name}: brute-force quadrature not converged ({quad_err:.2e})"
    assert lib_err < REL_TOL, (f"{name}: library differs from brute force by {lib_err:.3e} of sqrt(C_ii C_jj)\n"
                               f"lib=\n{lib}\nref=\n{ref}")
    return lib, ref


def test_case_a_single_layer_von_karman():
    """(a) One layer at 10 km, L0 = 25 m, r0 = 0.15 m, D = 8 m, modes 2..8, separation
    (30″, 20″) (plus extra direction pairs incl. zero separation and the reversed separation,
    which also checks the direction-major/mode-minor layout).  Every element must agree with the
    2-D (f, φ) brute force to 1e-4·sqrt(C_ii C_jj); the brute force itself is converged to
    < 1e-6 (base vs refined quadrature)."""
    _assert_case("a", [10000.0], [1.0], 0.15, 25.0, 8.0, list(range(2, 9)),
                 [(0.0, 0.0), (30.0, 20.0)], [(30.0, 20.0), (0.0, 0.0), (-12.0, 7.0)])


def test_case_b_three_layers_kolmogorov():
    """(b) Layers at 0, 5 km, 12 km (weights 0.5, 0.3, 0.2), L0 = ∞, r0 = 0.15 m, D = 8 m, modes
    2, 3, 4, 7, 8, separation 60″ along y.  L0 = ∞ makes the tilt integrand ∝ f^(−2/3) at f → 0,
    handled by f = f_c t³.  Tolerance 1e-4·sqrt(C_ii C_jj)."""
    _assert_case("b", [0.0, 5000.0, 12000.0], [0.5, 0.3, 0.2], 0.15, INF, 8.0, [2, 3, 4, 7, 8],
                 [(0.0, 0.0)], [(0.0, 60.0), (0.0, 0.0)])


def test_case_c_eso_median_elt():
    """(c) ESO 35-layer median profile (r0 = 0.157 m, L0 = 25 m) on the ELT (D = 39 m; the
    obstruction plays no role in the covariance, so the brute force uses the full disk), modes
    2, 3, separations 15″, 60″, 120″ at 35° from x.  Tolerance 1e-4·sqrt(C_ii C_jj)."""
    atm = skycov.Atmosphere.eso_median()
    tel = skycov.Telescope.elt()
    ang = math.radians(35.0)
    dirs_b = [(s * math.cos(ang), s * math.sin(ang)) for s in (15.0, 60.0, 120.0)]
    _assert_case("c", atm.heights_m, atm.weights, atm.r0_m, atm.L0_m, tel.diameter_m, [2, 3],
                 [(0.0, 0.0)], dirs_b, atm=atm, tel=tel)


def test_case_d_lgs_both_sides():
    """(d) LGS at 90 km on both sides (cone effect: pupil footprint D(1 − h/H) per layer), layers
    at 0 and 10 km (weights 0.7, 0.3), L0 = 25 m, D = 8 m, modes 2..6, separation 30″ along x.
    Tolerance 1e-4·sqrt(C_ii C_jj), normalised by the LGS on-axis variances."""
    _assert_case("d", [0.0, 10000.0], [0.7, 0.3], 0.15, 25.0, 8.0, [2, 3, 4, 5, 6],
                 [(0.0, 0.0)], [(30.0, 0.0), (0.0, 0.0)], Ha=90e3)


def test_case_e_lgs_ngs_cross():
    """(e) LGS (90 km) on side a, NGS (∞) on side b, same atmosphere as (d), modes 2..6,
    separations 30″ along x and (−10″, 25″), plus zero separation (pure cone-effect
    decorrelation).  Also checks that swapping the sides gives the transposed matrix.
    Tolerance 1e-4·sqrt(C_ii^LGS C_jj^NGS)."""
    dirs_a, dirs_b = [(0.0, 0.0)], [(30.0, 0.0), (-10.0, 25.0), (0.0, 0.0)]
    lib, _ = _assert_case("e", [0.0, 10000.0], [0.7, 0.3], 0.15, 25.0, 8.0, [2, 3, 4, 5, 6],
                          dirs_a, dirs_b, Ha=90e3, Hb=INF)
    atm = skycov.Atmosphere(heights_m=[0.0, 10000.0], weights=[0.7, 0.3], r0_m=0.15, L0_m=25.0)
    tel = skycov.Telescope(8.0, 0.0)
    swapped = skycov.zernike_covariance(atm, tel, [2, 3, 4, 5, 6], dirs_b, dirs_a,
                                        source_height_m=INF, source_height_b_m=90e3)
    assert np.allclose(swapped, lib.T, rtol=0, atol=1e-12 * np.abs(lib).max())


# ---------------------------------------------------------------------------------------------
# 3. spatial-domain sign check
# ---------------------------------------------------------------------------------------------
# Kolmogorov phase structure function coefficient: D_φ(r) = 2 (24/5 Γ(6/5))^(5/6) (r/r0)^(5/3)
# = 6.88388 (r/r0)^(5/3) rad²; the rounded 6.8839 would bias the result by 3e-6 relative.
KOLMO_D = 2.0 * (24.0 / 5.0 * gamma(6.0 / 5.0)) ** (5.0 / 6.0)


def spatial_covariance(modes, D, r0, h, sep_arcsec, n_rho=24, n_theta=64):
    """C_ij = −½ ∫∫ w_i(r) w_j(r') D_φ(r' − r + Δ) d²r d²r', D_φ(r) = 6.88388 (r/r0)^(5/3) rad²
    (L0 = ∞), w_j = Z_j(r/R)/(πR²), evaluated on a coarse polar product grid of the pupil
    (Gauss–Legendre in ρ × midpoint in θ, n_rho × n_theta points on each side).  That grid
    integrates the polynomial weights exactly, so Σ w_j = 0 holds to rounding (the
    structure-function form needs zero-mean weights).  A Cartesian pixel grid was tried first:
    its pixelised edge leaks ~1 % of the (large) tilt variance into tilt×coma, i.e. 7 % of
    sqrt(C_tilt C_coma) at 64×64 pixels; the polar grid converges to ~1e-6.  Result in m² OPD."""
    R = D / 2.0
    t, w = np.polynomial.legendre.leggauss(n_rho)
    rho, w_rho = 0.5 * (t + 1.0), 0.5 * w * 0.5 * (t + 1.0)          # ρ dρ on [0, 1]
    th = 2 * np.pi * (np.arange(n_theta) + 0.5) / n_theta
    RHO, TH = np.meshgrid(rho, th, indexing="ij")
    area_w = (w_rho[:, None] * np.full(n_theta, 2 * np.pi / n_theta)[None, :]).ravel() / np.pi  # d²u/π
    RHO, TH = RHO.ravel(), TH.ravel()
    x, y = R * RHO * np.cos(TH), R * RHO * np.sin(TH)
    wts = np.array([zernike(j, RHO, TH) for j in modes]) * area_w   # = w_j(r) d²r
    assert np.max(np.abs(wts.sum(axis=1))) < 1e-12
    delta = h * np.asarray(sep_arcsec, float) * ARCSEC
    ddx = x[None, :] - x[:, None] + delta[0]          # [r, r'] = r' − r + Δ
    ddy = y[None, :] - y[:, None] + delta[1]
    Dphi = KOLMO_D * (np.hypot(ddx, ddy) / r0) ** (5.0 / 3.0)
    C = -0.5 * wts @ Dphi @ wts.T
    return C * (LAM / (2 * math.pi)) ** 2


@pytest.mark.parametrize("modes, sep, odd_pairs", [
    ([2, 4], (40.0, 0.0), [(0, 1)]),                  # x-tilt × focus, Δ along x
    ([3, 4, 7], (0.0, 40.0), [(0, 1), (1, 2)]),       # y-tilt × focus, focus × y-coma, Δ along y
    ([2, 3, 6], (28.0, 28.0), [(0, 2), (1, 2)]),      # tilts × cos2θ astigmatism, Δ diagonal
])
def test_spatial_domain_sign(modes, sep, odd_pairs):
    """Independent check of the sign convention of the e^{−2πi f·Δ} factor: single Kolmogorov
    layer at 10 km (r0 = 0.15 m, L0 = ∞), D = 8 m, |separation| ≈ 40″ (|Δ| ≈ 1.9 m), computed in
    the spatial domain from the structure function on a coarse 24×64 polar grid.  Under r → −r,
    Z_j → (−1)^n Z_j, so C_ij(−Δ) = (−1)^(n_i+n_j) C_ij(Δ): pairs with n_i + n_j odd
    (tilt×focus, focus×coma, tilt×astigmatism) flip sign with the sign convention, so a wrong
    sign in the library would flip them.  (Noll j = 8 is the x-coma, cos θ; 3×8 with Δ along y
    vanishes by symmetry, hence 4×7 / 3×4 are used for the y axis.)  Tolerance: 1 % of
    sqrt(C_ii C_jj) for every element (the spatial quadrature is good to ~1e-5); each odd cross term must
    be > 5 % of sqrt(C_ii C_jj) (so the check is meaningful) and have the spatial-domain sign.
    The test's own brute force is held to the same tolerance."""
    D, r0, h = 8.0, 0.15, 10000.0
    atm = skycov.Atmosphere(heights_m=[h], weights=[1.0], r0_m=r0, L0_m=INF)
    tel = skycov.Telescope(D, 0.0)
    lib = skycov.zernike_covariance(atm, tel, modes, [(0.0, 0.0)], [sep])
    lib_rev = skycov.zernike_covariance(atm, tel, modes, [sep], [(0.0, 0.0)])
    ref = brute_covariance([h], [1.0], r0, INF, D, modes, [(0.0, 0.0)], [sep])
    sp = spatial_covariance(modes, D, r0, h, sep)
    var = variances([h], [1.0], r0, INF, D, modes, INF)
    norm = np.sqrt(np.outer(var, var))
    err_lib = np.max(np.abs(lib - sp) / norm)
    err_ref = np.max(np.abs(ref - sp) / norm)
    print(f"\nmodes {modes} sep {sep}:\nspatial C/sqrt(CiiCjj) =\n{np.array2string(sp / norm, precision=4)}\n"
          f"library C/sqrt(CiiCjj) =\n{np.array2string(lib / norm, precision=4)}\n"
          f"max |lib − spatial| = {err_lib:.2e}, max |brute − spatial| = {err_ref:.2e}")
    for i, j in odd_pairs:
        for a, b in ((i, j), (j, i)):
            assert abs(sp[a, b]) / norm[a, b] > 0.05, f"odd pair ({modes[a]},{modes[b]}) too small to test"
            assert np.sign(lib[a, b]) == np.sign(sp[a, b]), (
                f"sign of C[{modes[a]},{modes[b]}]: library {lib[a, b]:.4e}, spatial {sp[a, b]:.4e}")
        # the pair is antisymmetric: C_ij(Δ) = −C_ji(Δ)
        assert np.sign(sp[i, j]) == -np.sign(sp[j, i])
    assert err_ref < 0.01
    assert err_lib < 0.01
    # reversing the separation gives the transpose (C(−Δ) = C(Δ)ᵀ)
    assert np.allclose(lib_rev, lib.T, rtol=0, atol=1e-12 * np.abs(lib).max())
