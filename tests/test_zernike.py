"""Zernike helpers and the Bessel functions against scipy."""

import numpy as np
import pytest
from scipy.special import jv

import skycov
from skycov import _core


def test_bessel_against_scipy():
    """J_n(x) for n ≤ 40, x up to 500 against scipy.special.jv: 1e-13 absolute."""
    x = np.concatenate([[0.0, 1e-8], np.geomspace(1e-4, 500, 400)])
    for n in range(0, 41):
        np.testing.assert_allclose(_core.bessel_j(n, x), jv(n, x), rtol=0, atol=1e-13)


def test_noll_mapping():
    assert [skycov.zernike.noll_to_nm(j) for j in (1, 2, 3, 4, 5, 6, 7, 8, 11, 22, 66)] == [
        (0, 0), (1, 1), (1, 1), (2, 0), (2, 2), (2, 2), (3, 1), (3, 1), (4, 0), (6, 0), (10, 10)]
    for j in range(1, 67):
        n, m = skycov.zernike.noll_to_nm(j)
        assert skycov.zernike.nm_to_noll(n, m, sine=(m > 0 and j % 2 == 1)) == j


def test_radial_polynomials():
    rho = np.linspace(0, 1, 11)
    np.testing.assert_allclose(skycov.zernike.radial(4, 0, rho), 6 * rho**4 - 6 * rho**2 + 1, atol=1e-14)
    np.testing.assert_allclose(skycov.zernike.radial(3, 1, rho), 3 * rho**3 - 2 * rho, atol=1e-14)
    with pytest.raises(ValueError, match="m"):
        skycov.zernike.radial(3, 2, rho)


def test_grid_is_orthonormal_up_to_j66():
    """On a 600² grid of the unit disk the modes are orthonormal to ~1e-2 (pixelised edge)."""
    z = skycov.zernike.grid(range(1, 67), 600)
    inside = z[0] != 0
    g = z[:, inside] @ z[:, inside].T / inside.sum()
    assert np.abs(g - np.eye(66)).max() < 2e-2
