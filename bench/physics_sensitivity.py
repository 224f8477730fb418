"""How far the physics tests' figures move under settings that differ as two CPUs do.

Each figure of tests/test_sim_physics.py (sim.cell.physics_probes) is measured
- as built (this MuJoCo, this CPU's numpy and BLAS kernels);
- with every tube's start nudged by 1e-12 m, over --nudges seeds (a last-bit difference of a pose, as another
  CPU's sin/cos/matmul kernels give, is about 1e-16 m: a nudge of 1e-12 m is a generous stand-in);
- with the contact solver's tolerance changed from MuJoCo's 1e-8 to 1e-10 (another iteration count);
- with another MuJoCo build, when --other-mujoco DIR names a folder with one (`pip install --target DIR
  mujoco==3.14.0`): the same probes in a child process with DIR first on its path.
It prints each figure's value, its spread, and the margin to the test's bound (bound / value for upper bounds,
value / bound for lower ones): a margin near 1 is a test that one CPU passes and another fails. The reference
row of an off-centre grip whose pad lands on the rim on the way down shows what such a scenario looks like.

Run: .venv/bin/python bench/physics_sensitivity.py [--nudges 10] [--other-mujoco DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from bench.machine_load import load_average  # noqa: E402
from sim.cell.machine import machine_facts  # noqa: E402
from sim.cell.physics import PGI_MAX_FORCE_N  # noqa: E402
from sim.cell.physics_probes import hit_probe, lift_probe, off_centre_probe  # noqa: E402

NUDGE_M = 1e-12
OTHER_TOLERANCE = 1e-10
# (name, figure function of the probe options, bound, "upper" or "lower")
FIGURES = [
    ("lift 28 N: max penetration (mm)", lambda **c: 1000 * lift_probe(28.0, 0.02, **c).max_penetration_m, 0.5, "upper"),
    ("lift 28 N: slip (mm)", lambda **c: 1000 * lift_probe(28.0, 0.02, **c).slip_m, 0.5, "upper"),
    ("lift 140 N: max penetration (mm)",
     lambda **c: 1000 * lift_probe(PGI_MAX_FORCE_N, 0.02, **c).max_penetration_m, 0.5, "upper"),
    ("off-centre 6 mm: tilt (deg)", lambda **c: off_centre_probe(0.006, **c).tilt_deg, 2.0, "lower"),
    ("on the axis: tilt (deg)", lambda **c: off_centre_probe(0.0, **c).tilt_deg, 0.5, "upper"),
    ("hit: tilt after (deg)", lambda **c: hit_probe(**c)[1], 60.0, "lower"),
    ("4 mm off, a pad lands on the rim: tilt (deg)",
     lambda **c: off_centre_probe(0.004, open_for_offset=False, **c).tilt_deg, 0.5, "lower"),
]


def measure(nudges: int) -> dict:
    """Every figure as built, nudged (list over seeds) and at the other solver tolerance."""
    rows = {}
    for name, figure, _, _ in FIGURES:
        rows[name] = {"built": figure(), "nudged": [figure(nudge_m=NUDGE_M, nudge_seed=k) for k in range(nudges)],
                      "tolerance": figure(tolerance=OTHER_TOLERANCE)}
    return rows


def other_build(directory: str, nudges: int) -> tuple[dict, dict]:
    """(rows, machine facts) of the same measurement in a child process with another MuJoCo first on its path."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([directory, str(REPO)]))
    proc = subprocess.run([sys.executable, __file__, "--nudges", str(nudges), "--json"], env=env, cwd=REPO,
                          capture_output=True, text=True, timeout=1800)
    if proc.returncode != 0:
        raise SystemExit(f"the other MuJoCo build failed: {proc.stderr.strip().splitlines()[-1:]}")
    result = json.loads(proc.stdout)
    return result["rows"], result["machine"]


def margin(value: float, bound: float, kind: str) -> float:
    """How many times the bound is cleared (bound / value below an upper bound, value / bound above a lower)."""
    return bound / max(value, 1e-12) if kind == "upper" else value / bound


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--nudges", type=int, default=10, help="nudged runs per figure (default 10)")
    parser.add_argument("--other-mujoco", help="a folder with another MuJoCo build (pip install --target)")
    parser.add_argument("--json", action="store_true", help="print the measurement as JSON (used for the child)")
    args = parser.parse_args()
    rows = measure(args.nudges)
    if args.json:
        print(json.dumps({"rows": rows, "machine": machine_facts()}))
        return
    other, other_machine = other_build(args.other_mujoco, args.nudges) if args.other_mujoco else (None, None)
    print(f"machine: {json.dumps(machine_facts())}")
    if other_machine:
        print(f"other build: MuJoCo {other_machine['mujoco']}")
    print(f"load average before: {load_average()}")
    header = f"{'figure':<44} {'built':>8} {'nudged min-max':>17} {'tol 1e-10':>9}"
    header += f" {'other':>8}" if other else ""
    print(header + f" {'bound':>7} {'worst margin':>12}")
    for name, _, bound, kind in FIGURES:
        row = rows[name]
        values = [row["built"], *row["nudged"], row["tolerance"]]
        line = (f"{name:<44} {row['built']:8.3f} {min(row['nudged']):8.3f}-{max(row['nudged']):<8.3f}"
                f" {row['tolerance']:9.3f}")
        if other:
            values += [other[name]["built"], *other[name]["nudged"], other[name]["tolerance"]]
            line += f" {other[name]['built']:8.3f}"
        worst = min(margin(v, bound, kind) for v in values)
        print(line + f" {('<' if kind == 'upper' else '>') + format(bound, 'g'):>7} {worst:12.2f}")
    spread = {name: float(np.ptp([rows[name]["built"], *rows[name]["nudged"], rows[name]["tolerance"]]))
              for name, *_ in FIGURES}
    print("spread over this build's settings: " + ", ".join(f"{name.split(':')[0]} {value:.3g}"
                                                               for name, value in spread.items()))
    print(f"load average after: {load_average()}")


if __name__ == "__main__":
    main()
