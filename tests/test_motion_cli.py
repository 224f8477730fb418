"""`grasp plan` as a user runs it: JSON and text output, the PNG plot, a scene file, bad input and failure."""

from __future__ import annotations

import json

import numpy as np
import pytest

from calib.files import atomic_write_text, dump_yaml
from calib.transforms import from_ur_pose, make_transform, to_ur_pose
from conftest import assert_clean_input_error, run_cli
from grasp.kinematics import URKinematics
from grasp.motion.pose_planning import free_goals, make_planner
from grasp.motion.scene import default_scene

TOOL_DOWN = np.diag([1.0, -1.0, -1.0])


def csv(values):
    return ",".join(f"{v:.6f}" for v in values)


@pytest.fixture(scope="module")
def request_args():
    """Flange 20 mm below the tube tops beside the rack, to the mirror pose on its other side."""
    scene = default_scene()
    arm = URKinematics()
    z = scene.tubes[0].top_z + scene.gripper.T_flange_tcp()[2, 3] - 0.02
    q_start = free_goals(arm, make_planner(scene, arm).checker, make_transform(TOOL_DOWN, [0.45, -0.25, z]),
                         np.array([2.4, -1.4, 1.9, -2.1, -1.57, 0.0]))[0]
    return q_start, to_ur_pose(make_transform(TOOL_DOWN, [0.45, 0.25, z]))


def test_plan_json_has_the_promised_keys(request_args, tmp_path):
    q_start, pose = request_args
    proc = run_cli("plan", f"--from-q={csv(q_start)}", f"--to-pose={csv(pose)}", "--json", timeout=120,
                   script="grasp")
    assert proc.returncode == 0, proc.stderr
    plan = json.loads(proc.stdout)
    assert {"ok", "duration_s", "min_clearance_m", "q_final", "samples"} <= set(plan)
    assert plan["ok"] and plan["min_clearance_m"] >= 0.01 and plan["clearance_m"] == 0.01
    samples = np.array(plan["samples"])
    assert samples.shape[1] == 7 and np.allclose(np.diff(samples[:, 0]), 1 / 125.0, atol=1e-6)
    assert np.abs(samples[0, 1:] - np.round(q_start, 6)).max() < 1e-9
    assert samples[-1, 0] >= plan["duration_s"]
    reached = URKinematics().forward(np.array(plan["q_final"]))
    assert np.abs(reached - from_ur_pose(pose)).max() < 1e-5
    assert np.abs(samples[-1, 1:] - plan["q_final"]).max() < 1e-8


def test_plan_text_and_plot(request_args, tmp_path):
    q_start, pose = request_args
    png = tmp_path / "profiles.png"
    proc = run_cli("plan", f"--from-q={csv(q_start)}", f"--to-pose={csv(pose)}", "--plot", png, timeout=120,
                   script="grasp")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("plan: ") and "minimum clearance" in proc.stdout
    assert "servoJ stream" in proc.stdout and f"wrote {png}" in proc.stdout
    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20000


def test_plan_with_a_scene_file_and_a_tcp(request_args, tmp_path):
    q_start, _ = request_args
    scene_file = tmp_path / "open.yaml"
    atomic_write_text(scene_file, dump_yaml({"clearance_m": 0.02,
                                             "table": {"center_m": [0.3, 0.0, -0.025], "size_m": [1.4, 1.6, 0.05]}}))
    tcp = [0.0, 0.0, 0.14, 0.0, 0.0, 0.0]
    goal = to_ur_pose(make_transform(TOOL_DOWN, [0.45, 0.0, 0.1]))
    proc = run_cli("plan", f"--from-q={csv(q_start)}", f"--to-pose={csv(goal)}", "--scene", scene_file,
                   f"--tcp={csv(tcp)}", "--json", timeout=120, script="grasp")
    assert proc.returncode == 0, proc.stderr
    plan = json.loads(proc.stdout)
    assert plan["ok"] and plan["clearance_m"] == 0.02 and plan["min_clearance_m"] >= 0.02
    reached = URKinematics(T_flange_tcp=from_ur_pose(tcp)).forward(np.array(plan["q_final"]))
    assert np.abs(reached[:3, 3] - [0.45, 0.0, 0.1]).max() < 1e-5


def test_unreachable_pose_exits_1_with_ok_false(request_args):
    q_start, _ = request_args
    proc = run_cli("plan", f"--from-q={csv(q_start)}", "--to-pose=1.5,0,0.3,3.14159,0,0", "--json", timeout=120,
                   script="grasp")
    assert proc.returncode == 1
    plan = json.loads(proc.stdout)
    assert plan["ok"] is False and "out of reach" in plan["reason"] and plan["samples"] == []


@pytest.mark.parametrize("args, fragments", [
    (["--from-q=1,2,3", "--to-pose=0.4,0,0.3,3.14,0,0"], ["argument --from-q", "needs 6 comma-separated"]),
    (["--from-q=0,0,0,0,0,0", "--to-pose=0.4,0,0.3,x,0,0"], ["argument --to-pose", "needs 6"]),
    (["--from-q=0,0,0,0,0,0", "--to-pose=0.4,0,0.3,3.14,0,0", "--clearance=-1"],
     ["argument --clearance", "must be in 0..0.5 m"]),
])
def test_bad_arguments_exit_2(args, fragments):
    assert_clean_input_error(run_cli("plan", *args, timeout=120, script="grasp"), *fragments)


def test_bad_scene_file_exits_2_naming_it(tmp_path):
    scene_file = tmp_path / "bad.yaml"
    scene_file.write_text("rack: {center_m: [0.4, 0.0], size_m: [0.2, 0.1, 0.06]}\n")
    proc = run_cli("plan", "--from-q=0,0,0,0,0,0", "--to-pose=0.4,0,0.3,3.14,0,0", "--scene", scene_file,
                   timeout=120, script="grasp")
    assert_clean_input_error(proc, str(scene_file), "rack.center_m must be a list of 3 numbers")
    assert proc.stdout == ""


def test_unwritable_plot_exits_2(request_args, tmp_path):
    q_start, pose = request_args
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    proc = run_cli("plan", f"--from-q={csv(q_start)}", f"--to-pose={csv(pose)}", "--plot", blocker / "p.png",
                   timeout=120, script="grasp")
    assert_clean_input_error(proc, "argument --plot", str(blocker / "p.png"), "is a file, not a folder")
