"""The system description (skycov.system): validation naming the TOML key, the TOML round trip
(tomli-w writer), the virtual-DM layer and the preparation's inputs."""

import math

import numpy as np
import pytest

import skycov
from skycov.system import virtual_dm_layer


def test_prediction_needs_the_mmse_and_round_trips(tmp_path):
    with pytest.raises(ValueError, match="reconstruction.prediction"):
        skycov.System.harmoni_ltao(reconstruction=skycov.Reconstruction(kind="glao", prediction=True))
    with pytest.raises(ValueError, match="reconstruction.prediction"):
        skycov.System.harmoni_ltao(reconstruction=skycov.Reconstruction(prediction="yes"))
    s = skycov.System.harmoni_ltao(reconstruction=skycov.Reconstruction(prediction=True))
    p = tmp_path / "pred.toml"
    s.to_toml(p)
    assert "prediction = true" in p.read_text()
    assert skycov.System.from_toml(p).reconstruction.prediction is True


def test_preset_round_trips_through_toml(tmp_path, harmoni):
    """System → TOML → System gives the same TOML content (numbers to 1e-12: the profile's
    weights are renormalised on reading) and the same jitter (1e-12)."""
    import tomllib

    p = tmp_path / "harmoni.toml"
    text = harmoni.to_toml(p)
    back = skycov.System.from_toml(p)

    def same(a, b):
        if isinstance(a, dict):
            assert a.keys() == b.keys()
            for k in a:
                same(a[k], b[k])
        elif isinstance(a, list):
            assert len(a) == len(b)
            for x, y in zip(a, b, strict=True):
                same(x, y)
        elif isinstance(a, float):
            assert a == pytest.approx(b, rel=1e-12)
        else:
            assert a == b

    same(tomllib.loads(back.to_toml()), tomllib.loads(text))
    stars = [(20.0, 5.0, {"H": 16.0})]
    assert skycov.evaluate_asterism(back, stars).jitter_mas == pytest.approx(
        skycov.evaluate_asterism(harmoni, stars).jitter_mas, rel=1e-12)


def test_system_errors_name_the_key(tmp_path):
    with pytest.raises(ValueError, match="lowfs.band"):
        skycov.System(lowfs=skycov.LowOrderWFS(band="Z"))
    with pytest.raises(ValueError, match="lowfs.excess_noise"):
        skycov.System(lowfs=skycov.LowOrderWFS(excess_noise=0.5))
    with pytest.raises(ValueError, match="loop.controller"):
        skycov.System(loop=skycov.LoopConfig(controller="pid"))
    with pytest.raises(ValueError, match="lowfs.frame_rates_hz"):
        skycov.System(lowfs=skycov.LowOrderWFS(frame_rates_hz=(500.0, 100.0)))
    p = tmp_path / "bad.toml"
    p.write_text('[lowfs]\nbandd = "H"\n')
    with pytest.raises(ValueError, match="lowfs.bandd"):
        skycov.System.from_toml(p)


def test_virtual_dm_layer_at_30_degrees_from_the_layers():
    """At z = 30° the virtual DM's upper layer sits at the turbulence-weighted mean height
    h̄ = (Σ w h^{5/3})^{3/5} above the site, i.e. at the range h̄/cos z along the line of sight
    (docs/conventions.md), computed here from the profile's layers; 1e-12 relative (one
    rounding path). The old default h̄/cos²z is 15 % higher (1/cos 30° = 1.1547)."""
    atm = skycov.Atmosphere.eso_median(zenith_deg=30.0)
    s = skycov.System.harmoni_ltao(atmosphere=atm, reconstruction=skycov.Reconstruction(kind="virtual_dm"))
    h, w = atm.heights_m, atm.weights
    h_bar = float(np.sum(w * h ** (5 / 3)) ** 0.6)
    cos_z = math.cos(math.radians(30.0))
    altitude, rng = virtual_dm_layer(s)
    assert altitude == pytest.approx(h_bar, rel=1e-12)
    assert rng == pytest.approx(h_bar / cos_z, rel=1e-12)
    assert atm.mean_range_m == pytest.approx(h_bar / cos_z, rel=1e-12)
    assert h_bar / cos_z**2 / rng == pytest.approx(1.1547005, rel=1e-6)  # the defect's 15 %
    # a given altitude is a height above the site too
    s2 = skycov.System.harmoni_ltao(atmosphere=atm, reconstruction=skycov.Reconstruction(
        kind="virtual_dm", vdm_altitude_m=8000.0))
    assert virtual_dm_layer(s2) == pytest.approx((8000.0, 8000.0 / cos_z), rel=1e-15)


def test_virtual_dm_layer_reaches_the_kernel_preparation():
    """The preparation hands the kernel the range h̄/cos z of the hand computation above
    (1e-12), for a cheap system (two frame rates, four noise nodes, the analytic noise model: the
    layer's range is the reconstruction's and the profile's (virtual_dm_layer), no noise model's;
    the physical response at 30° of zenith would be a new Fourier spot table of ≈ 35 CPU-s of
    frames nothing here reads)."""
    atm = skycov.Atmosphere.eso_median(zenith_deg=30.0)
    s = skycov.System.harmoni_ltao(atmosphere=atm, reconstruction=skycov.Reconstruction(kind="virtual_dm"),
                                   lowfs=skycov.LowOrderWFS(frame_rates_hz=(100.0, 500.0), noise_model="analytic"),
                                   loop=skycov.LoopConfig(controller="integrator", n_noise=4))
    h_bar = float(np.sum(atm.weights * atm.heights_m ** (5 / 3)) ** 0.6)
    prep = s.prepared()
    assert prep.vdm_range_m == pytest.approx(h_bar / math.cos(math.radians(30.0)), rel=1e-12)
    assert prep.vdm_altitude_m == pytest.approx(h_bar, rel=1e-12)


def _toml_error(tmp_path, text):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(ValueError) as err:
        skycov.System.from_toml(p)
    return str(err.value)


@pytest.mark.parametrize("text, message", [
    ("[loop]\nvibrations = 3\n",
     "invalid loop.vibrations = 3: a list of tables {axis, f0_hz, rms_mas, damping}, not a int"),
    ("[loop]\nvibrations = [3]\n", "invalid loop.vibrations[0] = 3: a table {axis, f0_hz, rms_mas, damping}"),
    ("lowfs = 3\n", "invalid lowfs = 3: the [lowfs] section (a [section] or { … } table), not a int"),
    ("loop = \"fast\"\n", "invalid loop = 'fast': the [loop] section (a [section] or { … } table), not a str"),
    ("telescope = 39\n", "invalid telescope = 39: the [telescope] section"),
    ("atmosphere = 1\n", "invalid atmosphere = 1: the [atmosphere] section"),
    ("[lowfs]\nframe_rates_hz = [\"100\", \"200\"]\n", "invalid lowfs.frame_rates_hz[0] = '100': a number"),
    ("[lowfs]\nframe_rates_hz = [100, 50]\n",
     "invalid lowfs.frame_rates_hz = [100.0, 50.0]: a non-empty, strictly increasing list of rates > 0 Hz"),
    ("[loop]\nnoise_var_range_mas2 = [1.0]\n",
     "invalid loop.noise_var_range_mas2 = [1.0]: (low, high) per-frame noise variances in mas², 0 < low < high"),
    ("[loop]\nnoise_var_range_mas2 = 5\n", "invalid loop.noise_var_range_mas2 = 5: (low, high)"),
    ("[loop]\nwindshake = \"no\"\n", "invalid loop.windshake = 'no': true or false"),
    ("[spot]\nmodel = \"table\"\ntable = 3\n", "invalid spot.table = 3: a list of tables"),
    ("[telescope]\ndiamter_m = 40\n",
     "invalid telescope.diamter_m = 40: unknown key; allowed: diameter_m, obstruction"),
])
def test_bad_toml_sections_name_the_key_the_value_and_what_is_allowed(tmp_path, text, message):
    """Each bad document of issue #10 gives one ValueError whose message starts with the
    pinned text (key, value, what is allowed) — no AttributeError/TypeError traceback."""
    assert message in _toml_error(tmp_path, text)


def test_non_utf8_system_file_names_the_file(tmp_path):
    p = tmp_path / "latin1.toml"
    p.write_bytes('name = "Besançon"\n'.encode("latin-1"))
    with pytest.raises(ValueError, match=r"invalid system file .*latin1\.toml: not UTF-8 text"):
        skycov.System.from_toml(p)


def test_toml_is_written_by_tomli_w_and_reads_back_exactly(tmp_path):
    """The writer is tomli-w: the document it writes parses (tomllib) to the dict of
    skycov.system.toml_io.to_dict, and a system with vibrations, a spot table, per-band
    throughput and L0 = inf reads back to the same TOML text (exact)."""
    import tomllib

    from skycov.system import toml_io

    s = skycov.System.harmoni_ltao(
        atmosphere=skycov.Atmosphere.eso_median(zenith_deg=20.0).with_(L0_m=float("inf")),
        lowfs=skycov.LowOrderWFS(throughput={"H": 0.25, "J": 0.3}),
        spot=skycov.NgsSpot(model="table", table=[{"distance_arcsec": 0.0, "band": "H", "strehl": 0.5,
                                                    "fwhm_mas": 20.0},
                                                   {"distance_arcsec": 60.0, "band": "H", "strehl": 0.2,
                                                    "fwhm_mas": 30.0}]),
        loop=skycov.LoopConfig(vibrations=[{"axis": "x", "f0_hz": 40.0, "rms_mas": 2.0}]),
        reconstruction=skycov.Reconstruction(kind="virtual_dm", vdm_altitude_m=6000.0))
    p = tmp_path / "s.toml"
    text = s.to_toml(p)
    assert tomllib.loads(text) == tomllib.loads(__import__("tomli_w").dumps(toml_io.to_dict(s)))
    back = skycov.System.from_toml(p)
    assert back.to_toml() == text
    assert math.isinf(back.atmosphere.L0_m) and back.loop.vibrations[0]["damping"] == 0.05
    assert back.reconstruction.vdm_altitude_m == 6000.0 and back.lowfs.throughput["H"] == 0.25


def test_prepared_system_is_built_in_one_core_call_with_typed_inputs():
    """The preparation crosses the seam once, with typed classes (no strings): the core's
    tables are those of a ControllerTable built directly on the same inputs (the integrator's
    family scan is deterministic: exact), the wind comes from the profile inside the core (the
    horizon table exists), n_valid is the slope matrix's, and the open-loop variance is the
    numpy trapezoid of the disturbance (exact: the same arithmetic)."""
    from skycov import _core, control, psd

    s = skycov.System.harmoni_ltao(lowfs=skycov.LowOrderWFS(frame_rates_hz=(100.0, 500.0)),
                                   loop=skycov.LoopConfig(controller="integrator", n_noise=4))
    prep = s.prepared()
    assert isinstance(prep, skycov.system.PreparedSystem) and skycov.system.Prepared is skycov.system.PreparedSystem
    core = prep.core
    assert core.horizon and not core.predict and core.reconstructor == _core.Reconstructor.mmse()
    assert core.n_valid == prep.n_valid == 1  # the 1×1 sensor
    assert core.covariance.modes == [2, 3]
    f, comps = prep.f_hz, prep.disturbance["y"]
    direct = control.ControllerTable(control.Integrator(0.3), f, comps[0] + comps[1] + comps[2], [100.0, 500.0],
                                     noise_var_range=s.loop.noise_var_range_mas2, n_noise=4,
                                     delay_frames=s.lowfs.delay_frames, mirrors=s.loop.mirror_model())
    nodes = prep.tables["y"].noise_nodes
    np.testing.assert_array_equal(nodes, direct.noise_nodes)
    r = np.repeat([0, 1], nodes.size)
    got = prep.tables["y"].lookup_many(r, np.tile(nodes, 2))
    want = direct.lookup_many(r, np.tile(nodes, 2))
    # the prepared table books the atmosphere at each node's horizon: its residual differs,
    # its noise propagation (the same controllers) does not
    np.testing.assert_array_equal(got[2], want[2])
    static = psd.turbulence_static_variance(s.atmosphere, s.telescope)
    assert core.open_loop[1] == [psd.rms(f, comps[0]) ** 2 + static, psd.rms(f, comps[1]) ** 2,
                                 psd.rms(f, comps[2]) ** 2]


def test_typed_seam_classes_and_their_errors():
    """Centroider and Reconstructor are typed classes (their kind and parameters read back);
    bad values are named with the value and what is allowed."""
    from skycov import _core

    assert _core.Centroider.cog(6).window_px == 6 and _core.Centroider.cog(6).kind == "cog"
    assert _core.Centroider.quad_cell().window_px is None
    assert _core.Reconstructor.virtual_dm(9000.0).range_m == 9000.0
    assert _core.Reconstructor.glao().kind == "glao" and _core.Reconstructor.mmse().range_m is None
    with pytest.raises(ValueError, match=r"invalid range_m = -1: a finite range ≥ 0 m"):
        _core.Reconstructor.virtual_dm(-1.0)
    with pytest.raises(ValueError, match=r"invalid window_px = -3"):
        _core.Centroider.cog(-3)
    with pytest.raises(ValueError, match=r"invalid n_noise = -1"):
        _core.LoopSpec([100.0], 2.0, None, 6.0, 30.0, 1e-4, 1e4, -1)


def test_budget_columns_name_the_temporal_term():
    """The kernel's budget columns call the controller's residual on the turbulence
    'temporal' (as the Python tables do): temporal_x/_y, no atmosphere_x/_y; for an asterism
    without usable star the columns carry the open-loop variance of the preparation (exact)."""
    s = skycov.System.harmoni_ltao(lowfs=skycov.LowOrderWFS(frame_rates_hz=(100.0, 500.0)),
                                   loop=skycov.LoopConfig(controller="integrator", n_noise=4))
    prep = s.prepared()
    faint = tuple(np.array([v]) for v in (1e-5, 0.0, 1e-6, 0.3, 1e-7, 2.5e-6))
    b, _ = prep.core.with_noise_model("analytic").evaluate(faint, (0.0, 0.0))  # six arrays: analytic
    assert "temporal_x" in b and "atmosphere_x" not in b
    assert not b["valid"][0]
    assert [b["temporal_x"][0], b["windshake_x"][0], b["vibration_x"][0]] == prep.open_loop[0]
