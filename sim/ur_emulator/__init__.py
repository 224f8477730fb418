"""A UR controller emulator for the unmodified ur_rtde client: RTDE (30004), dashboard (29999), script (30003)
and a fault-injection port (30100), bound to one loopback address, CB3 (125 Hz) or e-Series (500 Hz).

Start it as its own process: `grasp emulate-ur --host 127.0.0.x`, or `launch.start_emulator_process(host)`.
"""
