"""Optional real-time scheduling for the emulator's clock and RTDE reader threads."""

from __future__ import annotations

import os


def raise_thread_priority(priority: int) -> bool:
    """Run the calling thread SCHED_FIFO at `priority` (1..99); False when 0 or not permitted."""
    if priority <= 0:
        return False
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except PermissionError:
        return False
    return True
