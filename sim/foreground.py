"""Running an emulator in the foreground until SIGTERM or SIGINT, as its console command does."""

from __future__ import annotations

import signal
import threading


def serve_until_signalled(emulator, out) -> int:
    """Print the started emulator's ready line, wait for SIGTERM or SIGINT, then stop it. Returns exit code 0."""
    stop = threading.Event()
    previous = {sig: signal.signal(sig, lambda *_: stop.set()) for sig in (signal.SIGTERM, signal.SIGINT)}
    print(emulator.ready_line(), file=out, flush=True)
    try:
        while not stop.wait(0.2):
            pass
    finally:
        emulator.stop()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return 0
