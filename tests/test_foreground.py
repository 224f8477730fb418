"""A signalled emulator always ends: even when its stop hangs, the process exits within the stop timeout."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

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
