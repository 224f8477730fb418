"""`python -m sim.cell --host 127.0.0.x [--seed S] [--version 3.15|5.11] [--rt-priority N]`: run the closed-loop
simulated cell."""

import argparse
import sys

from sim.cell.app import DEFAULT_VERSION, run

parser = argparse.ArgumentParser(prog="python -m sim.cell")
parser.add_argument("--host", required=True)
parser.add_argument("--seed", type=int, default=0)
parser.add_argument("--version", choices=["3.15", "5.11"], default=DEFAULT_VERSION)
parser.add_argument("--rt-priority", type=int, default=0, help="SCHED_FIFO priority of the UR emulator's clock")
arguments = parser.parse_args()
sys.exit(run(arguments.host, arguments.seed, arguments.version, rt_priority=arguments.rt_priority))
