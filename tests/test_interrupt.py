"""Ctrl-C during the seconds-long preparation of a system stops it (issue 14): the core's
long builds poll a cancellation hook that the binding raises on SIGINT."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

PREPARE = """
import sys, time
import skycov
system = skycov.System.harmoni_ltao()
print("ready", flush=True)
try:
    system.prepared()
except KeyboardInterrupt:
    print("interrupted", time.process_time(), flush=True)
    sys.exit(42)
print("finished", flush=True)
"""


# A Python started with SIGINT ignored (any child of a shell's background job: `cmd &`)
# inherits SIG_IGN and installs no KeyboardInterrupt handler; a user's terminal Ctrl-C always
# has one, so each child restores it first and the test checks the binding, not its parent.
DEFAULT_SIGINT = "import signal; signal.signal(signal.SIGINT, signal.default_int_handler)\n"


def _cpu_seconds(pid: int) -> float:
    """User + system CPU time of process ``pid`` (all its threads) from /proc/<pid>/stat; NaN
    without /proc (macOS: the CPU check is then skipped)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
    except FileNotFoundError:
        return float("nan")
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def interrupt_after(code: str, seconds: float):
    """Run ``code`` in a child Python (with Python's own SIGINT handler), send SIGINT ``seconds``
    after it prints "ready"; returns (return code, stdout, stderr, seconds from the signal to the
    exit, CPU seconds the child spent after the signal), or None when the child had already
    finished (nothing to interrupt). The child prints "interrupted <its process_time()>"."""
    p = subprocess.Popen([sys.executable, "-c", DEFAULT_SIGINT + code],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "ready"
        time.sleep(seconds)
        if p.poll() is not None:
            return None
        cpu0 = _cpu_seconds(p.pid)
        t0 = time.monotonic()
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=60)
        elapsed = time.monotonic() - t0
        words = out.split()
        cpu_after = float(words[-1]) - cpu0 if len(words) >= 2 and words[-2] == "interrupted" else float("inf")
        return p.returncode, out, err, elapsed, cpu_after
    finally:
        if p.poll() is None:
            p.kill()


def assert_stopped_within(got, bound_s: float, threads: int = 1) -> None:
    """The child stopped on the signal: exit 42 after "interrupted", having spent less than
    ``bound_s`` × ``threads`` CPU-seconds after the signal (the work it did before noticing it:
    load-independent), and within ``bound_s`` of wall time unless the machine is loaded (load
    average above its cores: then the wall time measures the scheduler's queue, not the
    binding — CI of 2026-12-22 under a load of 17 saw 2.07 s with a quiet-machine 0.1 s)."""
    assert got is not None, "the call ended before the signal: nothing tested"
    rc, out, err, elapsed, cpu_after = got
    assert rc == 42, (out, err)
    assert "interrupted" in out, (out, err)
    assert not cpu_after >= bound_s * threads, f"{cpu_after:.2f} CPU-s after SIGINT ({elapsed:.2f} s wall)"
    if os.getloadavg()[0] <= (os.cpu_count() or 1):
        assert elapsed < bound_s, f"{elapsed:.2f} s from SIGINT to exit"


@pytest.mark.skipif(sys.platform == "win32", reason="SIGINT to a child process is POSIX")
def test_sigint_stops_the_preparation_within_two_seconds():
    assert_stopped_within(interrupt_after(PREPARE, 1.0), 2.0, threads=os.cpu_count() or 1)


LONG_CALLS = {
    # half the largest allowed size (2^27 samples): seconds of work without a cancellation
    # hook, so the binding abandons the computation on Ctrl-C instead of waiting for it
    "timeseries": "import numpy as np; from skycov import psd; f = np.geomspace(0.01, 250, 200); "
                  "work = lambda: psd.timeseries(f, 1 / f, 500.0, 2**26)",
    "simulate": "import numpy as np; from skycov import control; "
                "lp = control.Loop(control.Integrator(gain=0.4), frame_rate_hz=500.0, delay_frames=2); "
                "d = np.zeros(2**26); work = lambda: lp.simulate(d)",
}


@pytest.mark.skipif(sys.platform == "win32", reason="SIGINT to a child process is POSIX")
@pytest.mark.parametrize("name", sorted(LONG_CALLS))
def test_sigint_stops_a_long_call_without_hook_within_two_seconds(name):
    """Ctrl-C 0.5 s into a large time series or loop simulation: KeyboardInterrupt reaches
    Python within 2 s (the binding polls signals every 50 ms)."""
    code = (LONG_CALLS[name] + "\nimport sys, time\nprint('ready', flush=True)\ntry:\n    work()\n"
            "except KeyboardInterrupt:\n    print('interrupted', time.process_time(), flush=True)\n    sys.exit(42)\n"
            "print('finished', flush=True)\n")
    got = interrupt_after(code, 0.5)
    if got is None:
        pytest.skip("the call finished within 0.5 s on this machine: nothing to interrupt")
    assert_stopped_within(got, 2.0)


SEARCH = """
import sys, time
import numpy as np
import skycov
# the analytic noise model from the start: the synthetic six-array stars below need it (the
# physical core refuses six arrays), and the preparation then skips the physical response's
# frames (≈ 35 CPU-s) that this search never reads
lowfs = skycov.LowOrderWFS(noise_model="analytic")
prep = skycov.System.harmoni_ltao(lowfs=lowfs).prepared()
n_fields, per = 400_000, 6
rng = np.random.default_rng(0)
n = n_fields * per
x, y = rng.uniform(-1.2e-4, 1.2e-4, (2, n))
stars = (x, y, np.full(n, 2e4), np.full(n, 0.3), np.full(n, 1e-7), np.full(n, 2.5e-6))
offsets = np.arange(0, n + 1, per, dtype=np.int64)
print("ready", flush=True)
try:
    prep.core.search_fields(stars, offsets, (0.0, 0.0), 1e-5, 6, 3)
except KeyboardInterrupt:
    print("interrupted", time.process_time(), flush=True)
    sys.exit(42)
print("finished", flush=True)
"""


@pytest.mark.skipif(sys.platform == "win32", reason="SIGINT to a child process is POSIX")
def test_ctrl_c_stops_the_field_search_within_a_second():
    """Ctrl-C 0.5 s into a 400 000-field search (tens of seconds of work): the binding's chunks
    aim at 0.2 s and it checks for signals between them, so KeyboardInterrupt reaches Python
    within 1.5 s (a chunk plus the interpreter's start of the exception). The HARMONI preset
    with the analytic noise model (the search's chunks and signal checks are the same code for
    either model; the stars are six-array, which the physical model refuses anyway)."""
    assert_stopped_within(interrupt_after(SEARCH, 0.5), 1.5, threads=os.cpu_count() or 1)


NUMPY_INIT = """
import sys
import numpy as np


def trace(frame, event, arg):
    # a Ctrl-C delivered while numpy's version check runs, which rust-numpy's first use executes
    if event == "call" and frame.f_code.co_filename.replace("\\\\", "/").endswith("numpy/lib/_version.py"):
        raise KeyboardInterrupt
    return None


try:
    if sys.argv[1] == "import":
        sys.settrace(trace)
    from skycov import _core
    if sys.argv[1] == "call":
        sys.settrace(trace)
    u = _core.keyed_uniforms(7, np.arange(3, dtype=np.uint64), np.arange(3, dtype=np.uint64), 2)
except KeyboardInterrupt:
    sys.exit(42)
except BaseException as e:
    print(type(e).__module__, type(e).__name__, flush=True)
    sys.exit(1)
print("ok", u.shape, flush=True)
"""


@pytest.mark.parametrize("when, rc, out", [("import", 42, ""), ("call", 0, "ok (3,)")])
def test_a_ctrl_c_during_numpys_first_use_is_never_a_panic(when, rc, out):
    """rust-numpy initialises its C API on first use and panics if Python raises meanwhile; a
    Ctrl-C landing in numpy's version check during a preparation crossed into Python as
    `pyo3_runtime.PanicException` (seen once at load 9). Reproduced deterministically: a trace
    function raises KeyboardInterrupt where that check runs. During the import: KeyboardInterrupt
    (rc 42), no panic. After it: a call is untouched (the first use is the import's), returns its
    3 uniforms. The build before the fix gives PanicException (rc 1) in both cases."""
    p = subprocess.run([sys.executable, "-c", NUMPY_INIT, when], capture_output=True, text=True, timeout=60)
    assert p.returncode == rc, (p.stdout, p.stderr)
    assert p.stdout.strip() == out and "panicked" not in p.stderr
