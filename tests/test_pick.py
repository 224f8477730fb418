"""`grasp pick` against the simulated cell over the real protocols (ur_rtde, PGI Modbus RTU, the cell's camera and
world ports): its refusal paths, each one clear line and exit code 1, and what it leaves behind (log, PNG)."""

from __future__ import annotations

import datetime as dt
import threading
import time

import numpy as np
import pytest
import yaml

from calib.files import atomic_write_text, dump_yaml
from calib.validation.gate import parse_time
from calib.validation.pipeline import run_verification
from calib.validation.record import record_digest
from conftest import SAMPLE_BOARDS, assert_clean_input_error, run_cli
from grasp.kinematics import UR5
from grasp.kinematics.dh import flange_pose
from calib.transforms import make_transform
from grasp.pick.record import read_records
from grasp.pick.trial_calibration import calibrate_for_mount
from sim.cell.launch import start_cell_process
from sim.cell.world_client import WorldClient
from sim.ur_emulator.faults import FaultClient

HOST = "127.0.0.150"
SEED = 0


@pytest.fixture(scope="module")
def cell():
    with start_cell_process(HOST, seed=SEED) as process:
        yield process.host


@pytest.fixture()
def verified(cell_copy):
    """camera.yaml and handeye.yaml with a passing verification record beside them."""
    camera, handeye = cell_copy
    run = run_verification("validate", camera, handeye, SAMPLE_BOARDS / "validation" / "ok" / "poses.yaml",
                           SAMPLE_BOARDS / "validation" / "ok" / "images")
    assert run.result.passed
    return camera, handeye


def pick(camera, handeye, tmp_path, *extra, timeout=240):
    """Run `grasp pick` on the cell; returns the process and the log's records."""
    proc = run_cli("pick", "--robot", HOST, "--gripper", HOST, "--camera", f"sim:{HOST}", "--intrinsics", camera,
                   "--handeye", handeye, "--log", tmp_path / "picks.jsonl", "--png-dir", tmp_path / "png", *extra,
                   script="grasp", timeout=timeout)
    log = tmp_path / "picks.jsonl"
    return proc, read_records(log) if log.is_file() else []


def assert_one_failure_line(proc, *fragments) -> str:
    """Exit 1 with the failure as the last output line, no traceback."""
    assert proc.returncode == 1, (proc.stdout[-2000:], proc.stderr[-2000:])
    assert "Traceback" not in proc.stderr + proc.stdout
    line = (proc.stdout + proc.stderr).strip().splitlines()[-1]
    for fragment in fragments:
        assert fragment in line, (fragment, line)
    return line


def tubes_in_source(cell_host) -> dict:
    """Tube id -> its slot, for every tube the world reports."""
    with WorldClient(cell_host) as world:
        return {t["id"]: t["slot"] for t in world.tubes()}


def test_stale_calibration_is_refused_before_anything_moves(cell, verified, tmp_path):
    camera, handeye = verified
    record_path = handeye.parent / "verification.yaml"
    record = yaml.safe_load(record_path.read_text())
    old = parse_time(record["created_at"]) - dt.timedelta(hours=13)
    record["created_at"] = old.isoformat().replace("+00:00", "Z")
    record["record_sha256"] = record_digest(record)
    atomic_write_text(record_path, dump_yaml(record))
    with FaultClient(cell) as faults:
        before = faults.status()["q"]
    proc, _ = pick(camera, handeye, tmp_path)
    assert_one_failure_line(proc, "calibration not verified", "older than the shift")
    with FaultClient(cell) as faults:
        assert np.allclose(faults.status()["q"], before, atol=1e-6)


def test_raw_depth_finds_no_tube_and_says_so(cell, verified, tmp_path):
    proc, records = pick(*verified, tmp_path, "--method", "raw")
    assert_one_failure_line(proc, "no tube found (raw depth)")
    assert records[-1]["cause"] == "not_detected" and not records[-1]["ok"]
    assert records[-1]["inputs"]["method"] == "raw" and len(records[-1]["inputs"]["handeye_sha256"]) == 64
    assert list((tmp_path / "png").glob("pick-*.png"))


def test_a_tube_that_cannot_be_placed_is_unreachable(cell, verified, tmp_path):
    with WorldClient(cell) as world:
        racks = {rack["name"]: rack for rack in world.world()["racks"]}
    far = np.array(racks["destination"]["T_base_rack"])
    far[:2, 3] = [1.4, 0.0]  # beyond the UR5's 0.85 m reach
    racks["destination"]["T_base_rack"] = far.tolist()
    layout = tmp_path / "layout.yaml"
    layout.write_text(yaml.safe_dump({"racks": racks}))
    before = tubes_in_source(cell)
    proc, records = pick(*verified, tmp_path, "--method", "fdc", "--layout", layout)
    assert_one_failure_line(proc, "no detected tube can be grasped and placed", "above slot 0,0")
    assert records[-1]["cause"] == "unreachable"
    assert len(records[-1]["views_without_plan"]) == 1  # it looked once more, from straight above, before giving up
    assert tubes_in_source(cell) == before


def test_gripper_reporting_no_object_makes_one_retry_then_fails(cell, sample_camera_file, tmp_path):
    # A calibration verified against views of a camera mounted 35 mm further back along its axis than the cell's
    # real one: every top is estimated 35 mm too high, so the fingers close above the tube, on nothing.
    with WorldClient(cell) as world:
        true_mount = np.array(world.world()["T_ee_cam_true"])
    shifted = true_mount @ make_transform(np.eye(3), [0.0, 0.0, -0.035])
    camera, handeye, summary = calibrate_for_mount(shifted, sample_camera_file, tmp_path / "cal", 7)
    assert summary["verified"]
    before = tubes_in_source(cell)
    proc, records = pick(camera, handeye, tmp_path, "--method", "fdc", timeout=400)
    assert_one_failure_line(proc, "FAIL (no_object)", "no object")
    attempts = records[-1]["attempts"]
    assert len(attempts) == 2 and attempts[0]["outcome"]["cause"] == "no_object"
    assert tubes_in_source(cell) == before
    with FaultClient(cell) as faults:
        flange = flange_pose(UR5, np.array(faults.status()["q"]))
    assert flange[2, 3] > 0.2  # back up the lift line, not left among the tubes


def _watch_for_descent(cell_host, stop: threading.Event, injected: list) -> None:
    """Inject a protective stop once the flange has moved straight down (x, y still, z falling) for 0.15 s."""
    with FaultClient(cell_host) as faults:
        track = []
        while not stop.is_set():
            T = flange_pose(UR5, np.array(faults.status()["q"]))
            track = (track + [(time.monotonic(), T[:3, 3])])[-30:]
            recent = [p for t, p in track if t > time.monotonic() - 0.15]
            if len(recent) >= 4:
                xy = np.linalg.norm(recent[-1][:2] - recent[0][:2])
                if xy < 0.001 and recent[0][2] - recent[-1][2] > 0.004 and T[2, 2] < -0.99:
                    injected.append(faults.inject("protective_stop"))
                    return
            time.sleep(0.02)


def test_protective_stop_during_the_descent_stops_and_opens_nothing(cell, verified, tmp_path):
    before = tubes_in_source(cell)
    stop, injected = threading.Event(), []
    watcher = threading.Thread(target=_watch_for_descent, args=(cell, stop, injected), daemon=True)
    watcher.start()
    try:
        proc, records = pick(*verified, tmp_path, "--method", "fdc")
    finally:
        stop.set()
        watcher.join(timeout=5)
    assert injected, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert_one_failure_line(proc, "robot fault during approach+descent", "protective")
    assert records[-1]["cause"] == "fault"
    with FaultClient(cell) as faults:
        assert faults.status()["safety_mode"] == 3  # still in the protective stop: nothing moved it on
        faults.inject("clear")
    assert tubes_in_source(cell) == before
    # The next pick finds the arm among the tubes: it goes straight up before planning to the viewing pose.
    proc, records = pick(*verified, tmp_path, "--method", "raw")
    assert_one_failure_line(proc, "no tube found (raw depth)")
    assert "escape" in records[-1]["timings_s"] and "view" in records[-1]["timings_s"]


def test_bad_options_are_one_line_exit_2(tmp_path):
    camera = tmp_path / "camera.yaml"
    proc = run_cli("pick", "--robot", HOST, "--gripper", HOST, "--camera", "realsense", "--intrinsics", camera,
                   "--handeye", camera, "--method", "oracle", script="grasp")
    assert_clean_input_error(proc, "--method oracle")
    proc = run_cli("pick", "--robot", HOST, "--gripper", HOST, "--camera", f"sim:{HOST}", "--intrinsics", camera,
                   "--handeye", camera, "--place", "first", script="grasp")
    assert_clean_input_error(proc, "--place")
