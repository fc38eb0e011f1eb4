"""The telescope pupil: bad values raise ValueError naming the field."""

import math

import pytest

import skycov


@pytest.mark.parametrize("field, value", [("diameter_m", 0.0), ("diameter_m", math.nan), ("obstruction", 1.0),
                                          ("obstruction", -0.1)])
def test_telescope_rejects(field, value):
    kw = dict(dict(diameter_m=39.0, obstruction=0.28), **{field: value})
    with pytest.raises(ValueError, match=field):
        skycov.Telescope(**kw)


def test_elt_preset_and_pickle():
    """The ELT preset is D = 39 m, obstruction 0.28 (data/elt_harmoni_parameters.csv) and
    survives pickling (Dask workers) exactly."""
    import pickle

    t = skycov.Telescope.elt()
    assert (t.diameter_m, t.obstruction) == (39.0, 0.28)
    back = pickle.loads(pickle.dumps(t))
    assert (back.diameter_m, back.obstruction) == (39.0, 0.28)
