"""Waiting for an absolute deadline with sub-millisecond precision, for streaming at the controller rate."""

from __future__ import annotations

import time

SPIN_S = 0.0003  # the last 0.3 ms is spun, not slept: the OS wakes a sleeper up to a few hundred microseconds late


def wait_until(deadline_s: float) -> float:
    """Sleep, then spin, until time.perf_counter() reaches deadline_s; returns how late it returned (s)."""
    pause = deadline_s - time.perf_counter() - SPIN_S
    if pause > 0:
        time.sleep(pause)
    while time.perf_counter() < deadline_s:
        pass
    return time.perf_counter() - deadline_s
