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


def harmoni_kernel_tests():
    """System.harmoni_ltao() (its residual floor) with the search limits before issue #13."""
    from skycov.system.pickoff import Pickoff

    return skycov.System.harmoni_ltao(pickoff=Pickoff(max_ngs=3, min_separation_arcsec=0.0))


@pytest.fixture(scope="session")
def harmoni():
    """The HARMONI LTAO preset, prepared once for the whole session (seconds); read-only. Its
    search limits are those before issue #13 (asterisms of up to 3 stars, any separation): the
    kernel tests evaluate 3-star asterisms; tests/test_pickoff.py checks the preset's own."""
    s = harmoni_kernel_tests()
    s.prepared()
    return s


@pytest.fixture(scope="session")
def harmoni_preset():
    """System.harmoni_ltao() exactly (its own search limits: 2 stars, 5″ apart), prepared once
    for the whole session (its Fourier spot table is the ``harmoni`` fixture's, shared by
    skycov.system.table_cache; the kernel's preparation, ≈ 7 CPU-s, is its own); read-only. For
    the tests that evaluate the preset as shipped, which each prepared their own copy before."""
    s = skycov.System.harmoni_ltao()
    s.prepared()
    return s
