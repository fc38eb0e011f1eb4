"""Bad input raises ValueError naming the argument; nothing panics across the boundary."""

import math

import pytest

import skycov

INF = float("inf")
GOOD = dict(heights_m=[0, 1e4], weights=[0.5, 0.5], wind_speed_mps=[5, 20], wind_dir_deg=[0, 90], r0_m=0.15,
            L0_m=25.0, zenith_deg=0.0)


@pytest.mark.parametrize(
    "field, value",
    [
        ("r0_m", -0.1),
        ("r0_m", math.nan),
        ("r0_m", 0.0),
        ("L0_m", -5.0),
        ("L0_m", math.nan),
        ("heights_m", [0, -10]),
        ("heights_m", [0, math.nan]),
        ("weights", [0, 0]),
        ("weights", [0.5, math.nan]),
        ("weights", [1.0]),
        ("wind_speed_mps", [5, -1]),
        ("zenith_deg", 95.0),
        ("heights_m", "abc"),
    ],
)
def test_atmosphere_rejects(field, value):
    kw = dict(GOOD, **{field: value})
    with pytest.raises(ValueError, match=field):
        skycov.Atmosphere(**kw)


def test_infinite_outer_scale_is_allowed():
    assert math.isinf(skycov.Atmosphere(**dict(GOOD, L0_m=INF)).L0_m)


@pytest.mark.parametrize("field, value", [("diameter_m", 0.0), ("diameter_m", math.nan), ("obstruction", 1.0),
                                          ("obstruction", -0.1)])
def test_telescope_rejects(field, value):
    kw = dict(dict(diameter_m=39.0, obstruction=0.28), **{field: value})
    with pytest.raises(ValueError, match=field):
        skycov.Telescope(**kw)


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


def test_slope_matrix_rejects():
    tel = skycov.Telescope.elt()
    for n in (0, -2, 2.5):
        with pytest.raises(ValueError, match="n_subapertures"):
            skycov.slope_matrix(tel, n)
    with pytest.raises(ValueError, match="fill_threshold"):
        skycov.slope_matrix(tel, 4, fill_threshold=1.5)
    with pytest.raises(ValueError, match="modes"):
        skycov.slope_matrix(tel, 4, modes=[0])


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


def test_bundled_profile_names():
    with pytest.raises(ValueError, match="q"):
        skycov.Atmosphere.eso_quartile(5)
    with pytest.raises(ValueError, match="profile"):
        skycov.Atmosphere.harmoni("JQ2")
    with pytest.raises(ValueError, match="profile"):
        skycov.Atmosphere.named("mauna-kea")
