"""`grasp pick --views`: the pick looks at its target again from candidate poses around the source rack and fuses
its top over the views (grasp.pick.more_views), in the simulated cell over the real protocols."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from conftest import assert_clean_input_error, run_cli
from grasp.pick.record import PANEL_PX, read_records
from grasp.pick.trial_calibration import calibrate_for_mount
from sim.cell.launch import start_cell_process
from sim.cell.world_client import WorldClient

HOST = "127.0.0.151"


@pytest.fixture(scope="module")
def cell():
    with start_cell_process(HOST, seed=0) as process:
        yield process.host


@pytest.fixture(scope="module")
def verified(cell, sample_camera_file, tmp_path_factory):
    """camera.yaml and a hand-eye calibrated and verified for this cell's own camera mount, as a trial's."""
    with WorldClient(cell) as world:
        true_mount = np.array(world.world()["T_ee_cam_true"])
    camera, handeye, summary = calibrate_for_mount(true_mount, sample_camera_file, tmp_path_factory.mktemp("cal"), 3)
    assert summary["verified"]
    return camera, handeye


def test_more_views_are_taken_logged_and_used_only_when_they_confirm_the_first(cell, verified, tmp_path):
    camera, handeye = verified
    proc = run_cli("pick", "--robot", HOST, "--gripper", HOST, "--camera", f"sim:{HOST}", "--intrinsics", camera,
                   "--handeye", handeye, "--log", tmp_path / "picks.jsonl", "--png-dir", tmp_path / "png",
                   "--method", "oracle", "--views", "3", script="grasp", timeout=400)
    record = read_records(tmp_path / "picks.jsonl")[-1]
    assert "Traceback" not in proc.stdout + proc.stderr
    assert record["looks"], (proc.stdout[-2000:], proc.stderr[-2000:])
    with WorldClient(HOST) as world:
        true_tops = np.array([t["visible_top_centre_m"] for t in world.tubes()])
    for looks, attempt in zip(record["looks"], record["attempts"]):
        names = [v["name"] for v in looks["views"]]
        print(f"\nviews {names}, used {looks['used']}, skipped {len(looks['skipped'])}")
        for fused in looks["fused"]:
            if fused["present"]:
                error = np.linalg.norm(true_tops - fused["top_base_m"], axis=1).min()
                print(f"  {fused['views']} views: sigma {1e3 * fused['sigma_horizontal_m']:.2f} / "
                      f"{1e3 * fused['sigma_vertical_m']:.2f} mm, nearest true top {1e3 * error:.1f} mm")
        assert names[0] == "first" and len(set(names)) == len(names) and 2 <= len(names) <= 3
        assert len(looks["fused"]) == len(names)
        chosen = np.array(attempt["tube"]["top_base_m"])
        went_for_target = attempt["tube"]["index"] == looks["target_index"]
        if looks["used"]:  # the fused top replaced the first view's: the pick tried it first
            assert looks["fused"][-1]["present"]
            assert np.linalg.norm(true_tops - looks["fused"][-1]["top_base_m"], axis=1).min() < 0.003
            if went_for_target:
                assert np.allclose(chosen, looks["fused"][-1]["top_base_m"], atol=1e-5)
        elif went_for_target:  # not confirmed: the first view's detection was left as it was
            assert np.allclose(chosen, looks["first_view_top_base_m"], atol=1e-5)
        assert "more_views" in attempt["timings_s"]
        assert all(len(v["camera_base_m"]) == 3 for v in looks["views"])
    png = cv2.imread(record["png"])
    assert png is not None and png.shape[1] == 3 * PANEL_PX[0]
    top_view = png[:, 2 * PANEL_PX[0]:]
    looks_colour = np.all(top_view == (200, 0, 200), axis=2)  # the views' crosses and the fused top's ellipse
    assert looks_colour.sum() > 20

def test_a_method_without_cues_or_a_dry_run_takes_one_view_and_says_why(cell, verified, tmp_path):
    camera, handeye = verified
    for extra, note in ((["--method", "fdc", "--dry-run"], "a dry run"), (["--method", "raw"], "raw has no cues")):
        run_cli("pick", "--robot", HOST, "--gripper", HOST, "--camera", f"sim:{HOST}", "--intrinsics", camera,
                "--handeye", handeye, "--log", tmp_path / "picks.jsonl", "--png-dir", tmp_path / "png",
                "--views", "3", *extra, script="grasp", timeout=300)
        record = read_records(tmp_path / "picks.jsonl")[-1]
        assert note in record.get("views_note", ""), record.get("views_note")
        assert "looks" not in record


@pytest.mark.parametrize("value", ["0", "-2", "many"])
def test_a_bad_view_count_is_one_line_exit_2(tmp_path, value):
    camera = tmp_path / "camera.yaml"
    proc = run_cli("pick", "--robot", HOST, "--gripper", HOST, "--camera", f"sim:{HOST}", "--intrinsics", camera,
                   "--handeye", camera, "--views", value, script="grasp")
    assert_clean_input_error(proc, "--views")
