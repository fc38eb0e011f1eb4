"""Issue #14, no silent wrong answer: coercions refused by name (float indices and counts,
fractional and negative seeds, boolean magnitudes), implausible angles refused with their unit,
options a run would ignore refused, a fractional delay refused where the controller cannot
realise it (and working where it can), vibration peaks beyond the disturbance grid refused
while one below keeps its power, and an infeasible loop an error at preparation."""

import math

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

import skycov
from skycov import coverage
from skycov.cli import main
from skycov.system import physics


@pytest.mark.parametrize("kw, match", [
    ({"n_fields": 2.5}, r"invalid n_fields = 2\.5: a whole number"),
    ({"n_fields": True}, r"invalid n_fields = True: a whole number"),
    ({"seed": 1.5}, r"invalid seed = 1\.5: a whole number 0 … 2\*\*64 − 1"),
    ({"seed": -1}, r"invalid seed = -1: a whole number 0 … 2\*\*64 − 1 \(a negative seed is refused, not wrapped\)"),
    ({"seed": 2**64}, r"invalid seed = 18446744073709551616: a whole number 0 … 2\*\*64 − 1"),
    ({"seed": "3"}, r"invalid seed = '3'"),
    ({"chunk_size": 2.5}, r"invalid chunk_size = 2\.5"),
    ({"max_stars": 4.5}, r"invalid max_stars = 4\.5"),
    ({"max_ngs": 9}, r"invalid max_ngs = 9: a whole number 1 … 4"),
    ({"stratify": 1.5}, r"invalid stratify = 1\.5"),
    ({"details": "yes"}, r"invalid details = 'yes': true or false"),
    ({"details": True}, r"invalid details = True: only with out_dir"),
    ({"keepout_arcsec": 500.0}, r"invalid keepout_arcsec = 500\.0: must be ≤ 60\.0 arcsec"),
    ({"radius_arcsec": -3.0}, r"invalid radius_arcsec = -3\.0: must be > 0\.0 arcsec"),
    ({"radius_arcsec": 30.0, "inner_radius_arcsec": 30.0}, r"invalid inner_radius_arcsec = 30\.0: below the field "
                                                           r"radius \(30 arcsec\)"),
    ({"mag_limit": float("nan")}, r"invalid mag_limit = nan"),
])
def test_run_arguments_are_checked_by_name_before_anything_is_computed(kw, match):
    """configure() is the check run_coverage starts with: no preparation is needed (an unprepared
    system here), so the CLI runs it before the seconds-long preparation."""
    system = skycov.System.harmoni_ltao()
    with pytest.raises(ValueError, match=match):
        coverage.run.configure(system, **{"n_fields": 10, **kw})
    assert system._prepared is None


def test_seed_extremes_are_whole_64_bit_keys():
    a = skycov.starfield.random_fields(3, seed=2**64 - 1)
    assert a.num_rows >= 0
    with pytest.raises(ValueError, match=r"invalid seed = -1"):
        skycov.starfield.random_fields(3, seed=-1)
    with pytest.raises(ValueError, match=r"invalid n_fields = 2\.5"):
        skycov.starfield.random_fields(2.5)


def test_catalogue_arguments_a_run_would_ignore_are_refused():
    system = skycov.System.harmoni_ltao()
    cat = skycov.Catalogue([150.0], [2.0], {"H": [15.0]})
    with pytest.raises(ValueError, match=r"invalid latitude_deg = 40\.0: not with a catalogue"):
        coverage.run.configure(system, catalogue=cat, latitude_deg=40.0)
    with pytest.raises(ValueError, match=r"invalid mag_limit = 19\.0: not with a catalogue"):
        coverage.run.configure(system, catalogue=cat, mag_limit=19.0)
    with pytest.raises(ValueError, match=r"invalid inner_radius_arcsec = 5\.0: 0 with a positioned catalogue"):
        coverage.run.configure(system, catalogue=cat, inner_radius_arcsec=5.0)
    with pytest.raises(ValueError, match=r"invalid pointings\[0\] latitude = 95\.0: must be ≤ 90\.0 deg"):
        coverage.run.configure(system, catalogue=cat, pointings=[(10.0, 95.0)])


def test_float_indices_and_boolean_magnitudes_are_refused(harmoni):
    stars = [(0.0, 0.0, {"H": 15.0}), (10.0, 5.0, {"H": 16.0})]
    with pytest.raises(ValueError, match=r"invalid asterisms\[0\]\[1\] = 1\.5: a star row index"):
        skycov.evaluate_asterisms(harmoni, stars, [[0, 1.5]])
    with pytest.raises(ValueError, match=r"invalid asterisms\[0\]\[0\] = True"):
        skycov.evaluate_asterisms(harmoni, stars, [[True]])
    with pytest.raises(ValueError, match=r"invalid asterisms\[1\]\[0\] = 2: a star row index \(whole number 0 … 1\)"):
        skycov.evaluate_asterisms(harmoni, stars, [[0], [2]])
    spelt = skycov.evaluate_asterisms(harmoni, stars, [[0, 1.0]])  # an integral float is the index it spells
    ints = skycov.evaluate_asterisms(harmoni, stars, [[0, 1]])
    assert spelt["jitter_mas"][0].as_py() == ints["jitter_mas"][0].as_py()
    table = pa.table({"x_arcsec": [0.0], "y_arcsec": [0.0], "mag_H": [True]})
    with pytest.raises(ValueError, match=r"invalid star table column 'mag_H' \(dtype bool\): numbers are needed"):
        skycov.evaluate_asterism(harmoni, table)
    with pytest.raises(ValueError, match=r"invalid stars\[0\] mag_H = True: a number"):
        skycov.evaluate_asterism(harmoni, [(0.0, 0.0, {"H": True})])
    with pytest.raises(ValueError, match=r"invalid stars\[0\] x_arcsec = '1': a number"):
        skycov.evaluate_asterism(harmoni, [("1", 0.0, {"H": 15.0})])


def test_a_boolean_magnitude_column_in_a_catalogue_is_refused(tmp_path):
    p = tmp_path / "cat.parquet"
    pq.write_table(pa.table({"ra": [150.0], "dec": [2.0], "h_m": [True]}), p)
    with pytest.raises(ValueError, match=r"invalid catalogue cat\.parquet: column h_m \(mag_H\) is not numeric "
                                         r"\(dtype bool\)"):
        skycov.Catalogue.read(p, columns={"ra": "ra", "dec": "dec", "mag_H": "h_m"})
    with pytest.raises(ValueError, match=r"magnitudes H is not numeric \(dtype bool\)"):
        skycov.Catalogue([150.0], [2.0], {"H": np.array([True])})


def test_implausible_field_radius_is_refused_with_its_unit():
    with pytest.raises(ValueError, match=r"invalid field_radius_arcsec = 60000\.0: must be ≤ 600\.0 arcsec "
                                         r"\(a technical field radius beyond 10′ is no AO guide-star field"):
        skycov.System.harmoni_ltao(field_radius_arcsec=60000.0)
    assert skycov.System.harmoni_ltao(field_radius_arcsec=600.0).field_radius_arcsec == 600.0


@pytest.mark.parametrize("controller, mirrors", [("lqg_ar2", "elt"), ("lqg_ar1", "elt"), ("cascaded_3", "elt"),
                                                 ("integrator", "none")])
def test_fractional_delay_is_refused_where_the_controller_needs_whole_frames(controller, mirrors):
    with pytest.raises(ValueError, match=r"invalid lowfs\.delay_frames = 1\.5: a whole number of frames for the "
                                         r"LQG/cascaded-3 controllers"):
        skycov.System.harmoni_ltao(lowfs=skycov.LowOrderWFS(delay_frames=1.5),
                                   loop=skycov.LoopConfig(controller=controller, mirrors=mirrors))


def test_fractional_delay_works_with_the_integrator_on_the_elt_mirrors():
    """delay 1.5 frames with an integrator on M4/M5: a bright star's jitter is finite, valid,
    between the jitters at 1 and 2 frames (more delay, more temporal error)."""
    def jitter(d):
        s = skycov.System.harmoni_ltao(lowfs=skycov.LowOrderWFS(delay_frames=d, frame_rates_hz=(200.0, 500.0)),
                                       loop=skycov.LoopConfig(controller="integrator", n_noise=8))
        r = skycov.evaluate_asterism(s, [(5.0, 0.0, {"H": 12.0})])
        assert r.valid and math.isfinite(r.jitter_mas)
        return r.jitter_mas

    j1, j15, j2 = jitter(1.0), jitter(1.5), jitter(2.0)
    assert j1 < j15 < j2


def test_vibration_beyond_the_grid_is_refused_and_below_keeps_its_power():
    """Peaks at or above the fastest rate's Nyquist (400 Hz for 800 Hz) are refused by name; a
    peak below keeps its power on the preparation's grid: ∫ PSD df = rms² (the damped
    oscillator's closed form, psd.vibration), to 1 %."""
    vib = [{"axis": "x", "f0_hz": 40.0, "rms_mas": 3.0}, {"axis": "both", "f0_hz": 450.0, "rms_mas": 10.0}]
    with pytest.raises(ValueError, match=r"invalid loop\.vibrations\[1\]\.f0_hz = 450\.0: above the fastest frame "
                                         r"rate's Nyquist \(400 Hz = 800 Hz / 2\)"):
        skycov.System.harmoni_ltao(loop=skycov.LoopConfig(vibrations=vib))
    s = skycov.System.harmoni_ltao(loop=skycov.LoopConfig(vibrations=[dict(vib[0]), dict(vib[1], f0_hz=150.0)]))
    f = np.geomspace(1e-3, max(s.lowfs.frame_rates_hz) / 2, 1500)  # the grid of system/prepared.py
    d = physics.disturbance(s, f)
    assert np.trapezoid(d["x"][2], f) == pytest.approx(3.0**2 + 10.0**2, rel=0.01)
    assert np.trapezoid(d["y"][2], f) == pytest.approx(10.0**2, rel=0.01)


def test_an_infeasible_loop_is_an_error_at_preparation():
    """Margins no integrator can meet at any rate: an error naming the margins at preparation,
    not every field 'invalid' at 0 % coverage."""
    s = skycov.System.harmoni_ltao(lowfs=skycov.LowOrderWFS(frame_rates_hz=(100.0,)),
                                   loop=skycov.LoopConfig(controller="integrator", n_noise=4,
                                                          min_gain_margin_db=80.0))
    with pytest.raises(ValueError, match=r"margin|GM ≥ 80 dB"):
        s.prepared()


@pytest.mark.parametrize("argv, message", [
    (["--seed", "-1"], "invalid --seed = -1: a whole number 0 … 2**64 − 1 (a negative seed is refused, not wrapped)"),
    (["--fields", "0"], "invalid --fields = 0: a whole number ≥ 1"),
    (["--fields", "10", "--stratify", "5"], "invalid --fields = 10: not with --stratify"),
    (["--preset", "2mass"], "invalid --preset = '2mass': only with --catalogue"),
    (["--area", "1.0"], "invalid --area = 1.0: only with --catalogue"),
    (["--threads", "2", "--scheduler", "tcp://127.0.0.1:9"], "invalid --threads = 2: not with --scheduler"),
    (["--threads", "0"], "invalid --threads = 0: a whole number ≥ 1"),
    (["--chunk", "0"], "invalid --chunk = 0: a whole number 1 … 10000000"),
    (["--radius", "-1"], "invalid --radius = -1.0: must be > 0.0 arcsec"),
    (["--inner-radius", "nan"], "invalid --inner-radius = nan: a finite number arcsec"),
    (["--stratify", "0"], "invalid --stratify = 0: a whole number ≥ 1 of fields per stratum"),
])
def test_cli_options_checked_and_ignored_combinations_refused(capsys, argv, message):
    assert main(["coverage", *argv, "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.strip().startswith(f"skycov coverage: error: {message}")


def test_cli_catalogue_combinations(capsys, tmp_path):
    from astropy.table import Table

    Table({"ra": [150.0], "dec": [2.0], "j_m": [15.5], "h_m": [15.0], "k_m": [14.9]}).write(tmp_path / "c.fits")
    cat = str(tmp_path / "c.fits")
    for argv, message in ((["--latitude", "40"], "invalid --latitude = 40.0: not with --catalogue"),
                          (["--seed", "3"], "invalid --seed = 3: not with a catalogue that has positions"),
                          (["--area", "1"], "invalid --area = 1.0: only for a catalogue without positions"),
                          (["--inner-radius", "3"], "invalid --inner-radius = 3.0: not with a catalogue that has")):
        assert main(["coverage", "--catalogue", cat, "--preset", "2mass", *argv, "--no-progress"]) == 2
        assert capsys.readouterr().err.strip().startswith(f"skycov coverage: error: {message}")


def test_pointing_radius_and_unreadable_catalogues_are_named_in_one_line(tmp_path):
    cat = skycov.Catalogue([150.0], [2.0], {"H": [15.0]})
    with pytest.raises(ValueError, match=r"invalid radius_arcsec = 60000\.0: must be ≤ 600\.0 arcsec"):
        cat.stars_around((150.0, 2.0), 60000.0)
    p = tmp_path / "stars.txt"
    p.write_text("[lowfs]\ndelay_frames = 1.5\n")
    with pytest.raises(ValueError) as info:
        skycov.Catalogue.read(p)
    msg = str(info.value)
    assert msg.startswith(f"invalid catalogue {str(p)!r}: could not read it (") and "\n" not in msg
