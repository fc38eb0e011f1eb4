"""``skycov atmosphere``: the summary of a profile and its errors."""

import math

from skycov.cli import main
from skycov.units import RAD_TO_ARCSEC


def test_atmosphere_default_prints_summary(capsys):
    assert main(["atmosphere"]) == 0
    out = capsys.readouterr().out
    for text in ("eso-median (35 layers)", "r0 @ 500 nm", "theta0", "tau0", "Z-tilt rms per axis", "8.75 mas",
                 "parallel", "perpendicular"):
        assert text in out
    assert out.count("''") >= 3  # 15, 30, 60 arcsec rows


def test_atmosphere_options(capsys, tmp_path):
    """Options reach the summary: airmass 1/cos 30° = 1.155; for a two-layer TOML profile the
    printed θ0 and h̄ (3 and 0 decimals) equal the hand computation below, at 0° and 30°."""
    assert main(["atmosphere", "--profile", "eso-q4", "--zenith", "30", "--L0", "inf"]) == 0
    out = capsys.readouterr().out
    assert "eso-q4" in out and "inf (Kolmogorov)" in out and "airmass 1.155" in out
    p = tmp_path / "two.toml"
    p.write_text("r0_m = 0.12\nL0_m = 30\n[layers]\nheights_m = [0, 9000]\nweights = [0.7, 0.3]\n")
    assert main(["atmosphere", "--profile", str(p)]) == 0
    out = capsys.readouterr().out
    assert "two (2 layers)" in out
    # hand computation from the two layers [Fried 1982]: h̄ = (Σ w h^{5/3})^{3/5},
    # θ0 = (2.914/0.423)^{-3/5} r0/h̄; at z = 30° r0 → r0 cos^{3/5} z and h̄ → h̄/cos z
    for zenith in (0.0, 30.0):
        cz = math.cos(math.radians(zenith))
        h_bar = (0.3 * 9000.0 ** (5 / 3)) ** 0.6 / cz
        theta0 = (2.914 / 0.423) ** -0.6 * 0.12 * cz**0.6 / h_bar * RAD_TO_ARCSEC
        if zenith:
            assert main(["atmosphere", "--profile", str(p), "--zenith", "30"]) == 0
            out = capsys.readouterr().out
        assert f"{theta0:.3f} arcsec (h_bar = {h_bar:.0f} m)" in out


def test_atmosphere_bad_profile_is_a_clear_error(capsys):
    assert main(["atmosphere", "--profile", "nowhere.csv"]) == 2
    err = capsys.readouterr().err
    assert "profile" in err and "nowhere.csv" in err
    assert main(["atmosphere", "--r0", "-1"]) == 2
    assert "r0_m" in capsys.readouterr().err


def test_non_utf8_profile_names_the_file(capsys, tmp_path):
    p = tmp_path / "latin1.csv"
    p.write_bytes("# r0_m = 0.15  (Besançon)\nheight_m,weight\n0,1\n".encode("latin-1"))
    assert main(["atmosphere", "--profile", str(p)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (f"skycov atmosphere: error: invalid profile file {p}: not UTF-8 text "
                   "(byte 21: invalid continuation byte); save it as UTF-8")
