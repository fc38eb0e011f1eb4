"""Tabulated covariance path against the exact path (one definition, two evaluators)."""

import numpy as np
import pytest

import skycov


def _relative_error(table_blocks, exact_blocks, var):
    scale = np.sqrt(np.outer(var, var))
    return np.max(np.abs(table_blocks - exact_blocks) / scale)


@pytest.mark.parametrize("modes", [[2, 3], list(range(2, 22))])
def test_table_matches_exact_over_technical_field(eso, elt, modes):
    """ESO 35-layer median profile on the ELT: error ≤ 1e-4 of √(C_ii C_jj) (issue bound)
    for random separation vectors up to 3 arcmin, including 0 and the table's edge."""
    table = skycov.CovarianceTable(eso, elt, modes, max_separation_arcsec=180.0)
    rng = np.random.default_rng(1)
    n = 12 if len(modes) > 2 else 40
    s = np.concatenate([[0.0, 180.0, 1e-3], rng.uniform(0, 180, n)])
    ang = rng.uniform(0, 2 * np.pi, s.size)
    dx, dy = s * np.cos(ang), s * np.sin(ang)
    blocks = table.blocks(dx, dy)
    var = np.diag(skycov.zernike_covariance(eso, elt, modes, [(0, 0)], [(0, 0)]))
    worst = 0.0
    for k in range(s.size):
        exact = skycov.zernike_covariance(eso, elt, modes, [(0, 0)], [(dx[k], dy[k])])
        worst = max(worst, _relative_error(blocks[k], exact, var))
    assert worst <= 1e-4, worst


def test_table_matrix_layout_matches_exact(eso, elt):
    """CovarianceTable.matrix has the exact path's layout (direction-major, mode-minor)."""
    a = [(0.0, 0.0), (20.0, -10.0)]
    b = [(30.0, 0.0), (0.0, 45.0), (-50.0, 5.0)]
    t = skycov.CovarianceTable(eso, elt, [2, 3, 4], max_separation_arcsec=120)
    exact = skycov.zernike_covariance(eso, elt, [2, 3, 4], a, b)
    tab = t.matrix(a, b)
    assert tab.shape == exact.shape == (6, 9)
    np.testing.assert_allclose(tab, exact, rtol=0, atol=1e-4 * np.abs(exact).max())
    via = skycov.zernike_covariance(eso, elt, [2, 3, 4], a, b, method="table")
    np.testing.assert_allclose(via, exact, rtol=0, atol=1e-4 * np.abs(exact).max())


def test_table_lgs_matches_exact(elt):
    """Laser-star table (H = 90 km both sides, and LGS–NGS cross) against the exact path."""
    atm = skycov.Atmosphere.harmoni_jq1()
    for hb in (90e3, float("inf")):
        t = skycov.CovarianceTable(atm, elt, [2, 3, 4, 5, 6], max_separation_arcsec=150,
                                   source_height_m=90e3, source_height_b_m=hb)
        var = np.diag(skycov.zernike_covariance(atm, elt, [2, 3, 4, 5, 6], [(0, 0)], [(0, 0)],
                                                source_height_m=90e3, source_height_b_m=hb))
        for sep in [(0, 0), (34, 0), (60, 80), (-100, 40)]:
            exact = skycov.zernike_covariance(atm, elt, [2, 3, 4, 5, 6], [(0, 0)], [sep],
                                              source_height_m=90e3, source_height_b_m=hb)
            got = t.blocks([sep[0]], [sep[1]])[0]
            scale = np.sqrt(np.abs(np.outer(var, var)))
            assert np.max(np.abs(got - exact) / scale) < 1e-4


def test_table_refuses_separations_beyond_its_range(eso, elt):
    t = skycov.CovarianceTable(eso, elt, [2, 3], max_separation_arcsec=60)
    with pytest.raises(ValueError, match="max_separation_arcsec"):
        t.blocks([70.0], [0.0])
