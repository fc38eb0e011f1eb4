"""``skycov coverage``: the coverage command, its dataset and its errors."""

import math
import re
import time

import pytest

import skycov
from skycov.cli import main


def test_coverage_command_writes_a_readable_dataset(capsys, tmp_path, harmoni):
    """`skycov coverage` prints the coverage table and writes the parquet dataset (readable by
    pyarrow and pandas as one table) and coverage.png; --catalogue with --pointing evaluates a
    real star list. Pinned: the one catalogue field's median jitter (printed to 0.01 mas)
    equals the best of the three asterisms of its two stars evaluated one by one through the
    API, their positions projected by hand (small-angle gnomonic: x = Δα cos δ, y = Δδ;
    < 1e-6 arcsec off here); tolerance ±0.006 mas for the printed rounding."""
    import pyarrow.parquet as pq

    out = tmp_path / "run"
    assert main(["coverage", "--fields", "3000", "--chunk", "1000", "--out", str(out), "--no-progress"]) == 0
    text = capsys.readouterr().out
    for s in ("coverage (jitter <= threshold", "median jitter", "seed Fig. 11 style"):
        assert s in text
    t = pq.read_table(out / "fields")
    assert t.num_rows == 3000 and "jitter_mas" in t.column_names
    assert (out / "coverage.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    from astropy.table import Table

    Table({"ra": [150.0, 150.005], "dec": [2.0, 2.004], "j_m": [15.5, 16.4], "h_m": [15.0, 16.0],
           "k_m": [14.9, 15.9]}).write(tmp_path / "cat.fits")
    assert main(["coverage", "--catalogue", str(tmp_path / "cat.fits"), "--preset", "2mass",
                 "--pointing", "150.0,2.0", "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "catalogue cat.fits: 2 rows" in text
    median = float(re.search(r"median jitter ([\d.]+) mas", text).group(1))
    cd = math.cos(math.radians(2.0))
    s1 = (0.0, 0.0, {"J": 15.5, "H": 15.0, "K": 14.9})
    s2 = (0.005 * cd * 3600.0, 0.004 * 3600.0, {"J": 16.4, "H": 16.0, "K": 15.9})
    best = min(skycov.evaluate_asterism(harmoni, a).jitter_mas for a in ([s1], [s2], [s1, s2]))
    assert median == pytest.approx(best, abs=0.006)




@pytest.mark.parametrize("pointing, allowed", [
    ("1", "LON,LAT: two numbers in degrees, e.g. 150.0,2.0"),
    ("1,2,3", "LON,LAT: two numbers in degrees, e.g. 150.0,2.0"),
    ("a,b", "LON,LAT: two numbers in degrees, e.g. 150.0,2.0"),
])
def test_bad_pointing_is_a_clear_error(capsys, pointing, allowed):
    assert main(["coverage", "--pointing", pointing, "--no-progress"]) == 2
    assert capsys.readouterr().err.strip() == f"skycov coverage: error: invalid --pointing = {pointing!r}: {allowed}"


def test_pointing_without_a_catalogue_is_refused(capsys):
    assert main(["coverage", "--pointing", "150,2", "--no-progress"]) == 2
    assert capsys.readouterr().err.strip() == ("skycov coverage: error: invalid --pointing = '150,2': only with "
                                               "--catalogue (a star list with positions)")


def test_details_without_out_is_refused(capsys):
    assert main(["coverage", "--details", "--no-progress"]) == 2
    assert capsys.readouterr().err.strip() == ("skycov coverage: error: invalid --details = True: only with --out "
                                               "(the star tables are written into the dataset)")


def test_out_at_an_existing_file_or_unwritable_place(capsys, tmp_path):
    f = tmp_path / "run.parquet"
    f.write_text("")
    assert main(["coverage", "--out", str(f), "--no-progress"]) == 2
    assert capsys.readouterr().err.strip() == (
        f"skycov coverage: error: invalid --out = {str(f)!r}: an existing file; give a directory "
        "(it is created if missing)")
    under = f / "sub"
    assert main(["coverage", "--out", str(under), "--no-progress"]) == 2
    assert capsys.readouterr().err.strip() == (
        f"skycov coverage: error: invalid --out = {str(under)!r}: cannot create the directory (Not a directory)")


def test_unreachable_scheduler_is_a_named_error_within_the_timeout(capsys):
    """Nothing listens on port 9 (discard) of this host: a named error after at most the 10 s
    timeout (+ import and connection set-up), not a 30 s hang and a traceback."""
    pytest.importorskip("distributed")
    t0 = time.perf_counter()
    assert main(["coverage", "--scheduler", "tcp://127.0.0.1:9", "--fields", "10", "--no-progress"]) == 2
    assert time.perf_counter() - t0 < 25.0
    err = capsys.readouterr().err.strip()
    assert err.startswith("skycov coverage: error: invalid --scheduler = 'tcp://127.0.0.1:9': no dask scheduler "
                          "answered there within 10 s (")
    assert err.endswith("give the address a running scheduler prints, e.g. tcp://host:8786")


def test_coverage_command_by_strehl_with_details(capsys, tmp_path):
    """`--metric strehl --band K` prints the coverage against Strehl thresholds (≥ 0.1 … 0.7), each
    value the fraction of the dataset's fields with strehl_K ≥ t (recounted here from the parquet,
    to the printed 0.1 %); `--detail-fields 20` writes the per-asterism table of fields 0 … 19
    whose chosen rows are the fields' best (jitter equal to 1e-12)."""
    import numpy as np
    import pyarrow.parquet as pq

    out = tmp_path / "run"
    assert main(["coverage", "--fields", "800", "--chunk", "400", "--out", str(out), "--metric", "strehl",
                 "--band", "K", "--detail-fields", "20", "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "coverage (Strehl in K >= threshold" in text and "per-asterism details:" in text
    f = pq.read_table(out / "fields").sort_by("field_id")
    s = f["strehl_K"].to_numpy()
    for t in (0.1, 0.3, 0.5, 0.7):
        m = re.search(rf">= +{t:g}: +([0-9.]+) %", text)
        assert m and float(m.group(1)) == pytest.approx(100 * np.mean(s >= t), abs=0.051), t
    d = pq.read_table(out / "details")
    assert set(d["field_id"].to_pylist()) <= set(range(20))
    best = d.filter(d["chosen"]).to_pylist()
    assert best and all(abs(r["jitter_mas"] - f["jitter_mas"][r["field_id"]].as_py()) < 1e-12 for r in best)
    assert (out / "coverage.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("argv, message", [
    (["--band", "K"], "invalid --band = 'K': only with --metric strehl or ee (the jitter has no band)"),
    (["--metric", "ee", "--band", "J"], "invalid --band = 'J': one of the system's [science] bands: H, K"),
    (["--detail-fields", "0"], "invalid --detail-fields = 0: a whole number of fields 1 … 100000"),
])
def test_bad_metric_options_are_named(capsys, argv, message):
    assert main(["coverage", "--fields", "10", *argv, "--no-progress"]) == 2
    assert capsys.readouterr().err.strip() == f"skycov coverage: error: {message}"
