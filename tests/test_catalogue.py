"""Real catalogues: formats, column mapping, projection, bad rows, model samples."""

import math

import numpy as np
import pytest
from astropy.table import Table

from skycov import Catalogue, coverage


def _twomass(n=40, seed=0, ra0=150.0, dec0=2.0):
    rng = np.random.default_rng(seed)
    r = 70 * np.sqrt(rng.uniform(0, 1, n)) / 3600.0
    th = rng.uniform(0, 2 * np.pi, n)
    ra = ra0 + r * np.cos(th) / math.cos(math.radians(dec0))
    dec = dec0 + r * np.sin(th)
    h = rng.uniform(13, 20, n)
    return Table({"ra": ra, "dec": dec, "j_m": h + 0.5, "h_m": h, "k_m": h - 0.1})


@pytest.mark.parametrize("suffix, fmt", [(".fits", None), (".vot", None), (".ecsv", None), (".csv", None),
                                         (".parquet", None)])
def test_every_format_reads_to_the_same_coverage(harmoni, tmp_path, suffix, fmt):
    """FITS, VOTable, ECSV, CSV and parquet exports of the same 2MASS-like list give the same
    field (1e-9: CSV keeps ~15 digits)."""
    t = _twomass()
    p = tmp_path / f"cat{suffix}"
    if suffix == ".parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq

        pq.write_table(pa.table({c: t[c].data for c in t.colnames}), p)
    else:
        t.write(p, format={"fits": "fits", ".vot": "votable", ".ecsv": "ascii.ecsv",
                           ".csv": "ascii.csv"}.get(suffix.lstrip(".") if suffix == ".fits" else suffix))
    cat = Catalogue.read(p, preset="2mass")
    assert cat.report["rows"] == 40 and cat.report["dropped_bad_position"] == 0
    r = coverage.run_coverage(harmoni, catalogue=cat, pointings=[(150.0, 2.0)])
    ref = coverage.run_coverage(harmoni, catalogue=Catalogue(t["ra"], t["dec"], {"J": t["j_m"], "H": t["h_m"],
                                                                                  "K": t["k_m"]}),
                                pointings=[(150.0, 2.0)])
    assert r.fields["jitter_mas"][0].as_py() == pytest.approx(ref.fields["jitter_mas"][0].as_py(), rel=1e-9)
    assert r.fields["n_stars"][0].as_py() == ref.fields["n_stars"][0].as_py() > 0


def test_gnomonic_projection():
    """A star 30'' north of the pointing lands at (0, 30); one 40'' east along the same
    declination circle at x = 40'' and y = x² tan(δ0)/2 (a small circle is not a great circle:
    0.0039'' at δ0 = 45°), to 1e-6 arcsec (higher orders ~1e-8 relative)."""
    dec0 = 45.0
    cat = Catalogue([10.0, 10.0 + 40 / 3600 / math.cos(math.radians(dec0))], [dec0 + 30 / 3600, dec0],
                    {"H": [15.0, 15.0]})
    x, y, _ = cat.stars_around((10.0, dec0), 60.0)
    x_rad = 40.0 / 206264.80624709636
    np.testing.assert_allclose(x, [0.0, 40.0], atol=1e-6)
    np.testing.assert_allclose(y, [30.0, 0.5 * x_rad**2 * math.tan(math.radians(dec0)) * 206264.80624709636],
                               atol=1e-6)


def test_bad_rows_are_counted_not_used(harmoni, tmp_path):
    """A NaN position drops its row (counted); a NaN or absurd H counts as absent and the star is
    dropped from the run (counted per band); missing or non-numeric columns are clear errors."""
    t = _twomass(20)
    t["ra"][0] = np.nan
    t["h_m"][1] = np.nan
    t["h_m"][2] = 99.0
    p = tmp_path / "bad.ecsv"
    t.write(p)
    cat = Catalogue.read(p, preset="2mass")
    assert cat.report["dropped_bad_position"] == 1 and cat.report["absent_magnitudes"]["H"] == 2
    r = coverage.run_coverage(harmoni, catalogue=cat, pointings=[(150.0, 2.0)])
    assert r.dropped["H"] == 2
    t2 = Table({"ra": [1.0], "dec": [2.0], "hmag": [15.0]})
    t2.write(tmp_path / "other.ecsv")
    with pytest.raises(ValueError, match="h_m"):
        Catalogue.read(tmp_path / "other.ecsv", preset="2mass")
    ok = Catalogue.read(tmp_path / "other.ecsv", columns={"ra": "ra", "dec": "dec", "mag_H": "hmag"})
    assert len(ok) == 1
    t3 = Table({"ra": [1.0], "dec": [2.0], "h_m": ["bright"]})
    t3.write(tmp_path / "text.ecsv")
    with pytest.raises(ValueError, match="not numeric"):
        Catalogue.read(tmp_path / "text.ecsv", preset="2mass")
    with pytest.raises(ValueError, match="no such file"):
        Catalogue.read(tmp_path / "missing.fits")


def test_besancon_and_trilegal_presets(harmoni, tmp_path):
    """Besançon: magnitudes from V and the colours (K = V − (V−K), H = K + (H−K), J = H + (J−H));
    TRILEGAL (no positions): a magnitude sample over area_deg2 whose random fields hold on
    average len·field area/area stars (4 standard errors)."""
    b = Table({"l": [10.0], "b": [60.0], "V": [18.0], "V-K": [2.0], "H-K": [0.1], "J-H": [0.5], "V-I": [0.9]})
    b.write(tmp_path / "bes.fits")
    cat = Catalogue.read(tmp_path / "bes.fits", preset="besancon")
    assert cat.frame == "galactic"
    assert cat.mags["K"][0] == pytest.approx(16.0) and cat.mags["H"][0] == pytest.approx(16.1)
    assert cat.mags["J"][0] == pytest.approx(16.6) and cat.mags["I"][0] == pytest.approx(17.1)
    rng = np.random.default_rng(3)
    n = 5000
    h = rng.uniform(12, 21, n)
    Table({"J": h + 0.5, "H": h, "Ks": h - 0.1}).write(tmp_path / "tri.csv", format="ascii.csv")
    sample = Catalogue.read(tmp_path / "tri.csv", preset="trilegal", area_deg2=1.0)
    r = coverage.run_coverage(harmoni, n_fields=4000, catalogue=sample, seed=2, chunk_size=2000)
    lam = n * math.pi * 60.0**2 / 3600.0**2
    mean = float(np.mean(r.fields["n_stars"].to_numpy()))
    assert abs(mean - lam) < 4 * math.sqrt(lam / 4000) + 0.05  # keep-out merging removes a few
    with pytest.raises(ValueError, match="area_deg2"):
        Catalogue.read(tmp_path / "tri.csv", preset="trilegal")
