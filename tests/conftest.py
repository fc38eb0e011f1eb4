import numpy as np
import pytest

import skycov

RAD2_PER_M2 = (2 * np.pi / 500e-9) ** 2  # m² OPD → rad² of phase at 500 nm


@pytest.fixture(scope="session")
def eso():
    return skycov.Atmosphere.eso_median()


@pytest.fixture(scope="session")
def elt():
    return skycov.Telescope.elt()


@pytest.fixture(scope="session")
def harmoni():
    """The HARMONI LTAO preset, prepared once for the whole session (seconds); read-only."""
    s = skycov.System.harmoni_ltao()
    s.prepared()
    return s
