"""Start the simulated cell as its own process (ur_rtde clients must not share it) and stop it cleanly."""

from __future__ import annotations

from sim.cell.app import DEFAULT_VERSION, READY_PREFIX
from sim.ur_emulator.launch import EmulatorProcess, start_process


def start_cell_process(host: str, seed: int = 0, version: str = DEFAULT_VERSION,
                       timeout_s: float = 60.0, rt_priority: int = 0) -> EmulatorProcess:
    """Start `python -m sim.cell --host HOST --seed SEED` (it dies with this process) and return once it is ready;
    `.stop()` sends SIGTERM and waits. rt_priority > 0 runs the UR emulator's clock and RTDE threads SCHED_FIFO at
    that priority where permitted."""
    argv = ["-m", "sim.cell", "--host", host, "--seed", str(seed), "--version", version, "--rt-priority",
            str(rt_priority)]
    process, line = start_process(argv, READY_PREFIX, timeout_s, die_with_parent=True)
    return EmulatorProcess(process, host, line)
