"""The seam to the compiled core: its stub file matches the built module (mypy.stubtest), the
controller classes are typed (no unknown kind can exist; a bad parameter is named), sizes from
Python integers are refused by name before anything is allocated, and long calls are chunked
without changing a number (their Ctrl-C: tests/test_interrupt.py)."""

import itertools
import math
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from skycov import _core, asterism, control, covariance, coverage, psd, starfield, zernike

STUB = Path(__file__).resolve().parents[1] / "python" / "skycov" / "_core.pyi"


def test_stub_matches_the_built_module(tmp_path):
    # the stub alone (the package's Python sources are not under test here), checked against
    # the installed module: every name, signature, property and class flag must agree
    pkg = tmp_path / "stubs" / "skycov"
    pkg.mkdir(parents=True)
    (pkg / "__init__.pyi").write_text("")
    shutil.copy(STUB, pkg / "_core.pyi")
    env = dict(os.environ, MYPYPATH=str(tmp_path / "stubs"), MYPY_CACHE_DIR=str(tmp_path / "cache"))
    r = subprocess.run([sys.executable, "-m", "mypy.stubtest", "skycov._core"], cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "Success: no issues found in 1 module" in r.stdout


# -- controllers: typed, named errors ------------------------------------------------------------

NAN = float("nan")
BAD_PARAMETERS = [
    (lambda: _core.Controller.integrator(NAN), "invalid gain = NaN: must be finite"),
    (lambda: _core.Controller.integrator(0.3, math.inf), "invalid leak = inf: must be finite"),
    (lambda: _core.Controller.double_integrator_lead(NAN, 20.0, 4.0), "invalid gain = NaN: must be finite"),
    (lambda: _core.Controller.double_integrator_lead(0.1, NAN, 4.0), "invalid nu0_hz = NaN: must be finite"),
    (lambda: _core.Controller.double_integrator_lead(0.1, 20.0, -math.inf), "invalid a = -inf: must be finite"),
    (lambda: _core.Controller.lqg([], 1.0, 1.0), "invalid ar_coefs = []: an AR model needs at least one coefficient"),
    (lambda: _core.Controller.lqg([0.9, NAN], 1.0, 1.0), "invalid ar_coefs[1] = NaN: must be finite"),
    (lambda: _core.Controller.lqg([0.9], NAN, 1.0), "invalid innovation_var = NaN: must be finite"),
    (lambda: _core.Controller.lqg([0.9], 1.0, NAN), "invalid measurement_var = NaN: must be finite"),
    (lambda: _core.Controller.double_stage(NAN, 0.01), "invalid g4 = NaN: must be finite"),
    (lambda: _core.Controller.double_stage(0.4, NAN), "invalid g5 = NaN: must be finite"),
    (lambda: _core.Controller.cascaded(4, _core.Controller.integrator(0.3), 0.5, 0.3, 0.03),
     "invalid variant = 4: cascaded handover variants are 1, 2, 3"),
    (lambda: _core.Controller.cascaded(1, _core.Controller.double_stage(0.4, 0.01), 0.5, 0.3, 0.03),
     "invalid instrument = double stage: the instrument controller of a cascaded handover is a single-path "
     "controller (integrator, double integrator + lead, LQG)"),
    (lambda: _core.Controller.cascaded(2, _core.Controller.integrator(0.3), NAN, 0.3, 0.03),
     "invalid gamma = NaN: must be finite"),
    (lambda: _core.Controller.cascaded(2, _core.Controller.integrator(0.3), 0.5, NAN, 0.03),
     "invalid g4 = NaN: must be finite"),
    (lambda: _core.Controller.cascaded(2, _core.Controller.integrator(0.3), 0.5, 0.3, NAN),
     "invalid g5 = NaN: must be finite"),
    (lambda: _core.Mirrors(NAN, 500.0, 0.35, 10.0), "invalid low_pass_hz = NaN: must be finite"),
    (lambda: _core.Mirrors(10.0, 500.0, NAN, 10.0), "invalid m4_damping = NaN: must be finite"),
    # domains are the core's, checked when the loop is formed
    (lambda: control.Loop(control.Integrator(0.3, leak=1.5)), "invalid leak = 1.5: must be in [0, 1)"),
    (lambda: control.Loop(control.Integrator(0.3), mirrors=control.EltM4M5(low_pass_hz=-1.0)),
     "invalid low_pass_hz = -1: must be a finite number > 0"),
]


@pytest.mark.parametrize("build, message", BAD_PARAMETERS, ids=[m.split(" =")[0] for _, m in BAD_PARAMETERS])
def test_bad_controller_parameter_is_named(build, message):
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        build()


def test_unknown_controller_kind_cannot_cross():
    # no constructor from a name: only the per-kind static constructors make a Controller
    with pytest.raises(TypeError):
        _core.Controller()
    assert not any(hasattr(_core.Controller, n) for n in ("from_kind", "from_spec", "from_name"))
    # the old string codec is refused where controllers cross
    f, p = np.array([1.0, 10.0, 100.0]), np.array([1.0, 0.1, 0.01])
    with pytest.raises(TypeError):
        _core.Loop("lqg", [1.0, 1.0, 0.9], 500.0, 2.0)
    with pytest.raises(TypeError):
        _core.tune("lqg:unknown", f, p, 1.0, 500.0, 2.0, None, 6.0, 30.0)
    with pytest.raises(TypeError):
        _core.ControllerTable("bogus", f, p, [500.0], 2.0, None, 6.0, 30.0, 1e-2, 1e2, 4)
    # a kind, once made, is one of five, and a parameter of another kind does not exist
    kinds = {_core.Controller.integrator(0.3).kind, _core.Controller.double_integrator_lead(0.1, 20.0, 4.0).kind,
             _core.Controller.lqg([0.9], 1.0, 1.0).kind, _core.Controller.double_stage(0.4, 0.01).kind,
             _core.Controller.cascaded(1, _core.Controller.integrator(0.3), 0.5, 0.3, 0.03).kind}
    assert kinds == {"integrator", "double_integrator_lead", "lqg", "double_stage", "cascaded"}
    with pytest.raises(AttributeError, match="a controller of kind \"integrator\" has no g4"):
        _ = _core.Controller.integrator(0.3).g4


@pytest.mark.parametrize("c", [
    control.Integrator(0.3, 0.01),
    control.DoubleIntegratorLead(0.05, 20.0, 5.0),
    control.LQG((1.2, -0.3), 0.5, 2.0),
    control.DoubleStage(0.175, 0.093),
    control.CascadedHandover(1, control.DoubleIntegratorLead(0.05, 20.0, 5.0), 0.25, 0.3, 0.03),
    control.CascadedHandover(3, control.LQG((0.9,), 0.5, 2.0), 0.5),
])
def test_controller_round_trips_through_the_core(c):
    core = c._to_core()
    assert control._from_core(core, c) == c
    assert core == c._to_core() and core != _core.Controller.integrator(0.123)
    assert repr(core).startswith(f"Controller.{core.kind}(")
    m = control.EltM4M5(12.0)._to_core()
    assert (m.low_pass_hz, m.m4_hz, m.m4_damping, m.m5_hz) == (12.0, 500.0, 0.35, 10.0)
    assert m == _core.Mirrors(12.0, 500.0, 0.35, 10.0)


def test_margins_and_tuned_are_typed():
    loop = control.Loop(control.Integrator(0.4), 500.0, 2)
    core = loop._core.margins()
    assert isinstance(core, _core.Margins) and loop.margins() == control.Margins._from_core(core)
    f = np.linspace(0.5, 250.0, 500)
    t = _core.tune(_core.Controller.integrator(0.3), f, 1.0 / f**2, 0.01, 500.0, 2.0, None, 6.0, 30.0)
    assert isinstance(t, _core.Tuned) and t.controller.kind == "integrator"
    assert t.total_var == pytest.approx(t.residual_var + 0.01 * t.noise_propagation, rel=1e-12)
    assert t.margins.gain_db >= 6.0 and t.margins.phase_deg >= 30.0


# -- sizes from Python integers ------------------------------------------------------------------

F, P = np.array([1.0, 10.0, 100.0]), np.array([1.0, 0.1, 0.01])


@pytest.mark.parametrize("call, message", [
    (lambda: psd.timeseries(F, P, 500.0, 2**40), "invalid n = 1099511627776: must be an integer in [0, 268435456]"),
    (lambda: _core.psd_timeseries(F, P, 500.0, -1, 0, True), "invalid n = -1: must be an integer in [0, 268435456]"),
    (lambda: _core.psd_timeseries(F, P, 500.0, 2**70, 0, True),
     f"invalid n = {2**70}: an integer within ±2⁶³"),
    (lambda: _core.psd_timeseries(F, P, 500.0, 8, 2**64, True),
     f"invalid seed = {2**64}: must be an integer in [0, 2⁶⁴)"),
    (lambda: zernike.grid([2], 10**6),
     "invalid n_pix = 1000000: the grid (n_modes × n_pix²) must hold at most 268435456 values"),
    (lambda: zernike.grid([2], -3), "invalid n_pix = -3: need at least one pixel"),
    (lambda: psd.offload_transient(1e7, 500.0), "invalid n = 5000000000: must be an integer in [0, 268435456]"),
    (lambda: _core.bessel_j(-1, np.zeros(1)), "invalid n = -1: must be an integer in [0, "),
    (lambda: _core.slope_matrix(10**6, 0.3, 0.5, [2, 3]),
     "invalid n_subapertures = 1000000: the slope matrix (2·n² × n_modes) must hold at most 268435456 values"),
])
def test_sizes_from_python_are_bounded_by_name(call, message):
    with pytest.raises(ValueError, match=f"^{re.escape(message)}"):
        call()


# -- chunked long calls: same numbers, Ctrl-C stops them -----------------------------------------

def test_exact_covariance_chunks_share_one_quadrature(eso, elt):
    # 30 directions run in several chunks; each chunk carries the direction that sets the
    # call's largest separation, so row block i equals the two-direction call [a_i, a_far]
    rng = np.random.default_rng(3)
    da = [tuple(v) for v in rng.uniform(-40, 40, (30, 2))]
    db = [tuple(v) for v in rng.uniform(-40, 40, (3, 2))]
    m = covariance.zernike_covariance(eso, elt, [2, 3], da, db)
    far = int(np.argmax([max(math.hypot(b[0] - a[0], b[1] - a[1]) for b in db) for a in da]))
    for i in (0, 9, 29):
        rows = covariance.zernike_covariance(eso, elt, [2, 3], [da[i], da[far]], db)[:2]
        np.testing.assert_array_equal(m[2 * i:2 * i + 2], rows)


@pytest.fixture(scope="module")
def harmoni(harmoni_preset):
    return harmoni_preset  # System.harmoni_ltao(), prepared once for the session


def test_field_search_chunking_changes_no_number(harmoni):
    stars = starfield.random_fields(600, seed=11)
    whole = coverage.evaluate_fields(harmoni, stars, np.arange(600))
    for k in (0, 17, 599):
        one = coverage.evaluate_fields(harmoni, stars, np.array([k]))
        for c in whole.column_names:
            a, b = whole[c][k].as_py(), one[c][0].as_py()
            assert a == b or (a != a and b != b), (c, k, a, b)


def test_batch_evaluation_chunking_changes_no_number(harmoni):
    rng = np.random.default_rng(2)
    stars = [(float(x), float(y), {"H": float(h), "J": float(h) + 0.5, "K": float(h) - 0.2})
             for x, y, h in zip(rng.uniform(-40, 40, 9), rng.uniform(-40, 40, 9), rng.uniform(12, 19, 9), strict=True)]
    asts = [list(c) for k in (1, 2, 3) for c in itertools.combinations(range(9), k)]  # 129: several chunks
    whole = asterism.evaluate_asterisms(harmoni, stars, asts)
    for k in (0, 50, 128):
        one = asterism.evaluate_asterisms(harmoni, stars, [asts[k]])
        for c in whole.column_names:
            if c != "asterism_id":
                a, b = whole[c][k].as_py(), one[c][0].as_py()
                assert a == b or (a != a and b != b), (c, k, a, b)
