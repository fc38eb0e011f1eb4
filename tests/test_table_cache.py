"""The prepared tables shared between systems (skycov.system.table_cache, issue #13): a change of
any input the Fourier spot table or a science table reads computes a new table, a change of
anything else shares the table, and a shared table is bit for bit the one a fresh computation
gives (the independent truth here: skycov.system.fourier_spot.tabulate and science.tabulate
called directly on the changed system, bypassing the cache). Exact equality throughout: the cache
must not move any number. The systems are cheap (an 8 m pupil, a 56² PSD grid, a 10″ field:
~0.1 s a table) and keep the preset's physical noise model unless a case says otherwise."""

from __future__ import annotations

import dataclasses
import math
import threading
import time

import numpy as np
import pytest

import skycov
from skycov.system import HighOrderLoopConfig, fourier_spot, physics, science, table_cache
from skycov.system.pickoff import Pickoff


@pytest.fixture(autouse=True)
def _empty_cache():
    table_cache.clear()
    yield
    table_cache.clear()


def cheap(**kw) -> skycov.System:
    """HARMONI's sections on an 8 m pupil with a 56² grid at 0.05/m (reaching 1.4/m beyond the DM
    cut-off 1/(2·0.5 m) and, for a 0.4 m pitch, 1.25/m) over a 10″ field: three spot nodes."""
    args = dict(telescope=skycov.Telescope(8.0, 0.14), field_radius_arcsec=10.0,
                ho=HighOrderLoopConfig(n_subapertures=16, psd_n=56, psd_dk_per_m=0.05))
    args.update(kw)
    return skycov.System.harmoni_ltao(**args)


def _lowfs(**c):
    return lambda s: s.with_(lowfs=dataclasses.replace(s.lowfs, **c))


def _ho(**c):
    return lambda s: s.with_(ho=dataclasses.replace(s.ho, **c))


def _atm(**c):
    def f(s):
        a = s.atmosphere
        layers = dict(heights_m=a.heights_m, weights=a.weights, wind_speed_mps=a.wind_speed_mps,
                      wind_dir_deg=a.wind_dir_deg)
        other = dict(r0_m=a.r0_m, L0_m=a.L0_m, zenith_deg=a.zenith_deg)
        for k, v in c.items():
            if k in layers:
                layers[k] = v(layers[k])
            else:
                other[k] = v
        return s.with_(atmosphere=skycov.Atmosphere(**layers, **other, name=a.name))
    return f


def _first(factor, renormalise=False):
    """Scale a profile's first layer (its ground layer) by ``factor`` (weights: renormalised)."""
    def f(v):
        v = np.concatenate([[v[0] * factor], v[1:]])
        return v / v.sum() if renormalise else v
    return f


#: every input of the Fourier spot table (skycov.system.table_cache.spot_key): each change misses
SPOT_INPUTS = {
    "ho.n_lgs": _ho(n_lgs=4), "ho.lgs_radius_arcsec": _ho(lgs_radius_arcsec=30.0),
    "ho.lgs_height_m": _ho(lgs_height_m=95e3), "ho.frame_rate_hz": _ho(frame_rate_hz=600.0),
    "ho.delay_frames": _ho(delay_frames=1), "ho.gain": _ho(gain=0.4), "ho.lgs_noise_mas": _ho(lgs_noise_mas=30.0),
    "ho.optimisation_arcsec": _ho(optimisation_arcsec=((5.0, 0.0),)), "ho.cone": _ho(cone="pupil_correlation"),
    "dm_pitch_m": lambda s: s.with_(dm_pitch_m=0.4), "ho.psd_n": _ho(psd_n=60),
    "ho.psd_dk_per_m": _ho(psd_dk_per_m=0.045),
    "atmosphere.r0_m": _atm(r0_m=0.12), "atmosphere.L0_m": _atm(L0_m=50.0),
    "atmosphere.zenith_deg": _atm(zenith_deg=30.0), "atmosphere.heights_m": _atm(heights_m=lambda h: h + 10.0),
    "atmosphere.weights": _atm(weights=_first(1.5, True)),
    "atmosphere.wind_speed_mps": _atm(wind_speed_mps=_first(1.5)),
    "atmosphere.wind_dir_deg": _atm(wind_dir_deg=lambda d: d + 10.0),
    "telescope.diameter_m": lambda s: s.with_(telescope=skycov.Telescope(9.0, 0.14)),
    "telescope.obstruction": lambda s: s.with_(telescope=skycov.Telescope(8.0, 0.2)),
    "field_radius_arcsec": lambda s: s.with_(field_radius_arcsec=12.0),
    "lowfs.n_subapertures": _lowfs(n_subapertures=2), "lowfs.band": _lowfs(band="K"),
    "lowfs.noise_model": _lowfs(noise_model="analytic"), "lowfs.pixel_scale_mas": _lowfs(pixel_scale_mas=6.0),
    "lowfs.window_px": _lowfs(window_px=6), "lowfs.centroider": _lowfs(centroider="quad_cell"),
}
#: changes the spot table does not read: each one shares the table
SPOT_OUTSIDE = {
    "lowfs.read_noise_e": _lowfs(read_noise_e=2.0), "lowfs.qe": _lowfs(qe=0.7),
    "lowfs.throughput": _lowfs(throughput=0.2),
    "lowfs.dark_e_per_s": _lowfs(dark_e_per_s=10.0), "lowfs.excess_noise": _lowfs(excess_noise=1.0),
    "lowfs.sky_mag_per_arcsec2": _lowfs(sky_mag_per_arcsec2={"H": 13.0}),
    "lowfs.delay_frames": _lowfs(delay_frames=3.0),
    "lowfs.snr_min": _lowfs(snr_min=5.0), "lowfs.fill_threshold": _lowfs(fill_threshold=0.7),
    "lowfs.frame_rates_hz": _lowfs(frame_rates_hz=(100.0, 500.0)), "lowfs.mag_system": _lowfs(mag_system="ab"),
    "loop": lambda s: s.with_(loop=skycov.LoopConfig(controller="integrator")),
    "loop.floor": lambda s: s.with_floor("none"),
    "reconstruction": lambda s: s.with_(reconstruction=skycov.Reconstruction(kind="glao")),
    "pickoff": lambda s: s.with_(pickoff=Pickoff(max_ngs=1)), "name": lambda s: s.with_(name="other"),
    "ho.n_subapertures": _ho(n_subapertures=12),  # validated, not read: the pitch is the sub-aperture
    "spot.onaxis_residual_nm": lambda s: s.with_(spot=dataclasses.replace(s.spot, onaxis_residual_nm=300.0)),
    "science": lambda s: s.with_(science=skycov.ScienceConfig(bands=("K",), spaxel_mas=4.0)),
    "atmosphere.name": lambda s: s.with_(atmosphere=skycov.Atmosphere(
        s.atmosphere.heights_m, s.atmosphere.weights, s.atmosphere.wind_speed_mps, s.atmosphere.wind_dir_deg,
        s.atmosphere.r0_m, s.atmosphere.L0_m, s.atmosphere.zenith_deg, name="renamed")),
}
#: the window response's inputs are read only with the physical noise model
ANALYTIC_OUTSIDE = ("lowfs.pixel_scale_mas", "lowfs.window_px", "lowfs.centroider")


def _counts(which: str) -> tuple[int, int]:
    i = table_cache.info()[which]
    return i["hits"], i["misses"]


def _same_rows(a: list[dict], b: list[dict]) -> bool:
    """Rows equal bit for bit (NaN fields equal where both are NaN)."""
    def same(x, y):
        return x == y or (isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y))
    if len(a) != len(b):
        return False
    return all(r.keys() == q.keys() and all(same(r[k], q[k]) for k in r) for r, q in zip(a, b, strict=True))


@pytest.mark.parametrize("name", sorted(SPOT_INPUTS))
def test_a_change_of_a_spot_input_misses(name):
    base = cheap()
    base.spot_table()
    changed = SPOT_INPUTS[name](base)
    rows = changed.spot_table()
    assert _counts("spot") == (0, 2), name
    assert table_cache.spot_key(changed) != table_cache.spot_key(base)
    assert not _same_rows(rows, base.spot_table()), name  # and it is read: the table moves


def test_a_change_of_the_response_constants_misses(monkeypatch):
    base = cheap()
    base.spot_table()
    monkeypatch.setattr(fourier_spot, "RESPONSE_SEED", fourier_spot.RESPONSE_SEED + 1)
    cheap().spot_table()
    assert _counts("spot") == (0, 2)
    # the response's frames, crop and screens are window_response's keyword defaults
    monkeypatch.setitem(fourier_spot.window_response.__kwdefaults__, "frames", 32)
    cheap().spot_table()
    assert _counts("spot") == (0, 3)


@pytest.mark.parametrize("name", sorted(SPOT_OUTSIDE))
def test_a_change_outside_the_spot_inputs_hits(name):
    base = cheap()
    rows = base.spot_table()
    changed = SPOT_OUTSIDE[name](base)
    assert _same_rows(changed.spot_table(), rows)
    assert _counts("spot") == (1, 1), name


@pytest.mark.parametrize("name", ANALYTIC_OUTSIDE)
def test_the_window_is_outside_the_analytic_spot_inputs(name):
    base = cheap(lowfs=skycov.LowOrderWFS(noise_model="analytic"))
    base.spot_table()
    SPOT_INPUTS[name](base).spot_table()
    assert _counts("spot") == (1, 1), name


#: the science table reads the PSD's inputs (the spot table's first ones) and [science]
SCIENCE_INPUTS = {k: v for k, v in SPOT_INPUTS.items() if k.split(".")[0] in ("ho", "dm_pitch_m", "atmosphere",
                                                                                 "telescope")}
SCIENCE_INPUTS |= {"science.bands": lambda s: s.with_(science=skycov.ScienceConfig(bands=("H",))),
                   "science.spaxel_mas": lambda s: s.with_(science=skycov.ScienceConfig(spaxel_mas=20.0))}
SCIENCE_OUTSIDE = {k: v for k, v in {**SPOT_INPUTS, **SPOT_OUTSIDE}.items()
                   if k not in SCIENCE_INPUTS and k != "science"}
SCIENCE_OUTSIDE["spot.model"] = lambda s: s.with_(spot=dataclasses.replace(s.spot, model="ltao"))


@pytest.mark.parametrize("name", sorted(SCIENCE_INPUTS))
def test_a_change_of_a_science_input_misses(name):
    base = cheap()
    base.science_table()
    SCIENCE_INPUTS[name](base).science_table()
    assert _counts("science") == (0, 2), name


@pytest.mark.parametrize("name", sorted(SCIENCE_OUTSIDE))
def test_a_change_outside_the_science_inputs_hits(name):
    base = cheap()
    t = base.science_table()
    changed = SCIENCE_OUTSIDE[name](base)
    u = changed.science_table()
    assert _counts("science") == (1, 1), name
    assert u.psd is t.psd and u is not t  # the shared (read-only) PSD in the caller's own container


def test_a_direction_is_a_science_input():
    s = cheap()
    s.science_table()
    s.science_table((5.0, 0.0))
    s.with_(name="copy").science_table((5.0, 0.0))
    assert _counts("science") == (1, 2)


def test_a_shared_table_is_a_fresh_computation_bit_for_bit():
    # Physical noise (the window response on every node): the read noise, the controller and the
    # arms are outside both tables, so the changed system takes the base's; the truth is each
    # table's own function on the changed system, outside the cache.
    base = cheap()
    base.spot_table(), base.science_table()
    changed = base.with_(lowfs=dataclasses.replace(base.lowfs, read_noise_e=3.0),
                         loop=skycov.LoopConfig(controller="integrator"), pickoff=Pickoff(max_ngs=1))
    assert physics.noise_model(changed) == "physical"
    rows, tables = changed.spot_table(), changed.science_table()
    assert _counts("spot") == (1, 1) and _counts("science") == (1, 1)
    fresh_rows = fourier_spot.tabulate(changed)
    assert "floor_r" in rows[0] and _same_rows(rows, fresh_rows)
    fresh = science.tabulate(changed)
    np.testing.assert_array_equal(tables.psd, fresh.psd)
    assert tables.dk == fresh.dk and tables.keys() == fresh.keys()
    for band in fresh:
        np.testing.assert_array_equal(tables[band].strehl_table, fresh[band].strehl_table)
        np.testing.assert_array_equal(tables[band].energy_table, fresh[band].energy_table)


def test_results_with_the_cache_equal_results_without_it():
    # Everything the tables give a run: the kernel's per-star arrays (physics.star_arrays, the one
    # builder of the coverage, the asterism evaluation and the studies: Strehl, widths, window
    # responses), the science columns (interpolated) and the direct science metrics; the Rust
    # preparation reads neither table. A system whose spot table comes from a base system against
    # the same system in an empty cache. Its science table is computed alone (the spot table is a
    # hit, so its PSD comes from residual_psd, not from the spot's field_psds): the same
    # per-direction computation, bit for bit.
    x, y, mags = np.array([0.0, 4.0, -7.0]), np.array([2.0, -6.0, 1.0]), {"H": np.array([13.0, 15.5, 17.0])}

    def evaluate(s):
        arrays = physics.star_arrays(s, x, y, s.star_flux(mags), mags)
        cols = science.columns(s, np.array([0.0, 3.0, 30.0]), np.array([1.0, 0.5, 250.0]))
        return arrays, cols, science.direct(s, 2.0, 3.0)

    base = cheap()
    base.with_(science=skycov.ScienceConfig(bands=("H",))).spot_table()  # shares the spot table only
    shared = base.with_(lowfs=dataclasses.replace(base.lowfs, read_noise_e=2.0))
    with_cache = evaluate(shared)
    assert _counts("spot") == (1, 1) and _counts("science") == (0, 1)
    table_cache.clear()
    alone = evaluate(cheap(lowfs=dataclasses.replace(base.lowfs, read_noise_e=2.0)))
    assert _counts("spot") == (0, 1) and _counts("science") == (0, 1)
    assert len(alone[0]) == 7  # the window responses too (physical noise)
    for a, b in zip(with_cache[0], alone[0], strict=True):
        np.testing.assert_array_equal(a, b)
    assert with_cache[1].keys() == alone[1].keys()
    for k in alone[1]:
        np.testing.assert_array_equal(with_cache[1][k], alone[1][k])
    assert with_cache[2] == alone[2]


def test_no_caller_can_alter_another_systems_table():
    a = cheap()
    rows = a.spot_table()
    rows[0]["strehl"] = -1.0
    rows.append({"band": "H"})
    b = a.with_(name="b")
    assert b.spot_table()[0]["strehl"] != -1.0 and len(b.spot_table()) == len(rows) - 1
    assert b.spot_table() is b.spot_table()  # a system keeps its own list
    t = a.science_table()
    with pytest.raises(ValueError, match="read-only"):
        t.psd[0, 0] = 1.0
    with pytest.raises(ValueError, match="read-only"):
        t["H"].strehl_table[0, 0] = 1.0
    t["H"].square_mas = 99.0  # the caller's own table object
    t.dk = 0.0
    u = b.science_table()
    assert u["H"].square_mas == a.science.spaxel_mas and u.dk == 0.05


def test_the_cache_is_bounded_lru(monkeypatch):
    monkeypatch.setattr(table_cache._SPOT, "size", 2)
    for r in (10.0, 11.0, 12.0):
        cheap(field_radius_arcsec=r).spot_table()
    assert table_cache.info()["spot"]["entries"] == 2
    cheap(field_radius_arcsec=12.0).spot_table()  # kept
    cheap(field_radius_arcsec=10.0).spot_table()  # the oldest: dropped
    assert _counts("spot") == (1, 4)
    assert table_cache.MAX_SPOT_TABLES == 64 and table_cache.MAX_SCIENCE_TABLES == 8


def test_threads_compute_a_table_once(monkeypatch):
    calls = []
    real = fourier_spot.tabulate

    def slow(system):
        calls.append(1)
        time.sleep(0.3)  # the other threads arrive while it computes
        return real(system)

    monkeypatch.setattr(fourier_spot, "tabulate", slow)
    base = cheap()
    systems = [base.with_(name=f"t{i}") for i in range(4)]
    out = [None] * 4

    def work(i):
        out[i] = systems[i].spot_table()

    threads = [threading.Thread(target=work, args=(i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(calls) == 1 and _counts("spot") == (3, 1)
    assert all(_same_rows(o, out[0]) for o in out)


def test_a_failed_computation_is_not_kept(monkeypatch):
    def fail(system):
        raise ValueError("invalid spot.model = 'fourier': a test failure")

    monkeypatch.setattr(fourier_spot, "tabulate", fail)
    with pytest.raises(ValueError, match="a test failure"):
        cheap().spot_table()
    monkeypatch.undo()
    assert cheap().spot_table() and _counts("spot") == (0, 1)


def test_clear_and_info_are_public():
    cheap().spot_table()
    assert skycov.system.table_cache_info()["spot"]["entries"] == 1
    skycov.system.clear_table_cache()
    assert skycov.system.table_cache_info()["spot"] == {"hits": 0, "misses": 0, "entries": 0, "max_entries": 64}
