"""Ctrl-C during the seconds-long preparation of a system stops it (issue 14): the core's
long builds poll a cancellation hook that the binding raises on SIGINT."""

from __future__ import annotations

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
    print("interrupted", flush=True)
    sys.exit(42)
print("finished", flush=True)
"""


def interrupt_after(code: str, seconds: float):
    """Run ``code`` in a child Python, send SIGINT ``seconds`` after it prints "ready"; returns
    (return code, stdout, stderr, seconds from the signal to the exit), or None when the child
    had already finished (nothing to interrupt)."""
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "ready"
        time.sleep(seconds)
        if p.poll() is not None:
            return None
        t0 = time.monotonic()
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=60)
        return p.returncode, out, err, time.monotonic() - t0
    finally:
        if p.poll() is None:
            p.kill()


@pytest.mark.skipif(sys.platform == "win32", reason="SIGINT to a child process is POSIX")
def test_sigint_stops_the_preparation_within_two_seconds():
    got = interrupt_after(PREPARE, 1.0)
    assert got is not None, "the preparation ended before the signal: nothing tested"
    code, out, err, elapsed = got
    assert code == 42, (out, err)
    assert out.strip().endswith("interrupted")
    assert elapsed < 2.0, f"{elapsed:.2f} s from SIGINT to exit"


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
    code = (LONG_CALLS[name] + "\nimport sys\nprint('ready', flush=True)\ntry:\n    work()\n"
            "except KeyboardInterrupt:\n    print('interrupted', flush=True)\n    sys.exit(42)\n"
            "print('finished', flush=True)\n")
    got = interrupt_after(code, 0.5)
    if got is None:
        pytest.skip("the call finished within 0.5 s on this machine: nothing to interrupt")
    rc, out, err, elapsed = got
    assert rc == 42, (out, err)
    assert elapsed < 2.0, f"{elapsed:.2f} s from SIGINT to exit"
