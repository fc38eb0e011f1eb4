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
