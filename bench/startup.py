"""Benchmark: how long a command takes before it can refuse a bad path (start-up cost), against `python -c pass`.

Each case is a fresh interpreter, as a user's shell starts one: `calib --help`, `calib intrinsics --images
/nowhere` (the missing-folder error), `grasp --help`, one that reaches the heavy imports (`calib intrinsics
--detections` on an empty file: numpy and OpenCV are loaded before the file is read) and the whole `calib
intrinsics` on the 24 sample boards, with and without its report. The reference is the bare interpreter with the
same site set-up (`python -c pass`), timed interleaved, so the ratio holds on a loaded machine. Goals on a quiet
machine: `calib --help` and the missing-folder error under 0.5 s (only the interpreter and argparse on top of the
reference); the whole intrinsics command with its report under 1.0 s.

Then `python -X importtime` of `calib intrinsics --no-report` on the sample boards, the modules' own import times
summed per top-level package: what the command loads, and what that costs.

Bytecode is written as an installed package has it (PYTHONDONTWRITEBYTECODE is dropped for the children and a warm-up
run compiles the modules first), so the times are what a user sees from the second run on.

Run: .venv/bin/python bench/startup.py [--repeats 7]
"""

from __future__ import annotations

import argparse
import collections
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def run_seconds(code: str, args, env) -> tuple[float, int]:
    """Wall time (s) and exit code of `python -c code args...` in the repository root."""
    start = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", code, *args], cwd=REPO, env=env, capture_output=True, timeout=120)
    return time.perf_counter() - start, proc.returncode


def import_times(code: str, args, env) -> dict:
    """Milliseconds spent importing each top-level package's modules (their self times, `-X importtime`; a module
    another package imports counts for its own package) while running `python -c code args...`."""
    proc = subprocess.run([sys.executable, "-X", "importtime", "-c", code, *args], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=120)
    totals = collections.Counter()
    for line in proc.stderr.splitlines():
        fields = line.removeprefix("import time:").split("|")
        if line.startswith("import time:") and len(fields) == 3 and fields[0].strip().isdigit():
            totals[fields[2].strip().split(".")[0]] += int(fields[0]) / 1000
    return dict(totals)


def main() -> int:
    """Time each case against the bare interpreter and print medians and ratios."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    options = parser.parse_args()
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env["PYTHONPATH"] = str(REPO) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    calib, grasp = "import sys, cli; sys.exit(cli.main())", "import sys, cli; sys.exit(cli.grasp_main())"
    with tempfile.TemporaryDirectory() as folder:
        empty = Path(folder) / "empty.yaml"
        empty.write_text("")
        samples = ["intrinsics", "--images", str(REPO / "data" / "sample_boards" / "intrinsics"), "--out",
                   str(Path(folder) / "samples.yaml")]
        cases = {
            "python -c pass (reference)": ("pass", []),
            "calib --help": (calib, ["--help"]),
            "calib intrinsics --images /nowhere": (calib, ["intrinsics", "--images", "/nowhere/shots"]),
            "grasp --help": (grasp, ["--help"]),
            "calib intrinsics --detections empty": (calib, ["intrinsics", "--detections", str(empty), "--out",
                                                           str(Path(folder) / "c.yaml")]),
            "calib intrinsics samples --no-report": (calib, samples + ["--no-report"]),
            "calib intrinsics samples (with report)": (calib, samples),
        }
        for code, args in cases.values():  # warm-up: compiles and caches the bytecode
            run_seconds(code, args, env)
        times = {name: [] for name in cases}
        codes = {}
        for _ in range(options.repeats):
            for name, (code, args) in cases.items():
                seconds, codes[name] = run_seconds(code, args, env)
                times[name].append(seconds)
    reference = statistics.median(times["python -c pass (reference)"])
    load = os.getloadavg()[0]
    print(f"start-up, median of {options.repeats} fresh interpreters (load average {load:.1f}, "
          f"{os.cpu_count()} cores)")
    print(f"{'case':40}{'exit':>5}{'median s':>10}{'ratio':>8}{'over ref s':>12}")
    for name, values in times.items():
        median = statistics.median(values)
        print(f"{name:40}{codes[name]:5d}{median:10.3f}{median / reference:8.2f}{median - reference:12.3f}")
    worst = max(statistics.median(times[n]) for n in ("calib --help", "calib intrinsics --images /nowhere"))
    print(f"calib --help / missing folder: {worst:.3f} s, {worst / reference:.2f}x the bare interpreter "
          "(goal < 0.5 s on a quiet machine)")
    whole = statistics.median(times["calib intrinsics samples (with report)"])
    print(f"calib intrinsics on the sample boards with the report: {whole:.3f} s (goal <= 1.0 s on a quiet machine)")
    totals = import_times(calib, cases["calib intrinsics samples --no-report"][1], env)
    print(f"\nimports of calib intrinsics --no-report (-X importtime, ms, load average {os.getloadavg()[0]:.1f}):")
    for package, milliseconds in sorted(totals.items(), key=lambda item: -item[1])[:12]:
        print(f"  {package:28}{milliseconds:8.1f}")
    print(f"  {'matplotlib, scipy loaded':28}{str(bool({'matplotlib', 'scipy'} & set(totals))):>8}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
