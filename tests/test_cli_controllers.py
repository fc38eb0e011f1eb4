"""``skycov controllers``: the tuned tilt controllers and their errors."""

import pytest

from skycov.cli import main


def test_controllers_table_and_plots(capsys, tmp_path):
    """`skycov controllers` prints the Table-1 rows (with the three cascaded handovers), the
    transient peaks and writes the PNGs. Pinned numbers: the turbulence tilt rms of the
    disturbance line (∫ PSD over 1 mHz … 250 Hz) equals the Z-tilt rms of the spatial
    covariance path (Atmosphere.ztilt_rms_mas, an independent integral) within 1 % (the PSD
    stops at fs/2: measured 0.6 % short), and the wind shake is the public file's 173 mas
    (docs/system.md) to the printed 0.1 mas ± 0.5."""
    import re

    import skycov

    assert main(["controllers", "--plot", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    line = re.search(r"turbulence ([\d.]+) mas rms .* wind shake ([\d.]+) mas rms", out)
    turb, ws = (float(v) for v in line.groups())
    ztilt = skycov.Atmosphere.eso_median(L0_m=50.0).ztilt_rms_mas(skycov.Telescope.elt())
    assert turb == pytest.approx(ztilt, rel=0.01)
    assert ws == pytest.approx(173.0, abs=0.5)
    for name in ("integrator", "double stage (ESO-like)", "double stage (tuned)", "double integrator + lead",
                 "LQG + AR1", "LQG + AR2", "cascaded 1", "cascaded 2", "cascaded 3"):
        assert name in out
    assert out.count("dB@") == 9 and out.count("peak residual") == 9
    for png in ("rtf_ntf.png", "cascaded_rtf_ntf.png", "transient.png"):
        p = tmp_path / png
        assert p.is_file() and p.stat().st_size > 10_000
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_controllers_rejects_unknown_system(capsys):
    assert main(["controllers", "--system", "mavis"]) == 2
    assert "system" in capsys.readouterr().err


@pytest.mark.parametrize("argv, message", [
    (["--transient-duration", "1e7"], "invalid --transient-duration = 10000000.0: must be > 0 and ≤ 600 s"),
    (["--transient-duration", "0"], "invalid --transient-duration = 0.0: must be > 0 and ≤ 600 s"),
    (["--transient-duration", "nan"], "invalid --transient-duration = nan: must be > 0 and ≤ 600 s"),
    (["--noise", "-1"], "invalid --noise = -1.0: must be ≥ 0.0 mas rms per frame"),
])
def test_transient_duration_and_noise_are_checked_by_name(capsys, argv, message):
    """A transient longer than two off-load periods (600 s) is refused before any tuning
    (the core would allocate duration × rate samples), and so is a negative noise rms (it was
    squared silently)."""
    assert main(["controllers", *argv]) == 2
    assert capsys.readouterr().err.strip() == f"skycov controllers: error: {message}"


def test_plot_at_an_existing_file_is_a_clear_error(capsys, tmp_path):
    f = tmp_path / "figs"
    f.write_text("")
    assert main(["controllers", "--plot", str(f)]) == 2
    assert capsys.readouterr().err.strip() == (
        f"skycov controllers: error: invalid --plot = {str(f)!r}: an existing file; give a directory "
        "(it is created if missing)")
