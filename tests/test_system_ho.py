"""The high-order LTAO loop of the system description (``[ho]``, issue #11): the HARMONI preset's
sourced values, the TOML round trip, the keywords handed to skycov.fourier.HighOrderLoop, the
integrator's stable range against skycov.control, the LGS centroid noise against a Monte Carlo,
and every bad input named by its key."""

import dataclasses
import math

import numpy as np
import pytest
import tomllib

import skycov
from skycov import control
from skycov.system import physics
from skycov.system.sections import HARMONI_LGS_NOISE_MAS, HighOrderLoopConfig


def test_harmoni_preset_high_order_values_are_the_sourced_ones():
    """Pins the preset (sources: docs/system.md "High-order loop"): 6 LGS at 34″ and 90 km above
    the site, 74×74, 500 Hz, M4 pitch 0.5 m, TIPTOP's gain 0.5 and 1 frame latency (2 frames
    total), 39.8 mas LGS noise, a 512² grid at 1/80 m⁻¹, optimised on axis. Exact."""
    ho = skycov.System.harmoni_ltao().ho
    assert (ho.n_lgs, ho.lgs_radius_arcsec, ho.lgs_height_m, ho.n_subapertures) == (6, 34.0, 90e3, 74)
    assert (ho.pitch_m, ho.frame_rate_hz, ho.delay_frames, ho.gain) == (0.5, 500.0, 2.0, 0.5)
    assert ho.lgs_noise_mas == HARMONI_LGS_NOISE_MAS == 39.8
    assert (ho.psd_n, ho.psd_dk_per_m, ho.optimisation_arcsec) == (512, 0.0125, ((0.0, 0.0),))


def test_high_order_loop_kwargs_are_the_contract_and_the_height_stays_above_the_site():
    """The keywords of skycov.fourier.HighOrderLoop (contract of issue #11) from [ho]; at a zenith
    angle of 30° the LGS height handed over is still 90 km above the site (the Fourier model
    divides by cos z itself: dividing here too would put it at h/cos²z, the virtual-DM bug of
    docs/system.md). Exact."""
    s = skycov.System.harmoni_ltao(atmosphere=skycov.Atmosphere.eso_median(L0_m=25.0, zenith_deg=30.0))
    assert s.high_order_loop_kwargs() == {
        "n_lgs": 6, "lgs_radius_arcsec": 34.0, "lgs_height_m": 90e3, "pitch_m": 0.5, "frame_rate_hz": 500.0,
        "delay_frames": 2.0, "gain": 0.5, "lgs_noise_mas": 39.8, "optimisation_arcsec": ((0.0, 0.0),)}
    assert s.psd_grid() == {"n": 512, "dk": 0.0125}


def test_the_pitch_is_one_value_dm_pitch_m_and_ho_pitch_m():
    """ho.pitch_m left out takes dm_pitch_m; a file giving only ho.pitch_m uses it for both; two
    different values are refused by name. Exact."""
    s = skycov.System.harmoni_ltao(dm_pitch_m=0.45)
    assert s.ho.pitch_m == 0.45
    doc = tomllib.loads(skycov.System.harmoni_ltao().to_toml())
    del doc["dm_pitch_m"]
    doc["ho"]["pitch_m"] = 0.4
    t = skycov.System.from_dict(doc)
    assert (t.dm_pitch_m, t.ho.pitch_m) == (0.4, 0.4)
    with pytest.raises(ValueError, match=r"^invalid ho\.pitch_m = 0\.4: the DM pitch dm_pitch_m = 0\.5 m"):
        skycov.System.harmoni_ltao(ho=HighOrderLoopConfig(pitch_m=0.4))


def test_ho_section_round_trips_through_toml(tmp_path):
    """A non-default [ho] written and read back gives the same section and the same text."""
    ho = HighOrderLoopConfig(n_lgs=4, lgs_radius_arcsec=45.0, lgs_height_m=95e3, n_subapertures=60, pitch_m=0.6,
                             frame_rate_hz=700.0, delay_frames=3, gain=0.3, lgs_noise_mas=25.0, psd_n=256,
                             psd_dk_per_m=0.01, optimisation_arcsec=((0.0, 0.0), (10.0, -5.0)))
    s = skycov.System.harmoni_ltao(ho=ho, dm_pitch_m=0.6)
    p = tmp_path / "ho.toml"
    text = s.to_toml(p)
    assert "[ho]" in text
    back = skycov.System.from_toml(p)
    assert back.ho == ho
    assert back.to_toml() == text
    # a file without [ho] takes the preset's loop
    assert skycov.System.from_dict({}).ho == skycov.System.harmoni_ltao().ho


@pytest.mark.parametrize("delay", [1, 2, 3, 4, 5])
def test_integrator_stable_range_matches_the_loop_poles(delay):
    """The closed form g_max = 2 sin(π/(2(2d − 1))) against skycov.control's closed-loop poles of
    the discrete integrator loop (independent: the core's state-space realisation), 1 % inside
    and outside the bound; and [ho] accepts/refuses the same gains."""
    g_max = physics.integrator_max_gain(delay)
    assert g_max == pytest.approx({1: 2.0, 2: 1.0, 3: (math.sqrt(5) - 1) / 2}.get(delay, g_max), rel=1e-12)
    assert control.Loop(control.Integrator(0.99 * g_max), 500.0, delay).is_stable()
    assert not control.Loop(control.Integrator(1.01 * g_max), 500.0, delay).is_stable()
    HighOrderLoopConfig(delay_frames=delay, gain=0.99 * g_max)
    with pytest.raises(ValueError, match=rf"^invalid ho\.gain = .*: an integrator gain in \(0, {g_max:.4g}\)"):
        HighOrderLoopConfig(delay_frames=delay, gain=1.01 * g_max)


def test_centroid_noise_formula_matches_a_monte_carlo():
    """cog_slope_noise_mas against a Monte Carlo of the centre of gravity written here: photon
    noise (N photons drawn from a Gaussian spot, no read noise) and read noise alone (a noiseless
    spot, Gaussian read noise in every pixel of an N_w × N_w window). 4000 trials: the variance's
    relative sampling error is √(2/4000) = 2.2 %, tolerance 8 % on the variance (4 %
    on the rms). Also pins the HARMONI value 39.8 mas (22.8 mas photon, 32.6 mas read noise)."""
    rng = np.random.default_rng(11)
    n_ph, fwhm, pix, ron, nw, trials = 200, 1.2, 1.214, 3.0, 4, 4000
    sigma = fwhm / (2 * math.sqrt(2 * math.log(2)))
    cog = rng.normal(0.0, sigma, (trials, n_ph)).mean(axis=1)  # photon positions → centroid, arcsec
    assert np.std(cog) * 1e3 == pytest.approx(physics.cog_slope_noise_mas(n_ph, fwhm, pix, 0.0, nw), rel=0.04)
    x = (np.arange(nw) - (nw - 1) / 2) * pix
    xx = np.broadcast_to(x[None, :], (nw, nw))
    noise = rng.normal(0.0, ron, (trials, nw, nw))
    cog_ron = (noise * xx).sum(axis=(1, 2)) / n_ph  # Σ x_i n_i / N: the read noise's shift
    pure_ron = math.sqrt(physics.cog_slope_noise_mas(n_ph, fwhm, pix, ron, nw) ** 2
                         - physics.cog_slope_noise_mas(n_ph, fwhm, pix, 0.0, nw) ** 2)
    assert np.std(cog_ron) * 1e3 == pytest.approx(pure_ron, rel=0.04)
    assert physics.cog_slope_noise_mas(500, 1.2, 1.214, 3.0, 4) == pytest.approx(39.756, abs=1e-3)
    assert physics.cog_slope_noise_mas(500, 1.2, 1.214, 0.0, 4) == pytest.approx(22.790, abs=1e-3)


def _ho_error(**changes) -> str:
    """The one-line message of a HARMONI system whose [ho] (as a TOML document) has ``changes``."""
    doc = tomllib.loads(skycov.System.harmoni_ltao().to_toml())
    doc["ho"].update(changes)
    with pytest.raises(ValueError) as err:
        skycov.System.from_dict(doc)
    msg = str(err.value)
    assert msg.startswith("invalid ") and "\n" not in msg, msg
    return msg


@pytest.mark.parametrize("changes, message", [
    ({"n_lgs": 0}, "invalid ho.n_lgs = 0: at least one laser guide star (a whole number 1 … 64)"),
    ({"n_lgs": 2.5}, "invalid ho.n_lgs = 2.5: at least one laser guide star"),
    ({"pitch_m": 0.6}, "invalid ho.pitch_m = 0.6: the DM pitch dm_pitch_m = 0.5 m"),
    ({"n_subapertures": 80}, "invalid ho.pitch_m = 0.5: at most the LGS sub-aperture D/n_subapertures = 39/80 = "
                             "0.4875 m"),
    ({"gain": 1.0}, "invalid ho.gain = 1.0: an integrator gain in (0, 1), the stable range for ho.delay_frames = 2"),
    ({"gain": 0.0}, "invalid ho.gain = 0.0: an integrator gain in (0, 1)"),
    ({"delay_frames": 3, "gain": 0.7}, "invalid ho.gain = 0.7: an integrator gain in (0, 0.618)"),
    ({"gain": "half"}, "invalid ho.gain = 'half': a number"),
    ({"frame_rate_hz": "fast"}, "invalid ho.frame_rate_hz = 'fast': a number Hz"),
    ({"lgs_noise_mas": -1.0}, "invalid ho.lgs_noise_mas = -1.0: must be ≥ 0.0 mas rms"),
    ({"lgs_height_m": 0.0}, "invalid ho.lgs_height_m = 0.0: must be > 0.0 m above the site"),
    ({"lgs_height_m": 20e3}, "invalid ho.lgs_height_m = 20000.0: above the highest turbulent layer"),
    ({"delay_frames": 0.5}, "invalid ho.delay_frames = 0.5: a whole number of frames 1 … 50"),
    ({"delay_frames": 2.5}, "invalid ho.delay_frames = 2.5: a whole number of frames 1 … 50"),
    ({"psd_n": 128}, "invalid ho.psd_n = 128: a grid reaching beyond the DM cut-off: psd_n·psd_dk_per_m/2 = 0.8 1/m "
                     "must exceed 1/(2·pitch) = 1 1/m (psd_n > 160)"),
    ({"psd_n": 513}, "invalid ho.psd_n = 513: an even whole number 16 … 4096"),
    ({"psd_n": 8192}, "invalid ho.psd_n = 8192: an even whole number 16 … 4096"),
    ({"psd_dk_per_m": 0.02}, "invalid ho.psd_dk_per_m = 0.02: at most 1/(2D) = 0.01282 1/m"),
    ({"psd_dk_per_m": 0.0}, "invalid ho.psd_dk_per_m = 0.0: must be > 0.0 1/m"),
    ({"optimisation_arcsec": []}, "invalid ho.optimisation_arcsec = []: a list of [x, y] directions in arcsec"),
    ({"optimisation_arcsec": [[1.0]]}, "invalid ho.optimisation_arcsec[0] = [1.0]: a list of [x, y] directions"),
    ({"optimisation_arcsec": [["a", 0]]}, "invalid ho.optimisation_arcsec[0][0] = 'a': a number"),
    # the key list gained ho.cone (issue #11's [ho].cone key): listed first, sorted
    ({"radius": 34.0}, "invalid ho.radius = 34.0: unknown key; allowed: cone, delay_frames, frame_rate_hz, gain"),
    ({"cone": "flat"}, "invalid ho.cone = 'flat': one of 'stretched', 'pupil_correlation'"),
    ({"cone": 1}, "invalid ho.cone = 1: one of 'stretched', 'pupil_correlation'"),
])
def test_bad_ho_values_name_the_key_the_value_and_what_is_allowed(changes, message):
    """Each loop that cannot be formed (no LGS, pitch larger than the sub-aperture, unstable
    integrator for the delay, a grid too coarse for the pitch or too short for the pupil's OTF,
    non-numeric values, unknown keys) gives one ValueError with the pinned text."""
    assert message in _ho_error(**changes)


def test_ho_must_be_a_section():
    with pytest.raises(ValueError, match=r"^invalid ho = 3: the \[ho\] section"):
        skycov.System.from_dict({"ho": 3})
    with pytest.raises(ValueError, match=r"^invalid ho = 3: a HighOrderLoopConfig"):
        skycov.System.harmoni_ltao(ho=3)


def test_fourier_spot_model_is_accepted_and_not_computed_at_construction():
    """spot.model = "fourier" validates and round-trips; nothing is computed until the spot is
    needed (System construction stays cheap), and it is the preset's spot."""
    s = skycov.System.harmoni_ltao(spot=skycov.NgsSpot(model="fourier"))
    assert s.spot.model == "fourier" and s._spot_table is None
    assert skycov.System.from_dict(tomllib.loads(s.to_toml())).spot.model == "fourier"
    assert skycov.System.harmoni_ltao().spot.model == "fourier"  # the preset default (issue #11)
    with pytest.raises(ValueError, match=r"^invalid spot\.model = 'fourierr': 'ltao' \(parametric\), 'table' or "
                                         r"'fourier'"):
        skycov.System.harmoni_ltao(spot=skycov.NgsSpot(model="fourierr"))


def test_frozen_section():
    """[ho] is immutable once validated: a change goes through dataclasses.replace (validated)."""
    ho = HighOrderLoopConfig()
    with pytest.raises(dataclasses.FrozenInstanceError):
        ho.gain = 0.9
    with pytest.raises(ValueError, match=r"^invalid ho\.gain = 1\.5"):
        dataclasses.replace(ho, gain=1.5)


def test_with_keeps_the_high_order_loop():
    """System.with_ replaces one argument and keeps the others, [ho] included; a new dm_pitch_m
    carries ho.pitch_m along (one pitch); an unknown argument is named. Exact."""
    ho = HighOrderLoopConfig(n_lgs=4, gain=0.3)
    s = skycov.System.harmoni_ltao(ho=ho)
    t = s.with_(loop=dataclasses.replace(s.loop, windshake_rms_mas=100.0))
    assert t.ho == s.ho and t.loop.windshake_rms_mas == 100.0
    u = s.with_(dm_pitch_m=0.45)
    assert (u.dm_pitch_m, u.ho.pitch_m, u.ho.n_lgs) == (0.45, 0.45, 4)
    with pytest.raises(ValueError, match=r"^invalid hoo = 1: unknown System argument"):
        s.with_(hoo=1)


def test_cone_key_reaches_the_fourier_model_and_round_trips(tmp_path):
    """[ho].cone: "stretched" by default (not handed over: HighOrderLoop's own default), and
    "pupil_correlation" written, read back, handed to skycov.fourier.HighOrderLoop, and a
    different residual: on axis the pupil-correlation cone is the pessimistic one for an LGS
    ring (docs/conventions.md), its tomography variance above the stretched one's. HARMONI's ring
    on a 192² grid: 5849 vs 71711 nm² (regression pins at 1 %; the physics checked is the
    ordering and that the key reaches the model; fitting, independent of the cone, is equal)."""
    s = skycov.System.harmoni_ltao()
    assert s.ho.cone == "stretched" and "cone" not in s.high_order_loop_kwargs()
    assert s.high_order_loop().cone == "stretched"
    ho = dataclasses.replace(s.ho, cone="pupil_correlation", psd_n=192)
    t = skycov.System.harmoni_ltao(ho=ho)
    t.to_toml(tmp_path / "c.toml")
    back = skycov.System.from_toml(tmp_path / "c.toml")
    assert back.ho.cone == "pupil_correlation" and back.high_order_loop_kwargs()["cone"] == "pupil_correlation"
    assert back.high_order_loop().cone == "pupil_correlation"
    from skycov import fourier

    u = skycov.System.harmoni_ltao(ho=dataclasses.replace(s.ho, psd_n=192))
    var = {}
    for name, sys_ in (("stretched", u), ("pupil_correlation", back)):
        p = fourier.residual_psd(sys_.high_order_loop(), sys_.atmosphere, sys_.telescope, (0.0, 0.0),
                                 **sys_.psd_grid())
        var[name] = p.variance_nm2()
    assert var["pupil_correlation"]["tomography"] > 1.5 * var["stretched"]["tomography"] > 0, var
    assert var["stretched"]["tomography"] == pytest.approx(5849.0, rel=0.01)
    assert var["pupil_correlation"]["tomography"] == pytest.approx(71711.0, rel=0.01)
    assert var["pupil_correlation"]["fitting"] == pytest.approx(var["stretched"]["fitting"], rel=1e-12)
