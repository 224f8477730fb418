"""A signalled emulator always ends: even when its stop hangs, the process exits within the stop timeout."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import numpy as np

from conftest import REPO

HANGING = """
import sys, threading
from sim import foreground
foreground.STOP_TIMEOUT_S = 1.0
class Hanging:
    def ready_line(self):
        return "ready"
    def stop(self):
        threading.Event().wait()  # a shutdown that never finishes
sys.exit(foreground.serve_until_signalled(Hanging(), sys.stdout))
"""


def test_a_hanging_stop_still_ends_the_process():
    process = subprocess.Popen([sys.executable, "-c", HANGING], cwd=REPO, stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
    try:
        assert process.stdout.readline().strip() == "ready"
        started = time.monotonic()
        process.send_signal(signal.SIGTERM)
        assert process.wait(timeout=10) == 1
        assert time.monotonic() - started < 5.0
        assert "stop did not finish within 1 s" in process.stderr.read()
    finally:
        process.kill()
        process.wait(timeout=5)


QUICK = """
import sys
from sim import foreground
foreground.POLL_S = 1e-4  # the wait loop turns as fast as it can: a signal meets it at every point of it
class Quick:
    def ready_line(self):
        return "ready"
    def stop(self):
        pass
sys.exit(foreground.serve_until_signalled(Quick(), sys.stdout))
"""


def test_a_signal_at_any_moment_of_the_wait_ends_the_process():
    for delay_s in np.linspace(0.0, 0.02, 12):
        process = subprocess.Popen([sys.executable, "-c", QUICK], cwd=REPO, stdout=subprocess.PIPE, text=True)
        try:
            assert process.stdout.readline().strip() == "ready"
            time.sleep(delay_s)
            process.send_signal(signal.SIGTERM)
            assert process.wait(timeout=5) == 0
        finally:
            process.kill()
            process.wait(timeout=5)
