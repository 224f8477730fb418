"""Running an emulator in the foreground until SIGTERM or SIGINT, as its console command does."""

from __future__ import annotations

import os
import signal
import sys
import threading
import time

STOP_TIMEOUT_S = 10.0
POLL_S = 0.2


def serve_until_signalled(emulator, out) -> int:
    """Print the started emulator's ready line, wait for SIGTERM or SIGINT, then stop it. Returns exit code 0.

    The signal handler only appends to a list, which takes no lock: a handler that set a threading.Event could run
    while the interrupted main thread held that Event's own lock inside its wait, and then waited on it forever (a
    CI run's UR emulator was found so, its SIGTERM handler installed and its main thread in that acquire, minutes
    after its cell had been killed). A stop that has not finished within STOP_TIMEOUT_S ends the process with exit
    code 1: a signalled emulator never lingers."""
    received: list[int] = []
    previous = {sig: signal.signal(sig, lambda signum, _frame: received.append(signum))
                for sig in (signal.SIGTERM, signal.SIGINT)}
    print(emulator.ready_line(), file=out, flush=True)
    try:
        while not received:
            time.sleep(POLL_S)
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
