"""Bad input to the covariance evaluators raises ValueError naming the argument; nothing panics
across the boundary."""

import math

import pytest

import skycov

INF = float("inf")


def test_covariance_rejects_bad_modes_directions_heights(eso, elt):
    with pytest.raises(ValueError, match="modes"):
        skycov.zernike_covariance(eso, elt, [0, 2], [(0, 0)], [(0, 0)])
    with pytest.raises(ValueError, match="modes"):
        skycov.zernike_covariance(eso, elt, [-3], [(0, 0)], [(0, 0)])
    with pytest.raises(ValueError, match="modes"):
        skycov.zernike_covariance(eso, elt, [], [(0, 0)], [(0, 0)])
    with pytest.raises(ValueError, match="modes"):
        skycov.zernike_covariance(eso, elt, [500], [(0, 0)], [(0, 0)])
    with pytest.raises(ValueError, match="piston"):
        skycov.zernike_covariance(eso.with_(L0_m=INF), elt, [1], [(0, 0)], [(0, 0)])
    with pytest.raises(ValueError, match="directions_b"):
        skycov.zernike_covariance(eso, elt, [2], [(0, 0)], [(math.nan, 0)])
    with pytest.raises(ValueError, match="directions_a"):
        skycov.zernike_covariance(eso, elt, [2], [(0, 0, 1)], [(0, 0)])
    with pytest.raises(ValueError, match="source_height_m"):
        skycov.zernike_covariance(eso, elt, [2], [(0, 0)], [(0, 0)], source_height_m=-1.0)
    with pytest.raises(ValueError, match="source_height_m"):
        skycov.zernike_covariance(eso, elt, [2], [(0, 0)], [(0, 0)], source_height_m=10e3)  # below top layer
    with pytest.raises(ValueError, match="method"):
        skycov.zernike_covariance(eso, elt, [2], [(0, 0)], [(0, 0)], method="fast")


def test_piston_allowed_with_finite_outer_scale(eso, elt):
    c = skycov.zernike_covariance(eso, elt, [1], [(0, 0)], [(0, 0)])
    assert c[0, 0] > 0 and math.isfinite(c[0, 0])


def test_table_rejects(eso, elt):
    with pytest.raises(ValueError, match="max_separation_arcsec"):
        skycov.CovarianceTable(eso, elt, [2, 3], max_separation_arcsec=-1)
    with pytest.raises(ValueError, match="n_nodes"):
        skycov.CovarianceTable(eso, elt, [2, 3], n_nodes=1)
    t = skycov.CovarianceTable(eso, elt, [2, 3], max_separation_arcsec=30)
    with pytest.raises(ValueError, match="dy_arcsec"):
        t.blocks([1.0, 2.0], [1.0])
    with pytest.raises(ValueError, match="separation"):
        t.blocks([math.nan], [0.0])
