"""`calib capture` against the closed-loop simulated cell over the real protocols: the unmodified ur_rtde client
drives the emulated UR5 and the frames come from the cell's camera port (`sim:HOST`), rendered from the arm's pose.
The solve must land within 1 mm / 0.1 deg of the cell's true camera mount, with no station colliding in the cell's
real world (its racks and tubes, not the planner's default scene)."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from calib.boards import DEFAULT_BOARD_FILE, load_board
from calib.capture.plan import camera_shape
from calib.files import load_mapping
from calib.frame_sources import open_frame_source
from calib.frame_sources.realsense import RecordingEnded
from calib.handeye.handeye_file import read_handeye_file
from calib.handeye.pose_file import read_robot_poses
from calib.transforms import invert, make_transform, transform_distance
from conftest import REPO, assert_clean_input_error, run_cli
from grasp.kinematics import UR5
from grasp.motion.cell import cell_checker
from grasp.motion.scene import Scene
from grasp.motion.shapes import box_at, cylinder_at
from grasp.robot.link import RobotLink
from sim.cell.launch import start_cell_process
from sim.cell.world_client import WorldClient
from sim.handeye_cell import IK_SEEDS, look_at_camera_pose
from sim.ur5_kinematics import ur5_numeric_ik

HOST = "127.0.0.170"
NOBODY = "127.0.0.179"
SEED = 3


@pytest.fixture(scope="module")
def cell():
    with start_cell_process(HOST, seed=SEED) as process:
        with WorldClient(HOST) as client:
            yield client.world(), client.tubes()
        assert process.process.poll() is None


def look_at_the_board(world, offset=(0.05, 0.05, 0.45)):
    """Move the arm so that the true camera looks at the board from above (the user's jog before a capture)."""
    T_base_board = np.array(world["T_base_board_true"])
    centre = T_base_board[:3, :3] @ load_board(DEFAULT_BOARD_FILE).centre_m() + T_base_board[:3, 3]
    T_base_ee = look_at_camera_pose(centre + offset, centre, 0.3) @ invert(np.array(world["T_ee_cam_true"]))
    q = ur5_numeric_ik(T_base_ee, IK_SEEDS)
    with RobotLink(HOST) as link:
        link.move_j(q)
        return list(link.state().q_rad)


def world_checker(world, tubes):
    """A collision checker of the cell's real world: table, both racks, every tube, the camera at its true mount."""
    obstacles = []
    for rack in world["racks"]:
        size = np.array(rack["size_m"])
        T = np.array(rack["T_base_rack"]) @ make_transform(np.eye(3), [0, 0, -size[2] / 2])
        obstacles.append(box_at(rack["name"], T[:3, 3], size, T[:3, :3]))
    for tube in tubes:
        T = np.array(tube["T_base_tube"]) @ make_transform(np.eye(3), [0, 0, tube["length_m"] / 2])
        obstacles.append(cylinder_at(tube["id"], T[:3, 3], tube["outer_radius_m"], tube["length_m"], T[:3, :3]))
    scene = Scene(table=box_at("table", (0.0, 0.0, -0.025), (2.0, 2.0, 0.05)), obstacles=tuple(obstacles))
    return cell_checker(scene, UR5, 0.0, held=camera_shape().moved(np.array(world["T_ee_cam_true"])))


def capture(*args, timeout=600):
    return run_cli("capture", "--robot", HOST, "--camera", f"sim:{HOST}", *map(str, args), timeout=timeout)


def test_dry_run_lists_stations_reachability_and_path_without_moving(cell, tmp_path):
    q_before = look_at_the_board(cell[0])
    proc = capture("--out", tmp_path / "dry", "--stations", 18, "--dry-run", timeout=300)
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert "18 stations reachable, 0 unreachable; planned path" in out
    assert sum("; reachable, move " in line for line in out.splitlines()) == 18
    assert out.rstrip().endswith("dry run: nothing moved")
    assert not (tmp_path / "dry").exists()
    with RobotLink(HOST) as link:
        assert np.abs(np.array(link.state().q_rad) - q_before).max() < 1e-6


def test_an_interrupted_capture_leaves_a_usable_partial_set_and_its_recording(cell, tmp_path):
    look_at_the_board(cell[0])
    code = "import sys, cli; sys.exit(cli.main())"
    argv = [sys.executable, "-c", code, "capture", "--robot", HOST, "--camera", f"sim:{HOST}", "--out",
            str(tmp_path / "partial"), "--stations", "8", "--record", str(tmp_path / "frames.db3")]
    # A run started in the background of a non-interactive shell inherits SIGINT ignored; Ctrl-C is the default.
    process = subprocess.Popen(argv, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 300
    lines = []
    while time.monotonic() < deadline:
        line = process.stdout.readline()
        lines.append(line)
        if line.startswith("[ 4/8]") or not line:
            break
    process.send_signal(signal.SIGINT)
    out, err = process.communicate(timeout=60)
    assert process.returncode == 130, "".join(lines) + out + err
    assert "interrupted:" in out and "Traceback" not in err
    poses = read_robot_poses(tmp_path / "partial" / "poses.yaml")
    images = sorted(p.name for p in (tmp_path / "partial" / "images").glob("*.png"))
    accepted = [line for line in lines if line.startswith("[") and " corners, frame t " in line]
    assert len(poses) >= len(accepted) >= 3 and sorted(poses) == images, "".join(lines)
    source = open_frame_source(f"bag:{tmp_path / 'frames.db3'}")
    stamps = []
    try:
        while True:
            stamps.append(source.grab(timeout_s=5).timestamp_s)
    except RecordingEnded:
        pass
    finally:
        source.close()
    recorded = load_mapping(tmp_path / "partial" / "poses.yaml", "poses")["poses"]
    assert len(stamps) >= len(recorded) + 1  # the first view and one frame per view at least
    for entry in recorded:  # every view's frame is in the recording, with its timestamp
        assert np.min(np.abs(np.array(stamps) - entry["timestamp_s"])) < 1e-5


def test_capture_18_stations_then_the_solve_lands_on_the_true_mount(cell, tmp_path):
    world, tubes = cell
    look_at_the_board(world)
    out = tmp_path / "capture"
    proc = capture("--out", out, "--stations", 18, timeout=900)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-2000:]
    station_lines = [line for line in proc.stdout.splitlines() if line.startswith("[")]
    assert len(station_lines) == 18
    assert "advice: intrinsics:" in proc.stdout and "advice: hand-eye:" in proc.stdout
    solved = read_handeye_file(out / "handeye.yaml")
    dt, dr = transform_distance(solved.X, np.array(world["T_ee_cam_true"]))
    assert dt < 0.001 and np.degrees(dr) < 0.1, (dt, np.degrees(dr))
    entries = load_mapping(out / "poses.yaml", "poses")["poses"]
    assert len(entries) >= 16
    checker = world_checker(world, tubes)
    for entry in entries:
        assert checker.is_free(entry["q"]), (entry["image"], checker.closest_pair(entry["q"]))
    stamps = [entry["timestamp_s"] for entry in entries]
    assert stamps == sorted(stamps)


def test_bad_input_is_one_clear_line(cell, tmp_path):
    q_start = [0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]
    with RobotLink(HOST) as link:
        link.move_j(q_start)  # looking away from the board
    assert_clean_input_error(capture("--out", tmp_path / "a", "--dry-run"), "not in the first view", "--board-pose")
    look_at_the_board(cell[0])
    assert_clean_input_error(capture("--out", tmp_path / "b", "--distance", 1.9, "--dry-run"),
                             "none of the 18 stations is reachable", "out of reach")
    assert_clean_input_error(run_cli("capture", "--robot", NOBODY, "--camera", f"sim:{HOST}", "--out", tmp_path,
                                     "--dry-run"), f"--robot {NOBODY}")
    assert_clean_input_error(run_cli("capture", "--robot", HOST, "--camera", "realsense", "--out", tmp_path,
                                     "--dry-run"), "no RealSense device is connected")
    assert_clean_input_error(run_cli("capture", "--robot", HOST, "--camera", "realsense:841512070123", "--out",
                                     tmp_path, "--dry-run"), "realsense:841512070123")
    assert_clean_input_error(run_cli("capture", "--robot", HOST, "--camera", f"sim:{NOBODY}", "--out", tmp_path,
                                     "--dry-run"), f"sim:{NOBODY}")
