"""Hand-eye on the real external pose-pair data sets: OpenCV's exact regression pairs and camodocal's noisy pairs."""

from __future__ import annotations

import json

import cv2
import numpy as np
import yaml

from calib.handeye.closed_form import compare_methods
from calib.transforms import invert, nested_list
from conftest import run_cli, shared_data


def _write_pose_files(folder, robot_poses, camera_poses):
    names = [f"pair_{i:02d}" for i in range(len(robot_poses))]
    poses = {"poses": [{"image": n, "T_base_ee": nested_list(T, 17)} for n, T in zip(names, robot_poses)]}
    cams = {"poses": [{"image": n, "T_cam_board": nested_list(T, 17)} for n, T in zip(names, camera_poses)]}
    (folder / "poses.yaml").write_text(yaml.safe_dump(poses))
    (folder / "camera_poses.yaml").write_text(yaml.safe_dump(cams))
    return folder / "poses.yaml", folder / "camera_poses.yaml"


def _handeye_json(tmp_path, poses, cams):
    proc = run_cli("handeye", "--poses", poses, "--camera-poses", cams, "--out", tmp_path / "handeye.yaml", "--json")
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def test_opencv_regression_24871_is_exact(tmp_path):
    data = yaml.safe_load((shared_data("opencv_handeye_regression_24871") / "pairs.yaml").read_text())
    robot = [np.array(v["T_base_gripper"]) for v in data["views"]]
    cams = [np.array(v["T_cam_target"]) for v in data["views"]]
    result = _handeye_json(tmp_path, *_write_pose_files(tmp_path, robot, cams))
    error = np.abs(np.array(result["T_ee_cam"]) - np.array(data["T_gripper_cam_true"])).max()
    print(f"regression_24871: max |T_ee_cam - truth| = {error:.2e}")
    assert error < 1e-9
    for method, entry in result["closed_form"].items():
        assert np.abs(np.array(entry["T_ee_cam"]) - np.array(data["T_gripper_cam_true"])).max() < 1e-9, method


def _camodocal_pairs():
    folder = shared_data("camodocal_example_pairs")
    storage = cv2.FileStorage(str(folder / "TransformPairsInput.yml"), cv2.FILE_STORAGE_READ)
    count = int(storage.getNode("frameCount").real())
    robot = [storage.getNode(f"T1_{i}").mat() for i in range(count)]
    cams = [invert(storage.getNode(f"T2_{i}").mat()) for i in range(count)]  # T2 is the camera pose in the marker
    return robot, cams


def test_camodocal_noisy_pairs_outlier_is_excluded_and_spread_improves(tmp_path):
    robot, cams = _camodocal_pairs()
    all_views = compare_methods(robot, cams)
    best_before = min(e["consistency"]["translation_rms_mm"] for e in all_views.values() if e)
    result = _handeye_json(tmp_path, *_write_pose_files(tmp_path, robot, cams))
    excluded = [e["image"] for e in result["excluded_views"]]
    assert "pair_36" in excluded and len(excluded) <= 3
    kept = [i for i in range(len(robot)) if f"pair_{i:02d}" not in excluded]
    X = np.array(result["T_ee_cam"])
    from calib.handeye.chain import consistency

    spread = consistency([robot[i] for i in kept], X, [cams[i] for i in kept])
    print(f"camodocal: excluded {excluded}; spread {spread['translation_rms_mm']:.1f} mm / "
          f"{spread['rotation_rms_deg']:.2f} deg (best closed form on all views: {best_before:.1f} mm)")
    assert spread["translation_rms_mm"] < 0.6 * best_before
    assert spread["rotation_rms_deg"] < 3.0
