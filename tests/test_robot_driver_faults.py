"""Faults through the driver (RobotLink, ur_rtde in its worker process) against the emulator process.

Each fault is injected through the emulator's fault port while the driver moves or streams; the driver must
raise the matching typed error within 0.5 s and stop sending. Connection failures must come back as clear
errors within the timeout.
"""

from __future__ import annotations

import os
import signal
import socket
import threading
import time

import numpy as np
import pytest

from grasp.robot import errors
from grasp.robot.link import RobotLink
from sim.ur_emulator.launch import start_emulator_process

READY_Q = [0.2, -1.4, 1.4, -1.5, -1.5, 0.3]
REPORT_WITHIN_S = 0.5


@pytest.fixture
def emulator(request):
    """A fresh e-Series emulator on the loopback address given as the (indirect) parameter."""
    process = start_emulator_process(request.param, "5.11")
    yield process
    process.stop()


def _inject_later(emulator, delay_s: float, fault: str, **parameters) -> dict:
    """Inject a fault from a timer thread; the returned dict gets the injection time (perf_counter)."""
    record = {}
    client = emulator.faults()

    def fire():
        record["at"] = time.perf_counter()
        client.inject(fault, **parameters)
        client.close()

    threading.Timer(delay_s, fire).start()
    return record


def _sine_trajectory(q0, seconds: float):
    times = np.linspace(0.0, seconds, int(seconds * 500) + 1)
    offset = 0.2 * (1 - np.cos(2 * np.pi * times / seconds)) / 2
    return times, np.asarray(q0) + np.outer(offset, [1, 0, 0, 0, 0, 0])


DROPPED_LINK_SETTLE_S = 2.0  # servoJ's first-order lag (0.1 s) toward the last target, or ur_rtde's stop on reconnect


def _assert_stopped_sending(emulator, settle_within_s: float = 0.0):
    """No servo command arrives any more, and 0.2 s after the fault the arm is at rest, or (after a dropped link,
    which may leave it closing in on the last target it was sent) it comes to rest within settle_within_s more."""
    with emulator.faults() as faults:
        first = faults.status()["stats"]["servo_commands"]
        time.sleep(0.2)
        assert faults.status()["stats"]["servo_commands"] == first
        deadline = time.monotonic() + settle_within_s
        while max(abs(v) for v in faults.status()["qd"]) >= 1e-6 and time.monotonic() < deadline:
            time.sleep(0.05)
        status = faults.status()
    assert status["stats"]["servo_commands"] == first
    assert max(abs(v) for v in status["qd"]) < 1e-6, status["qd"]


def _stream_until_fault(emulator, fault: str, expected, **parameters):
    link = RobotLink(emulator.host, timeout_s=10).connect()
    try:
        times, q = _sine_trajectory(link.state().q_rad, 3.0)
        record = _inject_later(emulator, 0.6, fault, **parameters)
        with pytest.raises(expected) as caught:
            link.servo_trajectory(times, q)
        raised_at = time.perf_counter()
        assert raised_at - record["at"] < REPORT_WITHIN_S, raised_at - record["at"]
        with pytest.raises(errors.LinkFaulted):
            link.state()
    finally:
        link.close()
    return caught.value


def _move_until_fault(emulator, fault: str, expected, move) -> None:
    """Run `move(link)` on a fresh link with `fault` injected 0.3 s later; it must raise `expected` within
    REPORT_WITHIN_S of the injection."""
    link = RobotLink(emulator.host).connect()
    try:
        record = _inject_later(emulator, 0.3, fault)
        with pytest.raises(expected):
            move(link)
        assert time.perf_counter() - record["at"] < REPORT_WITHIN_S
    finally:
        link.close()


@pytest.mark.parametrize("emulator", ["127.0.0.21"], indirect=True)
def test_protective_stop_during_servo_stream(emulator):
    _stream_until_fault(emulator, "protective_stop", errors.ProtectiveStop)
    _assert_stopped_sending(emulator)


@pytest.mark.parametrize("emulator", ["127.0.0.22"], indirect=True)
def test_emergency_stop_during_movej(emulator):
    _move_until_fault(emulator, "emergency_stop", errors.EmergencyStop,
                      lambda link: link.move_j([READY_Q[0] + 0.8, *READY_Q[1:]], 0.5, 0.5))
    with emulator.faults() as faults:
        status = faults.status()
    assert not status["moving"] and status["robot_mode"] == 3


@pytest.mark.parametrize("emulator", ["127.0.0.23"], indirect=True)
def test_dropped_connection_during_servo_stream(emulator):
    _stream_until_fault(emulator, "drop_connection", errors.ConnectionLost)
    _assert_stopped_sending(emulator, DROPPED_LINK_SETTLE_S)


@pytest.mark.parametrize("emulator", ["127.0.0.24"], indirect=True)
def test_stopped_program_during_movel(emulator):
    def move_up(link):
        goal = link.state().tcp_pose
        goal[2] += 0.15
        link.move_l(goal, 0.1, 0.5)

    _move_until_fault(emulator, "stop_program", errors.ProgramStopped, move_up)
    with emulator.faults() as faults:
        assert not faults.status()["moving"]


@pytest.mark.parametrize("emulator", ["127.0.0.25"], indirect=True)
def test_delayed_stream_during_servo_stream(emulator):
    fault = _stream_until_fault(emulator, "delay_stream", errors.StreamDelayed, seconds=1.5)
    assert fault.detected_after_s < REPORT_WITHIN_S
    time.sleep(1.5)
    _assert_stopped_sending(emulator)


def _freeze_later(pid: int, delay_s: float, seconds: float) -> tuple[threading.Timer, dict]:
    """From a timer thread, `delay_s` from now: stop process `pid` (SIGSTOP) for `seconds`, then let it run on;
    the returned dict gets the freeze time (perf_counter)."""
    record = {}

    def freeze():
        record["at"] = time.perf_counter()
        os.kill(pid, signal.SIGSTOP)
        try:
            time.sleep(seconds)
        finally:
            os.kill(pid, signal.SIGCONT)

    timer = threading.Timer(delay_s, freeze)
    timer.start()
    return timer, record


@pytest.mark.parametrize("emulator", ["127.0.0.200"], indirect=True)
def test_a_frozen_driver_process_is_not_a_stalled_stream(emulator):
    # The worker holding ur_rtde is not scheduled for 0.6 s (three stream timeouts) in the middle of a moveJ,
    # as on an overloaded machine: the controller moves on, and the driver must not report the stream it
    # could not read as stalled.
    goal = [READY_Q[0] + 0.8, *READY_Q[1:]]
    with RobotLink(emulator.host) as link:
        timer, _ = _freeze_later(link.process.pid, 0.5, 0.6)
        try:
            result = link.move_j(goal, 0.5, 0.5)
        finally:
            timer.join()
        final = link.state().q_rad
    assert np.abs(np.asarray(final) - goal).max() < 1e-4 and np.allclose(result["q_rad"], goal, atol=1e-4)


@pytest.mark.parametrize("emulator", ["127.0.0.201"], indirect=True)
def test_a_frozen_controller_is_a_stalled_stream(emulator):
    # The controller process itself stops for 1.5 s: no data packages, a real stall, reported as StreamDelayed
    # within the bound, counted from the freeze.
    with RobotLink(emulator.host) as link:
        timer, record = _freeze_later(emulator.process.pid, 0.5, 1.5)
        try:
            with pytest.raises(errors.StreamDelayed) as caught:
                link.move_j([READY_Q[0] + 0.8, *READY_Q[1:]], 0.5, 0.5)
            raised_at = time.perf_counter()
        finally:
            timer.join()
    assert raised_at - record["at"] < REPORT_WITHIN_S and caught.value.detected_after_s < REPORT_WITHIN_S


@pytest.mark.parametrize("emulator", ["127.0.0.26"], indirect=True)
@pytest.mark.parametrize("stage", ["accept", "setup"])
def test_stalled_handshake_times_out(emulator, stage):
    with emulator.faults() as faults:
        faults.inject("stall_handshake", stage=stage)
    link = RobotLink(emulator.host, timeout_s=2.0)
    started = time.perf_counter()
    with pytest.raises(errors.HandshakeTimeout, match="did not"):
        link.connect()
    if stage == "accept":  # the probe itself times out, before any worker process
        assert link.handshake_s is None and time.perf_counter() - started < 2.0 + 1.0
    else:  # the timeout bounds ur_rtde's handshake from the moment the worker process runs
        assert link.handshake_s < 2.0 + 0.5


def test_nothing_listening_is_a_clear_error():
    started = time.perf_counter()
    with pytest.raises(errors.NothingListening, match="127.0.0.27:30004: connection refused"):
        RobotLink("127.0.0.27", timeout_s=2.0).connect()
    assert time.perf_counter() - started < 2.0


def test_accepting_but_silent_server_times_out():
    listener = socket.create_server(("127.0.0.28", 30004))
    try:
        started = time.perf_counter()
        with pytest.raises(errors.HandshakeTimeout, match="127.0.0.28:30004 accepted the connection"):
            RobotLink("127.0.0.28", timeout_s=1.5).connect()
        assert 1.4 < time.perf_counter() - started < 1.5 + 0.5
    finally:
        listener.close()


def test_no_host_is_refused():
    with pytest.raises(errors.ConnectFailed, match="no robot host"):
        RobotLink("")
