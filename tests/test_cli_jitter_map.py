"""``skycov jitter-map``: the seed's asterism studies and their errors."""

import pytest

from skycov.cli import main


def test_jitter_map_prints_the_seed_comparison_and_writes_figures(capsys, tmp_path):
    """`skycov jitter-map` prints the Fig. 10 / Fig. 8 / reconstructor tables with the seed's
    numbers beside ours, and writes four PNGs and three CSV tables. Pinned against the seed's
    §4.2 identities: with equal noise at the asterism's centroid the virtual DM equals the GLAO
    average (to the CSV's 6 digits: 1e-5), and the MMSE is never worse than either (it is the
    minimum-variance linear estimate) at any science distance."""
    assert main(["jitter-map", "--no-lead", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    for s in ("Seed Fig. 10", "seed ~1.2 mas", "Seed Fig. 8", "Reconstructors", "Field map"):
        assert s in out
    for png in ("jitter_vs_pde.png", "tomography_vs_modes.png", "reconstructors.png", "jitter_map.png"):
        p = tmp_path / png
        assert p.is_file() and p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = (tmp_path / "jitter_vs_pde.csv").read_text().splitlines()
    assert rows[0].startswith("n_stars,angle_arcsec,pde") and len(rows) == 1 + 2 * 4 * 9
    rec = (tmp_path / "reconstructors.csv").read_text().splitlines()
    assert rec[0] == "science_arcsec,mmse_mas,glao_mas,virtual_dm_mas"
    table = [[float(v) for v in r.split(",")] for r in rec[1:]]
    centroid = next(r for r in table if r[0] == 0.0)
    assert centroid[3] == pytest.approx(centroid[2], rel=1e-5)
    for _, mmse, glao, vdm in table:
        assert mmse <= glao * (1 + 1e-5) and mmse <= vdm * (1 + 1e-5)


def test_out_at_an_existing_file_is_a_clear_error(capsys, tmp_path):
    f = tmp_path / "figs.png"
    f.write_text("")
    assert main(["jitter-map", "--out", str(f)]) == 2
    assert capsys.readouterr().err.strip() == (
        f"skycov jitter-map: error: invalid --out = {str(f)!r}: an existing file; give a directory "
        "(it is created if missing)")
