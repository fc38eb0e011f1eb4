"""``skycov noise-curves``: a short run writes the CSV and the figure, its numbers are physical
(the rms falls with flux, ≥ its aliasing floor), and bad options end in one line naming them."""

import csv
import dataclasses

import skycov
from skycov.cli import main


def test_short_run_writes_csv_and_figure(tmp_path, capsys):
    # The HARMONI preset with [lowfs] noise_model = "analytic", through --system FILE.toml: the
    # command's numbers are the same (the simulated curves never read the budget's noise model;
    # the analytic column reads the Fourier spot table's Strehl and FWHM, which both models'
    # tables hold alike), but the 2×2 sensor's spot table (a new table: its sub-aperture) then
    # skips the physical window response's frames at 13 nodes (≈ 35 CPU-s) no column reads.
    s = skycov.System.harmoni_ltao()
    s.with_(lowfs=dataclasses.replace(s.lowfs, noise_model="analytic")).to_toml(tmp_path / "harmoni.toml")
    rc = main(["noise-curves", "--system", str(tmp_path / "harmoni.toml"), "--sizes", "1,2", "--frames", "40",
               "--seed", "3", "--psd-n", "128", "--out", str(tmp_path)])
    assert rc == 0
    out = capsys.readouterr().out
    assert "1x1" in out and "2x2" in out
    with open(tmp_path / "noise_curves.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert {int(r["n_sub"]) for r in rows} == {1, 2}
    one = [r for r in rows if r["n_sub"] == "1"]
    rms = [float(r["sim_rms_mas"]) for r in one]
    # 10⁰ … 10⁵ PDE: the simulated rms at 10⁵ is far below that at 10¹, and never below the floor
    assert rms[-1] < 0.2 * rms[5]
    assert all(float(r["sim_rms_mas"]) >= 0.99 * float(r["floor_rms_mas"]) for r in one)
    assert (tmp_path / "noise_curves.png").stat().st_size > 10_000


def test_bad_options_are_named(capsys):
    assert main(["noise-curves", "--sizes", "0"]) == 2
    assert "--sizes" in capsys.readouterr().err
    assert main(["noise-curves", "--frames", "1"]) == 2
    assert "--frames" in capsys.readouterr().err
