"""Shack-Hartmann Zernike-to-average-slope matrix against closed forms and brute-force
numerical integration written here."""

import numpy as np
import pytest

import skycov


def test_full_aperture_tilt_gain_is_two():
    """γ_T = 2 for a 1×1 sensor (seed eq. 7), with and without obstruction, to 1e-12."""
    for eps in (0.0, 0.28):
        d = skycov.slope_matrix(skycov.Telescope(39, eps), 1, modes=[2, 3])
        np.testing.assert_allclose(d, [[2, 0], [0, 2]], atol=1e-12)


@pytest.mark.parametrize("eps", [0.0, 0.1, 0.28, 0.5])
def test_coma_average_slope(eps):
    """D_x(Z8) = √8 (1 + 3ε²) for N = 1 (divergence theorem on the annulus; 2√2 without
    obstruction), to 1e-12."""
    d = skycov.slope_matrix(skycov.Telescope(39, eps), 1, modes=[8])
    assert d[0, 0] == pytest.approx(np.sqrt(8) * (1 + 3 * eps**2), abs=1e-12)
    assert abs(d[1, 0]) < 1e-12


def _brute_force_slopes(sub, n, eps, modes, m=800):
    """Average of ∂Z/∂x, ∂Z/∂y over the illuminated part of one sub-aperture on an m×m
    midpoint grid, derivatives by central differences of Z: accurate to ~1/m at the pupil
    edge, i.e. ≲ 2e-3 of the slope scale."""
    side = 2.0 / n
    x0, y0 = -1 + sub["ix"] * side, -1 + sub["iy"] * side
    u = x0 + (np.arange(m) + 0.5) * side / m
    v = y0 + (np.arange(m) + 0.5) * side / m
    xx, yy = np.meshgrid(u, v)
    r = np.hypot(xx, yy)
    mask = (r <= 1) & (r >= eps)
    h = 1e-6
    out = []
    for j in modes:
        nn, mm = skycov.zernike.noll_to_nm(j)
        def z(x, y, nn=nn, mm=mm, j=j):
            rho, th = np.hypot(x, y), np.arctan2(y, x)
            rad = skycov.zernike.radial(nn, mm, rho.ravel()).reshape(rho.shape)
            if mm == 0:
                return np.sqrt(nn + 1) * rad
            ang = np.cos(mm * th) if j % 2 == 0 else np.sin(mm * th)
            return np.sqrt(2 * (nn + 1)) * rad * ang
        gx = (z(xx + h, yy) - z(xx - h, yy)) / (2 * h)
        gy = (z(xx, yy + h) - z(xx, yy - h)) / (2 * h)
        out.append((gx[mask].mean(), gy[mask].mean(), mask.mean()))
    return out


@pytest.mark.parametrize("n", [2, 4, 10])
def test_vignetted_subapertures_against_numerical_integration(n):
    """Edge (vignetted) sub-apertures of N = 2, 4, 10 with ε = 0.28: slopes of Z2..Z11 and the
    fill fraction against a brute-force grid average, tolerance 5e-3 (grid edge error)."""
    tel = skycov.Telescope(39, 0.28)
    modes = list(range(2, 12))
    d = skycov.slope_matrix(tel, n, modes=modes)
    subs = skycov.valid_subapertures(tel, n)
    nv = len(subs)
    fills = subs["fill"]
    picks = np.argsort(fills)[: min(4, nv)]  # most vignetted ones
    for k in picks:
        bf = _brute_force_slopes(subs[k], n, 0.28, modes)
        for c, (gx, gy, fill) in enumerate(bf):
            assert d[k, c] == pytest.approx(gx, abs=5e-3 * max(1.0, abs(gx)))
            assert d[nv + k, c] == pytest.approx(gy, abs=5e-3 * max(1.0, abs(gy)))
            assert subs["fill"][k] == pytest.approx(fill, abs=3e-3)


def test_valid_subaperture_counts_and_symmetry():
    """Counts are symmetric under the pupil's 4-fold symmetry and the fill threshold acts."""
    tel = skycov.Telescope(39, 0.28)
    for n in (1, 2, 4, 10, 20):
        subs = skycov.valid_subapertures(tel, n, fill_threshold=0.5)
        assert len(subs) % 4 == 0 or n == 1
        assert np.all(subs["fill"] >= 0.5)
        # mirror symmetry x → −x maps the valid set onto itself
        s = {(int(a), int(b)) for a, b in zip(subs["ix"], subs["iy"], strict=True)}
        assert s == {(n - 1 - a, b) for a, b in s}
    assert len(skycov.valid_subapertures(tel, 20, 0.99)) < len(skycov.valid_subapertures(tel, 20, 0.1))


def test_tilt_slopes_uniform_for_every_subaperture():
    """Pure tilt has a uniform gradient: every valid sub-aperture sees exactly γ = 2."""
    d = skycov.slope_matrix(skycov.Telescope(39, 0.28), 20, modes=[2, 3])
    nv = d.shape[0] // 2
    np.testing.assert_allclose(d[:nv, 0], 2.0, atol=1e-12)
    np.testing.assert_allclose(d[nv:, 1], 2.0, atol=1e-12)
    np.testing.assert_allclose(d[:nv, 1], 0.0, atol=1e-12)


def test_slope_matrix_rejects():
    tel = skycov.Telescope.elt()
    for n in (0, -2, 2.5):
        with pytest.raises(ValueError, match="n_subapertures"):
            skycov.slope_matrix(tel, n)
    with pytest.raises(ValueError, match="fill_threshold"):
        skycov.slope_matrix(tel, 4, fill_threshold=1.5)
    with pytest.raises(ValueError, match="modes"):
        skycov.slope_matrix(tel, 4, modes=[0])
