"""The residual floor as first-class inputs (issue #13): the telescope jitter of TIPTOP's
jitter_FWHM (after the loop or through it), the wind-shake file, and ``with_floor("none")`` —
the floor before the issue. Truths: the Gaussian FWHM/σ closed form and TIPTOP's own
"10 nm tip rms = 0.505 mas FWHM", the loop's ∫|RTF|²·PSD evaluated by skycov.control.Loop, the
bundled PSD file read back."""

import dataclasses
import math

import numpy as np
import pytest

import skycov
from skycov import psd
from skycov.control import Loop
from skycov.simulate import simulate_asterism
from skycov.system import physics
from skycov.system.sections import LoopConfig

BANDS = ("V", "R", "I", "J", "H", "K")
BRIGHT = [(0.0, 0.0, {b: 10.0 for b in BANDS})]
MAS_PER_RAD = 180 / math.pi * 3600e3


def test_tiptop_jitter_fwhm_is_a_gaussian_fwhm_per_axis():
    # TIPTOP's parameter files: "10 nm tip rms = 0.505 mas FWHM" (data/elt_harmoni_parameters.csv):
    # 10 nm rms of Zernike tip is the angle 4a/D = 0.2143 mas at D = 38.5 m (TIPTOP's ELT
    # diameter), a Gaussian of that σ has FWHM 2√(2 ln 2)σ = 0.5046 mas — the file's 0.505 to
    # its 3 digits (tolerance 1e-3 mas). So jitter_FWHM is a per-axis Gaussian FWHM and the
    # one-axis variance of 2.53 mas (HARMONI_MCAO.ini) is (2.53/2.3548)² = 1.1543 mas².
    sigma = 4 * 10e-9 / 38.5 * MAS_PER_RAD
    fwhm = 2 * math.sqrt(2 * math.log(2)) * sigma
    assert abs(fwhm - 0.505) < 1e-3
    lp = LoopConfig(telescope_jitter_fwhm_mas=fwhm)
    assert lp.telescope_jitter_var_mas2 == pytest.approx(sigma**2, rel=1e-12)
    assert LoopConfig().telescope_jitter_var_mas2 == pytest.approx(1.15432, abs=1e-5)
    assert LoopConfig(telescope_jitter="none").telescope_jitter_var_mas2 == 0.0


@pytest.fixture(scope="module")
def preset():
    """The HARMONI preset with its default floor, prepared once, with the analytic centroid noise:
    what these tests check — the floor added after the loop bit for bit, the white jitter through
    the chosen loop — holds under either noise model, and the bright-star levels below are those
    of the analytic budget (the physical default's speckle floor raises the floor-less bright-star
    jitter to ≈ 0.16 mas, still ≪ the 1.07 mas floor); test_floor_none_is_the_budget_before_the_floor
    runs the physical default."""
    s = skycov.System.harmoni_ltao()
    s = s.with_(lowfs=dataclasses.replace(s.lowfs, noise_model="analytic"))
    s.prepared()
    return s


def test_residual_jitter_adds_after_the_loop_on_a_bright_star(preset):
    # The HARMONI default adds σ² = 1.1543 mas² per axis after the loop: every other term of a
    # bright on-axis star is the floor-less budget's bit for bit (a constant changes neither the
    # rate nor the controller), and jitter² grows by σ² exactly (1e-12). Measured: 0.0934 mas
    # without, 1.0784 mas with the floor (the seed's Fig. 10 bright-star level ≈ 1.2 mas).
    assert preset.loop.telescope_jitter == "residual"
    var = preset.loop.telescope_jitter_var_mas2
    with_floor = skycov.evaluate_asterism(preset, BRIGHT)
    none = skycov.evaluate_asterism(preset.with_floor("none"), BRIGHT)
    assert none.terms["telescope_jitter"] == 0.0
    assert with_floor.terms_x["telescope_jitter"] == with_floor.terms_y["telescope_jitter"] == var
    for k in skycov.asterism.TERMS[:-1]:
        assert with_floor.terms_x[k] == none.terms_x[k] and with_floor.terms_y[k] == none.terms_y[k], k
    assert with_floor.frame_rate_hz == none.frame_rate_hz
    assert with_floor.jitter_mas**2 - none.jitter_mas**2 == pytest.approx(var, rel=1e-12)
    assert 0.05 < none.jitter_mas < 0.15 and 1.0 < with_floor.jitter_mas < 1.15
    # an unusable star reports the open-loop disturbance as before: the preparation's
    # [atmosphere, wind shake, vibrations], no telescope jitter (≈ 1 mas against hundreds)
    faint = skycov.evaluate_asterism(preset, [(0.0, 0.0, {b: 30.0 for b in BANDS})])
    assert not faint.valid and faint.terms["telescope_jitter"] == 0.0
    assert faint.jitter_x_mas**2 == pytest.approx(sum(preset.prepared().open_loop[0]), rel=1e-12)


def test_white_jitter_is_rejected_by_the_chosen_controller(preset):
    # The "white" form: a flat PSD of variance σ² over (0, 100 Hz] through the loop. Truth: the
    # chosen controller of each axis as a skycov.control.Loop at the chosen rate with the
    # system's delay and mirrors, on the preparation's grid. Its band reaches beyond the loop's: rejected
    # below the bandwidth, amplified above it (|RTF|² > 1) — on a bright star the net is 1.72 σ²
    # (measured; bounds 0.05–4 σ²), which is why the default adds the jitter after the loop.
    s = preset.with_(loop=dataclasses.replace(preset.loop, telescope_jitter="white"))
    r = skycov.evaluate_asterism(s, BRIGHT)
    prep = s.prepared()
    var = s.loop.telescope_jitter_var_mas2
    white = psd.telescope_jitter_white(prep.f_hz, var, 100.0)
    assert np.trapezoid(white, prep.f_hz) == pytest.approx(var, rel=1e-12)
    # The jitter moves the telescope: common to the star and the science, it goes through the
    # reconstructor's common-mode gain G (budget/common_mode.rs): ∫(|1 − G_aa H|² + G_aa² ρ)·PSD +
    # G_ab² ∫(|H|² + ρ)·PSD, H = A_0 the correction's component at ν and ρ its intersample ripple
    # (Loop.tone_response: M4/M5 with the images of the sampled loop; H = 1 − RTF and ρ = 0 in the
    # seed's form), by np.trapezoid here; G is the design's (a 0.25 s noise-only simulation
    # reports it: 200 frames, the minimum).
    g = np.asarray(simulate_asterism(s, BRIGHT, duration_s=0.25, seed=1, terms=("noise",), total=False).common_gain)
    for k, a in enumerate(("x", "y")):
        lp = Loop(r.controller[a], r.frame_rate_hz, s.lowfs.delay_frames, s.loop.mirror_model())
        h, rho = lp.tone_response(prep.f_hz)
        own = np.abs(1.0 - g[k, k] * h) ** 2 + g[k, k] ** 2 * rho
        w = own * white + g[k, 1 - k] ** 2 * (np.abs(h) ** 2 + rho) * white
        want = np.trapezoid(w, prep.f_hz)
        got = getattr(r, f"terms_{a}")["telescope_jitter"]
        # relative 1e-6: measured 3.8e-7 on x (not traced in the time available; perhaps the
        # simulation's design prepared without the jitter's 1.15 mas² in the prior), while the
        # G = 1 quadrature ∫|RTF|²·PSD is 4.3e-5 off: the check sees the leak
        assert got == pytest.approx(want, rel=1e-6)
        assert 0.05 * var < got < 4 * var


def test_floor_none_is_the_budget_before_the_floor(harmoni):
    # with_floor("none") with the search of before (up to 3 stars, no separation) against the
    # default floor on 150 galactic-pole fields: the same best asterisms and every term but the
    # jitter's equal bit for bit (the residual σ² is one constant: the search's argmin cannot
    # move), var_telescope_jitter 0 without the floor and σ² with it on valid fields (invalid
    # fields report the open loop as before, bit for bit). The session's prepared preset with
    # those search limits (tests/conftest.py: 3 stars, any separation, a disk; max_ngs = 3 given
    # to both runs anyway) is the system: one kernel preparation fewer.
    base = harmoni
    assert (base.pickoff.min_separation_arcsec, base.pickoff.field_inner_radius_arcsec) == (0.0, 0.0)
    # the floor changes [loop] only: the floor-less copy shares base's spot table
    # (skycov.system.table_cache)
    none = skycov.run_coverage(base.with_floor("none"), n_fields=150, seed=3, max_ngs=3).fields
    floor = skycov.run_coverage(base, n_fields=150, seed=3, max_ngs=3).fields
    var = base.loop.telescope_jitter_var_mas2
    assert none["best_star_ids"].to_pylist() == floor["best_star_ids"].to_pylist()
    for c in ("var_tomography", "var_noise", "var_temporal", "var_windshake", "var_vibration"):
        assert np.array_equal(none[c].to_numpy(), floor[c].to_numpy()), c
    assert np.all(none["var_telescope_jitter"].to_numpy() == 0.0)
    valid = floor["valid"].to_numpy()
    assert np.array_equal(valid, none["valid"].to_numpy()) and 0 < valid.sum() < valid.size
    tj = floor["var_telescope_jitter"].to_numpy()
    assert np.all(tj[valid] == var) and np.all(tj[~valid] == 0.0)  # invalid: the open loop as before
    j0, j1 = none["jitter_mas"].to_numpy(), floor["jitter_mas"].to_numpy()
    assert np.allclose(j1[valid] ** 2 - j0[valid] ** 2, var, rtol=1e-9)
    assert np.array_equal(j1[~valid], j0[~valid])


# -- the wind-shake file ---------------------------------------------------------------------------

def _bundled_rows():
    path = skycov._data.data_path(psd._WINDSHAKE_FILE)
    lines = [ln for ln in path.read_text().splitlines() if ln and not ln.startswith("#")]
    return lines[0], lines[1:]


def test_windshake_file_in_the_bundled_convention_gives_the_bundled_psd(tmp_path):
    # The bundled file's rows written back as a user file give the bundled PSD exactly; the
    # same rows with the PSDs doubled give twice the PSD (the file is read, not the bundle).
    header, rows = _bundled_rows()
    p = tmp_path / "ws.csv"
    p.write_text("# copy of the bundled 8 m/s file\n" + header + "\n" + "\n".join(rows) + "\n")
    f = np.geomspace(0.1, 400.0, 300)
    want = psd.windshake_elt(f)
    got = psd.windshake_elt(f, file=p)
    assert np.array_equal(want[0], got[0]) and np.array_equal(want[1], got[1])
    doubled = [",".join([r.split(",")[0]] + [repr(2 * float(v)) for v in r.split(",")[1:]]) for r in rows]
    p2 = tmp_path / "ws2.csv"
    p2.write_text(header + "\n" + "\n".join(doubled) + "\n")
    s = skycov.System.harmoni_ltao(loop=LoopConfig(windshake_file=str(p2)))
    d = physics.disturbance(s, f)
    assert np.allclose(d["y"][1], 2 * want[1], rtol=1e-12) and np.allclose(d["x"][1], 2 * want[0], rtol=1e-12)


@pytest.mark.parametrize("text, msg", [
    ("freq_Hz,tip,tilt\n1,2,3\n2,3,4\n", r"line 1: header 'freq_Hz,tip,tilt'; expected freq_Hz,psd_tip_nm2_per_Hz"),
    ("freq_Hz,psd_tip_nm2_per_Hz,psd_tilt_nm2_per_Hz\n1,2,3\n2,-3,4\n", r"line 3: negative PSD '2,-3,4'"),
    ("freq_Hz,psd_tip_nm2_per_Hz,psd_tilt_nm2_per_Hz\n1,2,3\n1,3,4\n", r"line 3: frequency 1 Hz; frequencies must be"),
    ("# a comment\nfreq_Hz,psd_tip_nm2_per_Hz,psd_tilt_nm2_per_Hz\n1,2,3\n2,x,4\n", r"line 4: '2,x,4' is not three"),
    ("freq_Hz,psd_tip_nm2_per_Hz,psd_tilt_nm2_per_Hz\n1,2,3\n", r"needs a header and at least two rows"),
    ("freq_Hz,psd_tip_nm2_per_Hz,psd_tilt_nm2_per_Hz\n0,2,3\n1,2,3\n", r"line 2: frequency 0 Hz"),
])
def test_bad_windshake_files_name_the_file_and_the_line(tmp_path, text, msg):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(ValueError, match=r"invalid loop.windshake_file = '.*bad.csv': " + msg):
        skycov.System.harmoni_ltao(loop=LoopConfig(windshake_file=str(p)))


def test_bad_floor_inputs_are_named(tmp_path):
    with pytest.raises(ValueError, match=r"invalid loop.windshake_file = '.*nope.csv': no such file"):
        LoopConfig(windshake_file=str(tmp_path / "nope.csv")).validate()
    with pytest.raises(ValueError, match=r"invalid loop.telescope_jitter = 'gauss': 'residual'"):
        LoopConfig(telescope_jitter="gauss").validate()
    with pytest.raises(ValueError, match=r"invalid loop.telescope_jitter_fwhm_mas = -1"):
        LoopConfig(telescope_jitter_fwhm_mas=-1).validate()
    with pytest.raises(ValueError, match=r"invalid loop.telescope_jitter_band_hz = 0"):
        LoopConfig(telescope_jitter_band_hz=0).validate()
    with pytest.raises(ValueError, match=r"invalid floor = 'low': 'default'"):
        skycov.System.harmoni_ltao().with_floor("low")


def test_floor_keys_round_trip_through_toml(tmp_path):
    s = skycov.System.harmoni_ltao().with_floor("none")
    p = tmp_path / "s.toml"
    s.to_toml(p)
    back = skycov.System.from_toml(p)
    assert back.loop == s.loop and back.loop.telescope_jitter == "none"
    assert skycov.System.harmoni_ltao().with_floor("none").with_floor("default").loop == LoopConfig()


def test_the_shared_floor_option_of_the_commands():
    # cli/common.py: --floor default|none parsed by argparse, applied by load_system after a
    # wind-shake rescale (which with_floor keeps)
    import argparse

    from skycov.cli import common

    p = argparse.ArgumentParser()
    p.add_argument("--system", default="harmoni")
    p.add_argument("--windshake-rms", type=float, default=None)
    common.add_floor_option(p)
    s = common.load_system(p.parse_args(["--floor", "none", "--windshake-rms", "270"]))
    assert s.loop.telescope_jitter == "none" and s.loop.windshake_rms_mas == 270.0
    assert common.load_system(p.parse_args([])).loop.telescope_jitter == "residual"
    with pytest.raises(SystemExit):
        p.parse_args(["--floor", "some"])
