"""Science metrics per field (issue #11): the science PSF (HO residual PSD on axis, tilt kept)
convolved with each field's LO jitter ellipse — the jitter table against direct long exposures and
against the large-jitter closed form, the coverage columns, the coverage against Strehl / EE
thresholds, the [science] section, the migration of parts written before the columns, and the
per-asterism detail table of issue #13 against the search's own best asterism."""

import json
import math

import numpy as np
import pyarrow.parquet as pq
import pytest
import tomllib

import skycov
from skycov import photometry, psf
from skycov.coverage import dataset
from skycov.system.science import ScienceConfig

MAS = math.pi / 180 / 3600e3


@pytest.fixture(scope="module")
def on_axis(harmoni):
    """The HARMONI on-axis residual PSD (the science table's) and the tables."""
    return harmoni.science_table(), harmoni.science_table()


def test_jitter_table_interpolation_against_direct_long_exposures(harmoni, on_axis):
    """The table (bilinear in (σx², σy²) of 1/metric²) against a direct LongExposure with the
    jitter in its OTF at 40 random ellipses over 0–30 mas (8 of them below 3 mas), H and K.
    Measured max errors: 5.5e-5 in Strehl, 2.2e-5 in energy; tolerance 1e-4 / 5e-5 (the brief's
    1e-3 with a margin of 10). Pins the on-axis K Strehl without jitter (0.8390) and its energy in
    the 10 mas spaxel (0.3342), the first node exact."""
    p, tables = on_axis
    rng = np.random.default_rng(11)
    pts = rng.uniform(0.0, 30.0, (40, 2))
    pts[:8] = rng.uniform(0.0, 3.0, (8, 2))
    for band in ("H", "K"):
        lam = photometry.band_wavelength_m(band)
        s_tab, e_tab = tables[band](pts[:, 0], pts[:, 1])
        direct = []
        for sx, sy in pts:
            e = psf.LongExposure(p.psd, p.dk, lam, harmoni.telescope, jitter_mas=(sx, sy))
            direct.append((e.strehl, e.encircled_energy(10.0, "square")))
        direct = np.array(direct)
        assert np.max(np.abs(s_tab - direct[:, 0])) < 1e-4, band
        assert np.max(np.abs(e_tab - direct[:, 1])) < 5e-5, band
    s0, e0 = tables["K"](np.zeros(1), np.zeros(1))
    assert s0[0] == pytest.approx(0.8390, abs=1e-4) and e0[0] == pytest.approx(0.3342, abs=1e-4)


def test_jitter_table_beyond_its_nodes_meets_the_large_jitter_closed_form(harmoni):
    """Beyond the last node (200 mas) the metrics follow the asymptote of a jitter much wider than
    the PSF: the peak of PSF ⊗ Gaussian is the Gaussian's peak density 1/(2π σx σy), so
    Strehl → λ²/(2π σx σy A) with A the annular pupil's area (the diffraction peak is A/λ²), and
    the energy in a square of side a → a²/(2π σx σy). For the diffraction-limited ELT pupil in K at
    (σx, σy) = (1000, 600) mas: Strehl 4.78e-5 (closed form); the table gives 0.980 of it (the
    rule scales the 200 mas node, where the exact value is still 2.0 % below the asymptote: the
    Airy halo's second moment; 1.5 % in H) — tolerance 2.5 %, i.e. 1e-6 absolute; no NaN anywhere
    up to 10⁴ mas."""
    tel = harmoni.telescope
    n, dk = harmoni.psd_grid()["n"], harmoni.psd_grid()["dk"]
    lam = photometry.band_wavelength_m("K")
    e = psf.LongExposure(np.zeros((n, n)), dk, lam, tel)
    table = psf.JitterTable(e, square_mas=10.0)
    sx, sy = 1000.0 * MAS, 600.0 * MAS
    area = math.pi / 4 * tel.diameter_m ** 2 * (1 - tel.obstruction ** 2)
    s_closed = lam ** 2 / (2 * math.pi * sx * sy * area)
    e_closed = (10.0 * MAS) ** 2 / (2 * math.pi * sx * sy)
    s, en = table(np.array([1000.0]), np.array([600.0]))
    assert s_closed == pytest.approx(4.78e-5, rel=1e-2)
    assert s[0] == pytest.approx(s_closed, rel=0.025) and en[0] == pytest.approx(e_closed, rel=0.025)
    assert s[0] / s_closed == pytest.approx(0.980, abs=1e-3)
    big = np.geomspace(1.0, 1e4, 50)
    s, en = table(big, big[::-1])
    assert np.all(np.isfinite(s)) and np.all(np.isfinite(en)) and np.all(s > 0)


def test_coverage_columns_are_the_direct_science_psf_of_each_fields_jitter(harmoni):
    """run_coverage writes strehl_H/K and ee_H/K for every field (invalid ones from their
    open-loop jitter: no NaN); for 12 fields (valid and invalid) they equal a direct LongExposure
    of the on-axis PSD with the field's (jitter_x, jitter_y) within 1e-4 (the interpolation's
    error, test above). The metrics fall as the jitter grows (Spearman ρ < −0.9 against
    jitter_mas over the valid fields)."""
    res = skycov.run_coverage(harmoni, n_fields=600, seed=5, chunk_size=300)
    f = res.fields
    for c in ("strehl_H", "ee_H", "strehl_K", "ee_K"):
        assert c in f.column_names and np.all(np.isfinite(f[c].to_numpy()))
    p = harmoni.science_table()
    valid = f["valid"].to_numpy()
    pick = list(np.flatnonzero(valid)[:9]) + list(np.flatnonzero(~valid)[:3])
    lam = photometry.band_wavelength_m("K")
    for i in pick:
        jx, jy = f["jitter_x_mas"][int(i)].as_py(), f["jitter_y_mas"][int(i)].as_py()
        e = psf.LongExposure(p.psd, p.dk, lam, harmoni.telescope, jitter_mas=(jx, jy))
        assert f["strehl_K"][int(i)].as_py() == pytest.approx(e.strehl, abs=1e-4)
        assert f["ee_K"][int(i)].as_py() == pytest.approx(e.encircled_energy(10.0, "square"), abs=1e-4)
    j = f["jitter_mas"].to_numpy()[valid]
    s = f["strehl_K"].to_numpy()[valid]
    rank = np.corrcoef(np.argsort(np.argsort(j)), np.argsort(np.argsort(s)))[0, 1]
    assert rank < -0.9


def test_coverage_against_strehl_and_ee_thresholds(harmoni):
    """coverage_at_metric = the weighted fraction of fields with metric ≥ threshold, counted here
    independently with numpy; the curve is non-increasing from 1 at threshold 0; the jitter
    metric gives the jitter coverage (≤); bad metric / band are named."""
    res = skycov.run_coverage(harmoni, n_fields=400, seed=2, chunk_size=400)
    s = res.fields["strehl_K"].to_numpy()
    for t in (0.1, 0.3, 0.5):
        assert res.coverage_at_metric("strehl", t, "K") == pytest.approx(np.mean(s >= t), abs=1e-12)
    e = res.fields["ee_H"].to_numpy()
    assert res.coverage_at_metric("ee", 0.2, "H") == pytest.approx(np.mean(e >= 0.2), abs=1e-12)
    assert res.coverage_at_metric("jitter", 2.0) == res.coverage_at(2.0)
    c = res.metric_curve("strehl", "K")
    cov = c["coverage"].to_numpy()
    assert cov[0] == pytest.approx(1.0) and np.all(np.diff(cov) <= 1e-12)
    summ = res.metric_summary("strehl")
    assert summ["band"] == "K" and set(summ["coverage"]) == {0.1, 0.2, 0.3, 0.5, 0.7}
    with pytest.raises(ValueError, match=r"^invalid metric = 'sr': one of jitter, strehl, ee$"):
        res.metric_values("sr")
    with pytest.raises(ValueError, match=r"^invalid band = 'J': a science band of this run: H, K$"):
        res.metric_values("strehl", "J")


def test_science_section_round_trips_and_bad_values_are_named(tmp_path):
    """[science] in the TOML: a non-default section written and read back is the same; a system
    with another spaxel gives another energy (a 20 mas spaxel holds more than a 10 mas one, on
    axis in K: 0.580 vs 0.334 — ordering, and 0.580 as a regression pin at 0.005); bad values
    name the key."""
    s = skycov.System.harmoni_ltao(science=ScienceConfig(bands=("J", "K"), spaxel_mas=20.0))
    s.to_toml(tmp_path / "s.toml")
    t = skycov.System.from_toml(tmp_path / "s.toml")
    assert t.science == ScienceConfig(bands=("J", "K"), spaxel_mas=20.0)
    assert tomllib.loads(s.to_toml())["science"] == {"bands": ["J", "K"], "spaxel_mas": 20.0}
    _, e = t.science_table()["K"](np.zeros(1), np.zeros(1))
    assert e[0] == pytest.approx(0.580, abs=0.005) and e[0] > 0.334
    with pytest.raises(ValueError, match=r"^invalid science\.bands\[1\] = 'Q': one of V, R, I, J, H, K$"):
        ScienceConfig(bands=("H", "Q"))
    with pytest.raises(ValueError, match=r"^invalid science\.bands\[1\] = 'H': each band once$"):
        ScienceConfig(bands=("H", "H"))
    with pytest.raises(ValueError, match=r"^invalid science\.spaxel_mas = 0"):
        ScienceConfig(spaxel_mas=0.0)
    with pytest.raises(ValueError, match=r"^invalid science\.bands = 'K': a list of 1 … 6 bands"):
        ScienceConfig(bands="K")
    doc = tomllib.loads(s.to_toml())
    doc["science"]["pixel"] = 3
    with pytest.raises(ValueError, match=r"^invalid science\.pixel = 3: unknown key; allowed: bands, spaxel_mas$"):
        skycov.System.from_dict(doc)


def test_parts_written_before_the_science_columns_are_migrated_on_resume(harmoni, tmp_path):
    """Schema change (docs/coverage.md): a dataset written before [science] and ho.cone existed
    has the same configuration hash (their defaults are left out of it), and its parts, lacking
    the science columns, get them from their own jitter columns when a resume adopts them —
    rewritten in place, equal to a fresh run's to 1e-15, metadata kept."""
    out = tmp_path / "run"
    first = skycov.run_coverage(harmoni, n_fields=300, seed=4, chunk_size=100, out_dir=out)
    marker = json.loads((out / dataset.MARKER).read_text())
    doc = tomllib.loads(marker["system_toml"])
    del doc["science"], doc["ho"]["cone"]
    import tomli_w

    old = dict(marker, system_toml=tomli_w.dumps(doc))
    assert dataset.config_hash(old) == dataset.config_hash(marker)
    assert dataset.config_hash(dict(marker, system_toml=marker["system_toml"].replace(
        'spaxel_mas = 10.0', 'spaxel_mas = 20.0'))) != dataset.config_hash(marker)
    parts = sorted((out / "fields").glob("part-*.parquet"))
    for p in parts:
        t = pq.read_table(p)
        pq.write_table(t.drop_columns(["strehl_H", "ee_H", "strehl_K", "ee_K"]).replace_schema_metadata(
            t.schema.metadata), p)
    again = skycov.run_coverage(harmoni, n_fields=300, seed=4, chunk_size=100, out_dir=out)
    for c in ("strehl_H", "ee_H", "strehl_K", "ee_K"):
        np.testing.assert_allclose(again.fields[c].to_numpy(), first.fields[c].to_numpy(), rtol=0, atol=1e-15)
    for p in parts:
        sch = pq.read_schema(p)
        assert "strehl_K" in sch.names and dataset.HASH_KEY in sch.metadata


def test_detail_table_holds_every_asterism_and_its_best_is_the_fields_result(harmoni, tmp_path):
    """Issue #13: for the first 150 fields, every asterism the search enumerates — Σ_k C(n_cand, k)
    rows per field with n_cand = min(8, n_usable) (closed form of the enumeration) — and the row
    marked chosen is the field's best asterism: same stars, same jitter to 1e-12, one per valid
    field. A row of a field without keep-out merging equals evaluate_asterisms on the raw stars
    (1e-12). Written per chunk into out_dir/details/ and read back on resume identically."""
    out = tmp_path / "run"
    res = skycov.run_coverage(harmoni, n_fields=400, seed=9, chunk_size=100, out_dir=out, detail_fields=150,
                              details=True)
    d, f = res.details, res.fields
    assert sorted(p.name for p in (out / "details").glob("part-*")) == ["part-000000.parquet", "part-000001.parquet"]
    fid = d["field_id"].to_numpy()
    assert fid.max() < 150
    for i in range(150):
        row = f.slice(i, 1)
        n_cand = min(8, row["n_usable"][0].as_py())
        want = sum(math.comb(n_cand, k) for k in range(1, 4))
        assert int(np.sum(fid == i)) == want, i
    chosen = d.filter(d["chosen"])
    valid = f["valid"].to_numpy()[:150]
    assert chosen.num_rows == int(valid.sum())
    for r in chosen.to_pylist():
        fr = f.slice(r["field_id"], 1).to_pylist()[0]
        assert sorted(r["star_ids"]) == sorted(fr["best_star_ids"])
        assert abs(r["jitter_mas"] - fr["jitter_mas"]) < 1e-12
        assert abs(r["jitter_x_mas"] - fr["jitter_x_mas"]) < 1e-12
    # one field with several stars and no merging: rows against the public batch evaluation
    stars = pq.read_table(out / "stars" / "part-000000.parquet")
    for r in chosen.to_pylist():
        st = stars.filter(np.asarray(stars["field_id"].to_numpy() == r["field_id"]))
        if st.num_rows < 3 or f.slice(r["field_id"], 1)["n_stars"][0].as_py() != st.num_rows:
            continue
        rows = d.filter(np.asarray(fid == r["field_id"])).to_pylist()
        pos = {int(s): k for k, s in enumerate(st["star_id"].to_pylist())}
        batch = skycov.evaluate_asterisms(harmoni, st, [[pos[s] for s in row["star_ids"]] for row in rows])
        np.testing.assert_allclose(batch["jitter_mas"].to_numpy(), [row["jitter_mas"] for row in rows],
                                   rtol=0, atol=1e-12)
        break
    else:
        pytest.fail("no field with ≥ 3 unmerged stars among the first 150")
    again = skycov.run_coverage(harmoni, n_fields=400, seed=9, chunk_size=100, out_dir=out, detail_fields=150,
                                details=True)
    assert again.details.equals(d)


def test_detail_fields_bad_values_are_named(harmoni):
    """detail_fields: a whole number ≥ 0 or a list of this run's field ids."""
    with pytest.raises(ValueError, match=r"^invalid detail_fields\[1\] = 50: a field id 0 … 9 of this run"):
        skycov.run_coverage(harmoni, n_fields=10, detail_fields=[1, 50])
    with pytest.raises(ValueError, match=r"^invalid detail_fields = 'all': K \(the first K fields\)"):
        skycov.run_coverage(harmoni, n_fields=10, detail_fields="all")
    res = skycov.run_coverage(harmoni, n_fields=10, seed=1, detail_fields=[7, 3, 3])
    assert set(res.details["field_id"].to_pylist()) <= {3, 7}


def test_evaluate_asterism_science_is_the_direct_psf_and_off_axis_uses_its_direction(harmoni):
    """AsterismResult.science {band: strehl, ee, fwhm_mas}: on axis a direct long exposure with
    the asterism's jitter (exact, 1e-12); seen from a science target 30″ off axis the PSD of that
    direction (anisoplanatism: the K Strehl drops, pinned 0.80 → below 0.5), and the batch's
    interpolated columns agree with the direct value within 1e-4; a result pickles with its
    metrics."""
    stars = [(10.0, 5.0, {"H": 15.0, "J": 15.5, "K": 14.8}), (-20.0, 12.0, {"H": 16.0, "J": 16.4, "K": 15.9})]
    r = skycov.evaluate_asterism(harmoni, stars)
    p = harmoni.science_table()
    e = psf.LongExposure(p.psd, p.dk, photometry.band_wavelength_m("K"), harmoni.telescope,
                         jitter_mas=(r.jitter_x_mas, r.jitter_y_mas))
    assert r.science["K"]["strehl"] == pytest.approx(e.strehl, abs=1e-12)
    assert r.science["K"]["fwhm_mas"] == pytest.approx(e.fwhm_mas, abs=1e-12)
    # pinned: 0.80 with the 1.12 mas per-axis jitter, the residual floor's 1.07 mas included
    assert r.science["K"]["strehl"] == pytest.approx(0.80, abs=0.01)
    import pickle

    assert pickle.loads(pickle.dumps(r)).science == r.science  # pickled with its metrics computed
    off = skycov.evaluate_asterism(harmoni, stars, science=(30.0, 0.0))
    assert off.science["K"]["strehl"] < 0.5
    b = skycov.evaluate_asterisms(harmoni, stars, [[0, 1]], science=(30.0, 0.0))
    assert b["strehl_K"][0].as_py() == pytest.approx(off.science["K"]["strehl"], abs=1e-4)
    assert (30.0, 0.0) in harmoni._science_tables and next(iter(harmoni._science_tables)) == (0.0, 0.0)


def test_detail_table_honours_the_pickoff_limits(harmoni_preset):
    """With the preset's two arms at ≥ 5″ the detail table holds exactly the asterisms the core
    search may evaluate: none of 3 stars, none with a pair closer than 5″ (here two bright stars
    3″ apart, beyond the 2″ keep-out, so not merged): 4 singles + the 6 pairs − the close one = 9
    rows; and its chosen row is the field's result (the core search) to 1e-12."""
    import pyarrow as pa

    from skycov import starfield
    from skycov.coverage import evaluate

    s = harmoni_preset  # System.harmoni_ltao(), prepared once for the session
    cols = {"field_id": np.zeros(4, np.uint64), "star_id": np.arange(4, dtype=np.uint32),
            "x_arcsec": np.array([10.0, 13.0, -20.0, 5.0]), "y_arcsec": np.array([0.0, 0.0, 15.0, -30.0])}
    for b in starfield.BANDS_OUT:
        cols[f"mag_{b}"] = np.array([13.0, 13.5, 14.0, 15.0], np.float32)
    t = pa.table(cols).cast(pa.schema([(f.name, f.type) for f in starfield.random_fields(1).schema]))
    d = evaluate.detail_table(s, t, [0], max_ngs=s.pickoff.max_ngs)
    f = evaluate.evaluate_fields(s, t, np.array([0], np.uint64), max_ngs=s.pickoff.max_ngs)
    ids = [sorted(i) for i in d["star_ids"].to_pylist()]
    assert max(len(i) for i in ids) == 2 and [0, 1] not in ids
    assert d.num_rows == 9
    chosen = d.filter(d["chosen"]).to_pylist()
    assert len(chosen) == 1 and abs(chosen[0]["jitter_mas"] - f["jitter_mas"][0].as_py()) < 1e-12


def test_detail_table_uses_the_window_response_of_a_physical_system(harmoni):
    """The detail table evaluates each asterism with every kernel star array: on the physical
    default (the window response, the seventh array) its var_noise equals evaluate_asterisms on
    the same stars (relative 1e-12: both the kernel's batch with the seven arrays), and differs
    from the six-array (analytic) evaluation by more than 5 % on every row (the window holds 64 % of
    a star's light on axis, 7 % at 30″: tests/test_noise_response.py). The table once concatenated
    six arrays only and silently booked the analytic noise."""
    import pyarrow as pa

    from skycov import starfield
    from skycov.asterism import kernel_stars, stars_from
    from skycov.coverage import evaluate
    from skycov.system import physics

    assert physics.noise_model(harmoni) == "physical"
    cols = {"field_id": np.zeros(3, np.uint64), "star_id": np.arange(3, dtype=np.uint32),
            "x_arcsec": np.array([10.0, -20.0, 5.0]), "y_arcsec": np.array([0.0, 15.0, -30.0])}
    for b in starfield.BANDS_OUT:
        cols[f"mag_{b}"] = np.array([13.0, 14.0, 15.0], np.float32)
    t = pa.table(cols).cast(pa.schema([(f.name, f.type) for f in starfield.random_fields(1).schema]))
    d = evaluate.detail_table(harmoni, t, [0], max_ngs=3)
    assert d.num_rows == 7  # 3 singles, 3 pairs, 1 triple: no merging, no separation limit
    asts = d["star_ids"].to_pylist()
    batch = skycov.evaluate_asterisms(harmoni, t, asts)
    np.testing.assert_allclose(d["var_noise"].to_numpy(), batch["var_noise"].to_numpy(), rtol=1e-12, atol=0)
    x, y, mags = stars_from(t)
    arrays = kernel_stars(harmoni, x, y, mags)
    assert len(arrays) == 7
    offsets = np.concatenate([[0], np.cumsum([len(a) for a in asts])]).astype(np.int64)
    idx = np.array([i for a in asts for i in a], dtype=np.int64)
    analytic_core = harmoni.prepared().core.with_noise_model("analytic")  # six arrays: analytic
    b6 = analytic_core.evaluate_batch(arrays[:6], offsets, idx, np.zeros(1), np.zeros(1))
    analytic = 0.5 * (b6["noise_x"] + b6["noise_y"])
    assert np.all(np.abs(d["var_noise"].to_numpy() / analytic - 1.0) > 0.05)
