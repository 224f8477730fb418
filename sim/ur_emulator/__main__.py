"""`python -m sim.ur_emulator --host 127.0.0.x [--version 5.11|3.15] [--rt-priority N]`: run an emulated UR
controller."""

import argparse
import sys

from sim.ur_emulator.app import run
from sim.ur_emulator.controller import PROFILES

parser = argparse.ArgumentParser(prog="python -m sim.ur_emulator")
parser.add_argument("--host", required=True)
parser.add_argument("--version", choices=sorted(PROFILES), default="5.11")
parser.add_argument("--rt-priority", type=int, default=0, help="SCHED_FIFO priority of the control clock")
arguments = parser.parse_args()
sys.exit(run(arguments.host, arguments.version, rt_priority=arguments.rt_priority))
