"""The driver's safety envelope, dry run and the `grasp emulate-ur` / `grasp robot ...` commands."""

from __future__ import annotations

import signal

import numpy as np
import pytest

from conftest import assert_clean_input_error, run_cli, ur_emulator_fixture
from grasp.robot.envelope import SafetyEnvelope, load_envelope
from grasp.robot.errors import EnvelopeViolation
from grasp.robot.link import RobotLink
from sim.ur_emulator.app import READY_PREFIX
from sim.ur_emulator.launch import start_process

HOST = "127.0.0.31"
READY_Q = [0.2, -1.4, 1.4, -1.5, -1.5, 0.3]
emulator = ur_emulator_fixture(HOST, "3.15")


def test_envelope_refuses_before_sending(emulator):
    with RobotLink(HOST, envelope=SafetyEnvelope(workspace_max_m=(0.85, 0.85, 0.6))) as link:
        with emulator.faults() as faults:
            before = faults.status()["stats"]["commands"]
        with pytest.raises(EnvelopeViolation, match="joint 2"):
            link.move_j([0, -1.57, 7.0, -1.57, -1.57, 0])
        with pytest.raises(EnvelopeViolation, match="speed 3"):
            link.move_j(READY_Q, speed=3.0)
        with pytest.raises(EnvelopeViolation, match="TCP z"):
            link.move_l([-0.4, -0.2, 0.7, 2.2, 2.2, 0.0])
        q0 = np.array(link.state().q_rad)
        times = np.linspace(0, 0.2, 101)
        with pytest.raises(EnvelopeViolation, match="speed"):
            link.servo_trajectory(times, q0 + np.outer(times * 5.0, [1, 0, 0, 0, 0, 0]))
        with pytest.raises(EnvelopeViolation, match="away from the current q"):
            link.servo_trajectory(times, np.tile(q0 + 0.1, (len(times), 1)))
        with emulator.faults() as faults:
            assert faults.status()["stats"]["commands"] == before
        link.move_j(READY_Q, 1.0, 1.4)
        assert np.abs(np.array(link.state().q_rad) - READY_Q).max() < 1e-4


def test_servo_trajectory_through_the_driver(emulator):
    with RobotLink(HOST) as link:
        link.move_j(READY_Q, 1.0, 1.4)
        times = np.linspace(0, 1.0, 126)
        q = np.asarray(READY_Q) + np.outer(0.1 * (1 - np.cos(np.pi * times)) / 2, [0, 1, 0, 0, 0, 0])
        report = link.servo_trajectory(times, q, lookahead_s=0.03)
        assert len(report.lateness_s) == 126 and report.period_s == pytest.approx(1 / 125)
        assert abs(report.q_final_rad[1] - q[-1, 1]) < 2e-3


def test_stop_tcp_and_payload_through_the_driver(emulator):
    with RobotLink(HOST) as link:
        link.move_j(READY_Q, 1.0, 1.4)
        link.set_tcp([0.0, 0.0, 0.12, 0.0, 0.0, 0.0])
        link.set_payload(0.6, [0.0, 0.0, 0.04])
        state = link.state()
        assert state.tcp_offset == [0.0, 0.0, 0.12, 0.0, 0.0, 0.0]
        assert np.allclose(link.tcp_pose_of(state.q_rad)[:3, 3], state.tcp_pose[:3], atol=1e-9)
        link.stop()
        link.set_tcp([0.0] * 6)
    with emulator.faults() as faults:
        status = faults.status()
    assert status["payload_kg"] == pytest.approx(0.6) and status["stats"]["commands"].get("34", 0) >= 1


def test_envelope_file(tmp_path):
    good = tmp_path / "envelope.yaml"
    good.write_text("workspace_min_m: [-0.5, -0.5, 0.1]\nmax_joint_speed_rad_s: 0.3\n")
    envelope = load_envelope(good)
    assert envelope.workspace_min_m == [-0.5, -0.5, 0.1] and envelope.max_joint_speed_rad_s == 0.3
    bad = tmp_path / "bad.yaml"
    bad.write_text("max_joint_speed: 1\n")
    proc = run_cli("robot", "move", "--host", HOST, "--joints", ",".join(map(str, READY_Q)), "--envelope", bad, "--dry-run",
                   script="grasp")
    assert_clean_input_error(proc, str(bad), "max_joint_speed")


def test_robot_move_dry_run_and_refusals():
    proc = run_cli("robot", "move", "--host", "127.0.0.32", "--joints", ",".join(map(str, READY_Q)), "--dry-run", script="grasp")
    assert proc.returncode == 0, proc.stderr
    assert "would send: moveJ(q=[0.200000, -1.400000" in proc.stdout
    proc = run_cli("robot", "move", "--host", "127.0.0.32", "--joints", "0,0,9,0,0,0", "--dry-run",
                   script="grasp")
    assert_clean_input_error(proc, "--joints", "joint 2 must be in -6.28319..6.28319 rad, got '9'")


def test_robot_status_and_move_commands(emulator):
    proc = run_cli("robot", "status", "--host", HOST, script="grasp")
    assert proc.returncode == 0, proc.stderr
    assert f"connected to {HOST}" in proc.stdout and "robot mode: RUNNING" in proc.stdout
    assert "controller: 3.15" in proc.stdout
    target = [0.1, -1.5, 1.5, -1.5, -1.5, 0.1]
    refused = run_cli("robot", "move", "--host", HOST, "--joints", ",".join(map(str, target)), script="grasp")
    assert_clean_input_error(refused, "move not confirmed")
    moved = run_cli("robot", "move", "--host", HOST, "--joints", ",".join(map(str, target)), "--yes", script="grasp")
    assert moved.returncode == 0, moved.stderr
    assert "q (rad): +0.10000 -1.50000 +1.50000 -1.50000 -1.50000 +0.10000" in moved.stdout


def test_robot_status_without_robot_is_a_one_line_error():
    proc = run_cli("robot", "status", "--host", "127.0.0.33", "--timeout", "2", script="grasp")
    assert proc.returncode == 1 and "Traceback" not in proc.stderr
    assert proc.stderr.strip() == "error: 127.0.0.33:30004: connection refused (nothing listens there)"


def test_emulate_ur_prints_one_ready_line_and_stops_on_sigterm():
    code = "import sys, cli; sys.exit(cli.grasp_main())"
    process, line = start_process(["-c", code, "emulate-ur", "--host", "127.0.0.34", "--version", "3.15"],
                                  READY_PREFIX, 15.0)
    assert "host=127.0.0.34 version=3.15" in line and "rate=125Hz" in line
    process.send_signal(signal.SIGTERM)
    assert process.wait(timeout=10) == 0
    assert process.stdout.read() == ""
    process.stdout.close()
