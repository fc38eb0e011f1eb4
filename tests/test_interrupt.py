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


@pytest.mark.skipif(sys.platform == "win32", reason="SIGINT to a child process is POSIX")
def test_sigint_stops_the_preparation_within_two_seconds():
    p = subprocess.Popen([sys.executable, "-c", PREPARE], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True)
    try:
        assert p.stdout.readline().strip() == "ready"
        time.sleep(1.0)
        assert p.poll() is None, "the preparation ended before the signal: nothing tested"
        t0 = time.monotonic()
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=30)
        elapsed = time.monotonic() - t0
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 42, (out, err)
    assert out.strip().endswith("interrupted")
    assert elapsed < 2.0, f"{elapsed:.2f} s from SIGINT to exit"


LONG_CALLS = {
    # half the largest allowed size (2^27 samples): seconds of work without a cancellation hook,
    # so the binding abandons the computation on Ctrl-C instead of waiting for it
    "timeseries": "import numpy as np; from skycov import psd; f = np.geomspace(0.01, 250, 200); "
                  "work = lambda: psd.timeseries(f, 1 / f, 500.0, 2**26)",
    "simulate": "import numpy as np; from skycov import control; "
                "lp = control.Loop(control.Integrator(gain=0.4), frame_rate_hz=500.0, delay_frames=2); "
                "d = np.zeros(2**26); work = lambda: lp.simulate(d)",
}


@pytest.mark.skipif(sys.platform == "win32", reason="SIGINT to a child process is POSIX")
@pytest.mark.parametrize("name", sorted(LONG_CALLS))
def test_sigint_stops_a_long_call_without_hook_within_two_seconds(name):
    """Ctrl-C 0.5 s into a maximal time series or loop simulation: KeyboardInterrupt reaches
    Python within 2 s (the binding polls signals every 50 ms)."""
    code = (LONG_CALLS[name] + "\nimport sys\nprint('ready', flush=True)\ntry:\n    work()\n"
            "except KeyboardInterrupt:\n    print('interrupted', flush=True)\n    sys.exit(42)\n"
            "print('finished', flush=True)\n")
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "ready"
        time.sleep(0.5)
        if p.poll() is not None:
            pytest.skip("the call finished within 0.5 s on this machine: nothing to interrupt")
        t0 = time.monotonic()
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=60)
        elapsed = time.monotonic() - t0
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 42, (out, err)
    assert elapsed < 2.0, f"{elapsed:.2f} s from SIGINT to exit"
