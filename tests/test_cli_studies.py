"""``skycov sweep``, ``skycov sensitivity`` and ``skycov jitter-table``: small runs end to end (the
files they write, the system and command in the parquet metadata, the numbers against the
library) and one-line errors naming the option."""

import pyarrow.parquet as pq
import pytest
import tomllib

import skycov
from skycov.cli import main
from skycov.system import schema


def _meta(path):
    return pq.read_schema(path).metadata


def test_sweep_end_to_end(harmoni_preset, tmp_path, capsys):
    out = tmp_path / "sweep"
    rc = main(["sweep", "--profiles", "eso-median", "--zenith", "0", "--latitudes", "90", "--fields", "400",
               "--thresholds", "2,5", "--out", str(out), "--no-progress"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "1 profiles x 1 zenith angles x 1 latitudes = 1 cells" in text
    meta = _meta(out / "sweep.parquet")
    assert skycov.System.from_dict(tomllib.loads(meta[b"system_toml"].decode())).name == "harmoni_ltao"
    assert meta[b"command"].startswith(b"skycov sweep --profiles eso-median --zenith 0 --latitudes 90")
    # the cell is the coverage run of the preset at the same seed (the median profile at zenith
    # with L0 = 25 m is the preset itself, here the session's prepared copy): the same coverage, exactly
    t = pq.read_table(out / "sweep.parquet")
    ref = skycov.run_coverage(harmoni_preset, n_fields=400, seed=0, latitude_deg=90.0)
    assert t["coverage_2mas"][0].as_py() == ref.coverage_at(2.0)
    assert (out / "sweep.csv").exists() and (out / "sweep.png").exists()


def test_sensitivity_end_to_end(tmp_path, capsys):
    out = tmp_path / "sens"
    rc = main(["sensitivity", "--steps", "keepout", "--fields", "400", "--thresholds", "2", "--out", str(out),
               "--no-progress"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "3 runs of the same 400 fields" in text and "keepout" in text
    t = pq.read_table(out / "sensitivity.parquet")
    assert t["step"].to_pylist() == ["baseline", "keepout", "keepout"]
    assert b"system_toml" in _meta(out / "sensitivity.parquet")
    assert (out / "sensitivity.png").stat().st_size > 10_000


def test_sensitivity_list(capsys):
    assert main(["sensitivity", "--list"]) == 0
    text = capsys.readouterr().out
    for name in ("throughput", "star_counts", "controller", "windshake"):
        assert name in text


def test_jitter_table_end_to_end(tmp_path, capsys):
    out = tmp_path / "jt"
    rc = main(["jitter-table", "--mags", "14:16:2", "--distances", "0,30", "--profiles", "eso-median", "--zenith", "0",
               "--out", str(out), "--no-progress"])
    assert rc == 0
    t = pq.read_table(out / "jitter_table.parquet")
    # 2 magnitudes × (1 star at 0 and 30'', 2 stars at ±30'') = 6 rows
    assert t.num_rows == 6
    # physics: two stars at (±30'', 0) average the tilt anisoplanatism of the on-axis science
    # direction to first order (the symmetric pair's mean tilt), so their jitter is below one
    # star's at 30'' of the same magnitude (seed §4.3; evaluate_asterism equality: test_jitter_table)
    rows = t.to_pylist()
    for m in (14.0, 16.0):
        one, two = ([r["jitter_mas"] for r in rows if r["mag_H"] == m and r["distance_arcsec"] == 30.0
                     and r["n_stars"] == n] for n in (1, 2))
        assert two[0] < one[0]
    assert b"system_toml" in _meta(out / "jitter_table.parquet")
    assert (out / "jitter_table.png").exists() and (out / "jitter_table.csv").exists()


@pytest.mark.parametrize("argv, needle", [
    (["sweep", "--profiles", "eso-q5"], "invalid --profiles = 'eso-q5': unknown profile; the bundled ones are "
     "eso-median, eso-q1"),
    (["sweep", "--zenith", "0,90"], "invalid --zenith[1] = 90.0: must be < 80.0 deg"),
    (["sweep", "--zenith", "-5"], "invalid --zenith[0] = -5.0: must be ≥ 0.0"),
    (["sweep", "--latitudes", "45"], "invalid --latitudes = 45.0: a latitude the bundled star counts tabulate: "
     "30, 40, 60, 90 deg"),
    (["sweep", "--L0", "0"], "invalid --L0 = 0.0: an outer scale in metres > 0"),
    (["sweep", "--zenith", "a,b"], "invalid --zenith = 'a,b': comma-separated numbers"),
    (["sweep", "--fields", "0"], "invalid --fields = 0"),
    (["sensitivity", "--steps", "nope"], "invalid --steps = 'nope': unknown step; the steps are throughput"),
    (["sensitivity", "--thresholds", "0"], "invalid --thresholds[0] = 0.0: must be > 0.0"),
    (["jitter-table", "--bands", "Z"], "invalid --bands = 'Z': a comma-separated list of J, H, K"),
    (["jitter-table", "--distances", "0,70"], "invalid --distances = 70: 0 … 60 arcsec"),
    (["jitter-table", "--mags", "20:10:1"], "invalid --mags = '20:10:1'"),
    (["jitter-table", "--zenith", "95"], "invalid --zenith[0] = 95.0"),
])
def test_bad_options_one_line(argv, needle, capsys, monkeypatch):
    def no_prep(self):
        raise AssertionError("prepared before the options were checked")

    monkeypatch.setattr(schema.System, "prepared", no_prep)
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and needle in err, err


def test_help_teaches_with_examples(capsys):
    for cmd in ("sweep", "sensitivity", "jitter-table"):
        with pytest.raises(SystemExit):
            main([cmd, "--help"])
        text = capsys.readouterr().out
        assert "Examples:" in text and f"skycov {cmd}" in text
