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


#: The sections the Fourier spot table (skycov.system.fourier_spot.tabulate: the HO residual PSDs,
#: the sub-aperture images, the physical window response) and the on-axis science table are
#: computed from: a copy that keeps them all can take its source's tables instead of recomputing
#: them (~10 CPU-s for HARMONI's physical spot).
SPOT_SECTIONS = ("atmosphere", "telescope", "ho", "lowfs", "spot", "field_radius_arcsec", "dm_pitch_m")


def with_shared_tables(source, **changes):
    """``source.with_(**changes)`` holding ``source``'s Fourier spot and on-axis science tables
    (computed once, on ``source``) when ``changes`` leave every section they depend on as it is
    (SPOT_SECTIONS; the science table also ``science``): for tests of what the changed sections do
    (reconstruction, loop, pick-off), which do not need a fresh table. A change of one of those
    sections is refused, so a test cannot share a table that does not belong to its system."""
    touched = sorted(set(changes) & {*SPOT_SECTIONS, "science"})
    if touched:
        raise ValueError(f"with_shared_tables: {touched} change the spot or science table; use with_")
    derived = source.with_(**changes)
    if source.spot.model == "fourier":
        derived._spot_table = source.spot_table()  # before the science table, which takes its PSD
    derived._science_tables = {(0.0, 0.0): source.science_table()}
    return derived
