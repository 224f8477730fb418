"""A ur_rtde command that raises because its connection dropped is a lost connection, not a command failure, even
when ur_rtde has reconnected by itself since; and the pick executor stops and reports on a dropped link.

The classification runs on the worker's real Monitor over the unmodified ur_rtde interfaces connected to the
emulator process (ports probed first, the blocking client calls under a watchdog); the executor runs its servoJ
stream through RobotLink while the emulator drops every connection.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from conftest import bounded, poll_until
from grasp.motion.planner import MotionPlan
from grasp.motion.spline import JointSpline
from grasp.motion.timing import MotionLimits, time_optimal
from grasp.pick import execute
from grasp.pick.errors import PickFailed
from grasp.robot import errors
from grasp.robot.link import RobotLink
from grasp.robot.probe import probe_controller
from grasp.robot.worker import TRANSPORT_ERRORS, Monitor
from sim.ur_emulator.launch import start_emulator_process

rtde_receive = pytest.importorskip("rtde_receive")
rtde_control = pytest.importorskip("rtde_control")

READY_Q = [0.2, -1.4, 1.4, -1.5, -1.5, 0.3]


@pytest.fixture
def interfaces():
    """(emulator, receive, control) connected to a fresh e-Series emulator."""
    emulator = start_emulator_process("127.0.0.29", "5.11")
    try:
        probe_controller(emulator.host, 5.0)
        with bounded(30):
            receive = rtde_receive.RTDEReceiveInterface(emulator.host)
            control = rtde_control.RTDEControlInterface(emulator.host)
        yield emulator, receive, control
        with bounded(30):
            control.disconnect()
            receive.disconnect()
    finally:
        emulator.stop()


@pytest.fixture
def monitor(interfaces):
    """The worker's Monitor over the connected interfaces."""
    _, receive, control = interfaces
    watching = Monitor(receive, control, stream_timeout_s=0.5)
    yield watching
    watching.stop()


def test_a_command_cancelled_by_its_socket_is_a_lost_connection(monitor):
    for text in ("Operation canceled", "write: Broken pipe", "read: End of file"):
        assert any(known in text.lower() for known in TRANSPORT_ERRORS)
        fault = monitor.classify(RuntimeError(text))
        assert fault.kind == "ConnectionLost", (text, str(fault))
        assert "Operation canceled" in str(fault)  # the first one stays the recorded fault
    assert monitor.sample() is not None and monitor.sample().kind == "ConnectionLost"  # the link is not trusted


def test_a_refused_command_on_a_live_link_stays_a_command_failure(monitor):
    fault = monitor.classify(RuntimeError("setTcp: the controller refused the offset"))
    assert fault.kind == "CommandFailed"
    assert monitor.sample() is None  # nothing recorded: the link stays usable


def _plan_of(q_start, q_goal) -> MotionPlan:
    """A time-optimal joint motion through three waypoints (free space: no collision scene is involved)."""
    waypoints = np.array([q_start, (np.asarray(q_start) + np.asarray(q_goal)) / 2, q_goal])
    spline = JointSpline(waypoints)
    trajectory = time_optimal(spline, MotionLimits.for_robot("ur5e", velocity=0.3, acceleration=1.0))
    return MotionPlan(True, "", np.asarray(q_start), np.asarray(q_goal), waypoints, spline, trajectory)


def test_the_executor_stops_and_reports_a_dropped_link():
    emulator = start_emulator_process("127.0.0.30", "5.11")
    try:
        link = RobotLink(emulator.host, timeout_s=10).connect()
        try:
            q0 = np.asarray(link.state().q_rad)
            plan = _plan_of(q0, q0 + [0.6, -0.2, 0.2, 0.0, 0.0, 0.0])
            assert plan.duration_s > 2.0  # the drop comes 0.7 s into it
            fired = {}

            def drop():
                fired["at"] = time.perf_counter()
                with emulator.faults() as faults:
                    faults.inject("drop_connection")

            threading.Timer(0.7, drop).start()
            with pytest.raises(PickFailed) as failed:
                execute.execute_segments(link, None, [("transfer", plan)], {})
            assert failed.value.cause == "fault"
            assert "transfer" in str(failed.value) and "did not carry out" not in str(failed.value)
            assert time.perf_counter() - fired["at"] < 0.5
            assert isinstance(link.faulted, errors.ConnectionLost), repr(link.faulted)
            with pytest.raises(errors.LinkFaulted):  # nothing more is sent on this link
                link.state()
        finally:
            link.close()
        with emulator.faults() as faults:
            first = faults.status()["stats"]["servo_commands"]
            status = poll_until(faults.status, lambda s: max(abs(v) for v in s["qd"]) < 1e-6, timeout_s=2.5)
            time.sleep(0.2)
            assert faults.status()["stats"]["servo_commands"] == first  # no servo target after the drop
        assert max(abs(v) for v in status["qd"]) < 1e-6, status["qd"]
    finally:
        emulator.stop()
