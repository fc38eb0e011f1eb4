"""reconstruction.tomography = "exact_chosen": the asterism search ranks a field's asterisms with
the horizon bookkeeping and reports its chosen asterism's budget booked exactly
(docs/validation.md §Loop horizon)."""

import numpy as np
import pyarrow as pa
import pytest

import skycov
from skycov.asterism import kernel_stars, stars_from
from skycov.coverage.evaluate import TERMS

N_FIELDS = 40


def _fields(system, n=N_FIELDS, seed=3):
    """n fields of 6 stars (H 12–19, uniform in the 60″ field), CSR over the fields."""
    rng = np.random.default_rng(seed)
    k = 6 * n
    r = 60 * np.sqrt(rng.uniform(0, 1, k))
    th = rng.uniform(0, 2 * np.pi, k)
    tbl = pa.table({"x_arcsec": r * np.cos(th), "y_arcsec": r * np.sin(th), "mag_H": rng.uniform(12.0, 19.0, k)})
    return kernel_stars(system, *stars_from(tbl)), np.arange(0, k + 1, 6, dtype=np.int64)


def _search(system, arrays, off):
    # no keep-out merging (keep-out 0): the batch kernel below sees the same stars
    return system.prepared().core.search_fields(arrays, off, (0.0, 0.0), 0.0, 8, 2)


@pytest.fixture(scope="module")
def systems(harmoni_preset):
    # the three differ in the reconstruction only: one Fourier spot table for all
    # (skycov.system.table_cache); "horizon" is the preset's own, so the session's prepared
    # preset (tests/conftest.py) is that system
    base = harmoni_preset
    assert base.reconstruction == skycov.Reconstruction(tomography="horizon")
    return {"horizon": base, **{t: base.with_(reconstruction=skycov.Reconstruction(tomography=t))
                                for t in ("exact_chosen", "exact")}}


def test_the_reported_budget_is_the_exact_one_of_the_horizon_searchs_choice(systems):
    """HARMONI preset, 40 fields of 6 stars (seed 3). (1) The chosen asterism of "exact_chosen" is
    the horizon search's (the plain "horizon" system's choice, field by field). (2) Its reported
    terms equal those of the exact option's batch kernel on that asterism (stars in the search's
    order), to 1e-9 relative: the same exact computation, once inside the search and once
    alone. (3) They are not the horizon's own numbers (the same system's batch kernel, which
    books the horizon): the report moves (on HARMONI by < 0.1 %, docs/validation.md), here by
    more than 1e-7 of the total in some field."""
    arrays, off = _fields(systems["horizon"])
    got = _search(systems["exact_chosen"], arrays, off)
    plain = _search(systems["horizon"], arrays, off)
    np.testing.assert_array_equal(got["best_stars"], plain["best_stars"])
    valid = got["valid"]
    assert valid.sum() >= 20, valid.sum()
    best, n_ngs = got["best_stars"], got["n_ngs"]
    # the chosen asterisms, alone, through the exact option's batch kernel
    idx = np.concatenate([off[f] + best[f, :n_ngs[f]] for f in range(len(n_ngs)) if valid[f]]).astype(np.int64)
    a_off = np.concatenate([[0], np.cumsum(n_ngs[valid])]).astype(np.int64)
    want = systems["exact"].prepared().core.evaluate_batch(arrays, a_off, idx, np.zeros(1), np.zeros(1))
    hor = systems["exact_chosen"].prepared().core.evaluate_batch(arrays, a_off, idx, np.zeros(1), np.zeros(1))
    np.testing.assert_array_equal(got["rate_index"][valid], want["rate_index"])
    moved = 0.0
    for ax in ("x", "y"):
        total = sum(got[f"{k}_{ax}"][valid] for _, k in TERMS)
        for _, k in TERMS:
            g, w = got[f"{k}_{ax}"][valid], want[f"{k}_{ax}"]
            np.testing.assert_allclose(g, w, rtol=0, atol=1e-9 * total.max(), err_msg=f"{k}_{ax}")
        moved = max(moved, np.max(np.abs(total - sum(hor[f"{k}_{ax}"] for _, k in TERMS)) / total))
    assert moved > 1e-7, moved


def test_exact_chosen_needs_tip_and_tilt_only():
    """Like "exact", "exact_chosen" books tip and tilt only: n_modes = 5 is refused by name."""
    with pytest.raises(ValueError, match=r"reconstruction\.tomography.*exact_chosen"):
        skycov.Reconstruction(tomography="exact_chosen", n_modes=5).validate()
    skycov.Reconstruction(tomography="exact_chosen").validate()
