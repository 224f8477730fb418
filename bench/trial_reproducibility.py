"""How far closed-loop trial outcomes move between two runs of the same cells: the same build twice, and this
build against another MuJoCo build (as two CPUs give other last bits).

Three `grasp trials` sweeps of the same seeds run at once, one cell each on its own loopback address:
A and A' on this build, B with --other-mujoco DIR first on the path of its cell (`pip install --target DIR
mujoco==3.14.0`). The cell steps its physics by the wall clock (1 ms steps, 10 ms cycles), so A against A'
measures what the timing alone moves; A against B adds the build. Each outcome names the machine its cell ran on,
and the cycles that fell behind the wall clock.

Run: .venv/bin/python bench/trial_reproducibility.py --other-mujoco DIR [--count 20] [--method oracle]
     [--out out/trial_reproducibility]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from bench.machine_load import load_average  # noqa: E402
from grasp.pick.record import read_records  # noqa: E402
from grasp.pick.trials import outcome_changes  # noqa: E402

LANES = {"A": "127.0.0.243", "A'": "127.0.0.244", "B": "127.0.0.245"}


def sweep(name: str, host: str, args, out: Path) -> subprocess.Popen:
    """Start one `grasp trials` sweep (B with the other MuJoCo build first on its path)."""
    env = dict(os.environ)
    if name == "B":
        env["PYTHONPATH"] = os.pathsep.join([args.other_mujoco, str(REPO)])
    log = open(out / f"{name}.log", "w")
    return subprocess.Popen([str(Path(sys.executable).parent / "grasp"), "trials", "--count", str(args.count),
                             "--seed", str(args.seed), "--method", args.method, "--host", host,
                             "--out", str(out / name), "--resume"], env=env, cwd=REPO, stdout=log,
                            stderr=subprocess.STDOUT)


def describe(name: str, out: Path) -> str:
    """One line per sweep: its outcomes, MuJoCo build, CPU and late physics cycles."""
    entries = read_records(out / name / "outcomes.jsonl")
    machine = entries[0]["machine"] if entries else {}
    success = sum(e["outcome"] == "success" for e in entries)
    late = sum(e.get("late_physics_cycles", 0) for e in entries)
    return (f"{name:<3} {success}/{len(entries)} success, MuJoCo {machine.get('mujoco')}, "
            f"{machine.get('cpu_model')} ({machine.get('cpu_id')}; {' '.join(machine.get('vector_extensions', []))}), "
            f"late physics cycles {late}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--other-mujoco", required=True, help="a folder with another MuJoCo build")
    parser.add_argument("--count", type=int, default=20)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--method", default="oracle")
    parser.add_argument("--out", default="out/trial_reproducibility")
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print(f"load average before: {load_average()}")
    started = time.monotonic()
    running = {name: sweep(name, host, args, out) for name, host in LANES.items()}
    for name, process in running.items():
        if process.wait(timeout=4 * 3600) != 0:
            raise SystemExit(f"sweep {name} failed (exit {process.returncode}): see {out / (name + '.log')}")
    print(f"three sweeps of {args.count} cells ({args.method}) in {time.monotonic() - started:.0f} s; "
          f"load average after: {load_average()}")
    for name in LANES:
        print(describe(name, out))
    for a, b in (("A", "A'"), ("A", "B"), ("A'", "B")):
        compared, changed = outcome_changes(out / a / "outcomes.jsonl", out / b / "outcomes.jsonl")
        share = len(changed) / compared if compared else float("nan")
        print(f"{a} vs {b}: {len(changed)}/{compared} outcomes differ ({100 * share:.0f} %)"
              + "".join(f"; seed {seed} {method}: {x} -> {y}" for seed, method, x, y in changed))


if __name__ == "__main__":
    main()
