"""The machine facts a trial outcome is recorded with: read from this process, and from a cell process over its
world port, the way `grasp trials` records them."""

from __future__ import annotations

import json
from pathlib import Path

import mujoco
import numpy as np

from sim.cell.launch import start_cell_process
from sim.cell.machine import VECTOR_FLAGS, machine_facts
from sim.cell.world_client import WorldClient


def test_the_facts_name_this_cpu_and_the_builds_that_depend_on_it():
    facts = machine_facts()
    assert json.loads(json.dumps(facts)) == facts
    assert facts["mujoco"] == mujoco.__version__ and facts["numpy"] == np.__version__
    assert facts["cpu_model"]
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.is_file():
        first = cpuinfo.read_text().split("\n\n")[0]
        flags = next(line.split(":", 1)[1].split() for line in first.splitlines()
                     if line.split(":")[0].strip() in ("flags", "Features"))
        assert facts["vector_extensions"] == [flag for flag in VECTOR_FLAGS if flag in flags]
        assert "cpu family" in facts["cpu_id"] or "CPU implementer" in first
    assert facts["blas_kernels"] and all(" " in entry for entry in facts["blas_kernels"])


def test_a_cell_reports_the_machine_its_physics_runs_on():
    with start_cell_process("127.0.0.42", seed=3) as cell, WorldClient(cell.host, timeout_s=30.0) as world:
        reported = world.machine()
    mine = machine_facts()
    for key in ("cpu_model", "cpu_id", "vector_extensions", "mujoco", "numpy", "python"):
        assert reported[key] == mine[key], key
