"""Running an emulator in the foreground until SIGTERM or SIGINT, as its console command does."""

from __future__ import annotations

import os
import signal
import sys
import threading

STOP_TIMEOUT_S = 10.0


def serve_until_signalled(emulator, out) -> int:
    """Print the started emulator's ready line, wait for SIGTERM or SIGINT, then stop it. Returns exit code 0.

    A stop that has not finished within STOP_TIMEOUT_S (a shutdown racing the close of its clients' connections
    once left an orphan emulator behind) ends the process with exit code 1: a signalled emulator never lingers."""
    stop = threading.Event()
    previous = {sig: signal.signal(sig, lambda *_: stop.set()) for sig in (signal.SIGTERM, signal.SIGINT)}
    print(emulator.ready_line(), file=out, flush=True)
    try:
        while not stop.wait(0.2):
            pass
    finally:
        stopping = threading.Thread(target=emulator.stop, name="stop", daemon=True)
        stopping.start()
        stopping.join(STOP_TIMEOUT_S)
        if stopping.is_alive():
            print(f"{type(emulator).__name__}: stop did not finish within {STOP_TIMEOUT_S:g} s; exiting",
                  file=sys.stderr, flush=True)
            os._exit(1)
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return 0
