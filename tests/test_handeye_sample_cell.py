"""Hand-eye on the simulated cell's sample set: accuracy, board-order consistency, robustness, eye-to-hand."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
import yaml

from calib.boards import DEFAULT_BOARD_FILE, load_board
from calib.camera_file import read_camera_file
from calib.handeye.pipeline import calibrate_handeye
from calib.intrinsics.detect_views import detect_board_in_images
from calib.intrinsics.image_set import list_images
from calib.transforms import invert, nested_list, transform_distance
from conftest import run_cli
from handeye_fixtures import HANDEYE_SAMPLES
from sim.board_renderer import render_board_view
from sim.camera_model import d435i_color_camera
from sim.handeye_cell import T_BASE_BOARD_TRUE, T_EE_CAM_TRUE


@pytest.fixture(scope="module")
def sample_run(sample_camera_file):
    """The demo's chain: intrinsics calibrated from the sample boards, then hand-eye."""
    return calibrate_handeye(HANDEYE_SAMPLES / "poses.yaml", sample_camera_file, load_board(DEFAULT_BOARD_FILE),
                             images=HANDEYE_SAMPLES / "images")


@pytest.fixture(scope="module")
def true_intrinsics_run(true_camera_file):
    """The hand-eye solve alone, on the simulated camera's exact intrinsics."""
    return calibrate_handeye(HANDEYE_SAMPLES / "poses.yaml", true_camera_file, load_board(DEFAULT_BOARD_FILE),
                             images=HANDEYE_SAMPLES / "images")


def test_sample_set_shape(handeye_truth):
    assert len(handeye_truth["views"]) >= 15
    poses = yaml.safe_load((HANDEYE_SAMPLES / "poses.yaml").read_text())["poses"]
    forms = {next(k for k in ("tcp_pose", "T_base_ee", "position") if k in p) for p in poses}
    assert forms == {"tcp_pose", "T_base_ee", "position"}


def test_demo_chain_is_within_a_millimetre(sample_run, handeye_truth):
    dt, dr = transform_distance(sample_run.X, np.array(handeye_truth["T_ee_cam"]))
    print(f"sample cell, calibrated intrinsics: refined {dt * 1000:.3f} mm / {np.degrees(dr):.4f} deg")
    assert dt < 1e-3 and np.degrees(dr) < 0.1


def test_refined_is_closer_than_tsai(true_intrinsics_run, handeye_truth):
    run = true_intrinsics_run
    truth = np.array(handeye_truth["T_ee_cam"])
    dt, dr = transform_distance(run.X, truth)
    tsai_dt, tsai_dr = transform_distance(run.methods["TSAI"]["X"], truth)
    print(f"sample cell, exact intrinsics: refined {dt * 1000:.3f} mm / {np.degrees(dr):.4f} deg, "
          f"Tsai {tsai_dt * 1000:.3f} mm / {np.degrees(tsai_dr):.4f} deg")
    assert dt < 1e-3 and np.degrees(dr) < 0.1
    assert dt < tsai_dt and dr < tsai_dr


def test_uncertainty_is_honest(true_intrinsics_run, handeye_truth):
    run = true_intrinsics_run
    truth = np.array(handeye_truth["T_ee_cam"])
    error = np.abs(run.X[:3, 3] - truth[:3, 3])
    assert np.all(run.sigma_translation_m > 0)
    assert np.all(error < 4 * run.sigma_translation_m), (error, run.sigma_translation_m)


def test_half_turned_board_orders_are_made_consistent(sample_run, sample_camera_file):
    """The sample set holds views the detector returns half-turned; the solve makes them agree."""
    board = load_board(DEFAULT_BOARD_FILE)
    detection = detect_board_in_images(list_images(HANDEYE_SAMPLES / "images"), board)
    truth = yaml.safe_load((HANDEYE_SAMPLES / "ground_truth.yaml").read_text())
    camera = d435i_color_camera()
    raw_turned = []
    for view, station in zip(detection.views, truth["views"]):
        T_cam_board = invert(np.array(station["T_base_ee"]) @ T_EE_CAM_TRUE) @ T_BASE_BOARD_TRUE
        corners = board.object_points() @ T_cam_board[:3, :3].T + T_cam_board[:3, 3]
        expected = camera.project(corners)
        if np.abs(view.image_points_px[::-1] - expected).max() < 1.0:
            raw_turned.append(view.name)
    assert 3 <= len(raw_turned) < len(detection.views)
    assert sample_run.excluded == []
    # All views end in one board frame: Y_i = T_base_ee_i X C_i agree to well under a millimetre.
    consistency = sample_run.methods["TSAI"]["consistency"]
    assert consistency["translation_max_mm"] < 1.0


def test_cli_output_file(sample_camera_file, tmp_path):
    out = tmp_path / "handeye.yaml"
    proc = run_cli("handeye", "--poses", HANDEYE_SAMPLES / "poses.yaml", "--images", HANDEYE_SAMPLES / "images",
                   "--intrinsics", sample_camera_file, "--out", out)
    assert proc.returncode == 0, proc.stderr
    for method in ("TSAI", "PARK", "HORAUD", "ANDREFF", "DANIILIDIS", "refined"):
        assert method in proc.stdout
    assert "leave-one-out" in proc.stdout and "through the measured robot poses" in proc.stdout
    assert "robot pose error:" in proc.stdout and "(estimated from the data)" in proc.stdout
    data = yaml.safe_load(out.read_text())
    T = np.array(data["T_ee_cam"])
    assert T.shape == (4, 4)
    assert np.allclose(T[:3, 3], data["T_ee_cam_translation_m"])
    assert len(data["T_ee_cam_quaternion_xyzw"]) == 4 and np.array(data["T_base_board"]).shape == (4, 4)
    assert len(data["uncertainty_1sigma"]["translation_mm"]) == 3
    assert data["intrinsics"]["sha256"] == read_camera_file(sample_camera_file).source_sha256
    assert data["created_at"].endswith("Z") and data["format_version"] == 1 and data["software_version"]
    assert len(data["per_view"]) >= 15
    assert all("rms_px" in v and "pnp_rms_px" in v and "T_base_cam" in v for v in data["per_view"])
    assert all(0 < v["pnp_rms_px"] < 0.5 for v in data["per_view"])
    assert set(data["closed_form"]) == {"TSAI", "PARK", "HORAUD", "ANDREFF", "DANIILIDIS"}
    assert set(data["leave_one_out"]) == set(data["closed_form"]) | {"refined"}
    assert data["noise"]["estimated"] == ["pixel", "robot_translation", "robot_rotation"]
    assert (tmp_path / "handeye_report.png").stat().st_size > 10_000


def test_wrong_pairing_is_detected_and_named(sample_camera_file, handeye_copy, handeye_truth):
    images, poses_path = handeye_copy
    data = yaml.safe_load(poses_path.read_text())
    data["poses"][3]["image"], data["poses"][8]["image"] = data["poses"][8]["image"], data["poses"][3]["image"]
    poses_path.write_text(yaml.safe_dump(data))
    run = calibrate_handeye(poses_path, sample_camera_file, load_board(DEFAULT_BOARD_FILE), images=images)
    excluded = sorted(e["image"] for e in run.excluded)
    assert excluded == sorted([data["poses"][3]["image"], data["poses"][8]["image"]])
    dt, dr = transform_distance(run.X, np.array(handeye_truth["T_ee_cam"]))
    assert dt < 1e-3 and np.degrees(dr) < 0.1


def test_motion_blurred_view_is_excluded(sample_camera_file, handeye_copy, handeye_truth):
    """The camera was still moving during one exposure: the image is a blend along 4 mm of travel."""
    images, poses_path = handeye_copy
    board = load_board(DEFAULT_BOARD_FILE)
    station = handeye_truth["views"][5]
    T_base_cam = np.array(station["T_base_ee"]) @ T_EE_CAM_TRUE
    rng = np.random.default_rng(0)
    frames = []
    for shift in np.linspace(0.0, 0.004, 5):
        moved = T_base_cam.copy()
        moved[:3, 3] += T_base_cam[:3, :3] @ np.array([shift, 0.0, 0.0])
        frames.append(render_board_view(d435i_color_camera(), board, invert(moved) @ T_BASE_BOARD_TRUE, rng,
                                        supersample=3).image.astype(float))
    cv2.imwrite(str(images / station["image"]), np.mean(frames, axis=0).astype(np.uint8))
    run = calibrate_handeye(poses_path, sample_camera_file, board, images=images)
    assert [e["image"] for e in run.excluded] == [station["image"]]
    dt, dr = transform_distance(run.X, np.array(handeye_truth["T_ee_cam"]))
    assert dt < 1e-3 and np.degrees(dr) < 0.1


def _synthetic_camera_poses(tmp_path, setup, rotations_deg, seed=4):
    """Pose files for a chain with known X, with the given flange rotations (rotation vectors, degrees)."""
    rng = np.random.default_rng(seed)
    from calib.transforms import from_ur_pose

    X = from_ur_pose([0.03, -0.05, 0.06, 0.1, -0.05, 1.2])
    Y = from_ur_pose([0.5, 0.1, 0.02, 3.0, 0.1, 0.2])
    robot, cams = [], []
    for i, rotvec in enumerate(rotations_deg):
        T_base_ee = from_ur_pose(np.concatenate([[0.4 + 0.02 * i, 0.1 * np.sin(i), 0.4], np.radians(rotvec)]))
        A = T_base_ee if setup == "eye-in-hand" else invert(T_base_ee)
        C = invert(X) @ invert(A) @ Y
        robot.append(T_base_ee)
        cams.append(C @ from_ur_pose(np.concatenate([rng.normal(0, 1e-5, 3), rng.normal(0, 1e-5, 3)])))
    names = [f"v{i:02d}" for i in range(len(robot))]
    (tmp_path / "poses.yaml").write_text(yaml.safe_dump(
        {"poses": [{"image": n, "T_base_ee": nested_list(T)} for n, T in zip(names, robot)]}))
    (tmp_path / "cams.yaml").write_text(yaml.safe_dump(
        {"poses": [{"image": n, "T_cam_board": nested_list(T)} for n, T in zip(names, cams)]}))
    return X


VARIED_ROTATIONS = [[180 + a, b, c] for a, b, c in
                    [(0, 0, 0), (25, 0, 10), (-20, 15, 30), (0, -25, -20), (15, 20, 60), (-25, -10, 90),
                     (10, 30, -45), (-15, -30, 120)]]


def test_eye_to_hand(tmp_path):
    X = _synthetic_camera_poses(tmp_path, "eye-to-hand", VARIED_ROTATIONS)
    proc = run_cli("handeye", "--poses", tmp_path / "poses.yaml", "--camera-poses", tmp_path / "cams.yaml",
                   "--setup", "eye-to-hand", "--out", tmp_path / "he.yaml", "--json")
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    assert result["setup"] == "eye-to-hand"
    dt, dr = transform_distance(np.array(result["T_base_cam"]), X)
    assert dt < 1e-4 and dr < 1e-4


def test_translation_only_motion_is_refused(tmp_path):
    _synthetic_camera_poses(tmp_path, "eye-in-hand", [[180, 0, 0]] * 6)
    proc = run_cli("handeye", "--poses", tmp_path / "poses.yaml", "--camera-poses", tmp_path / "cams.yaml",
                   "--out", tmp_path / "he.yaml")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "rotates at most" in proc.stderr and "add stations" in proc.stderr
    assert not (tmp_path / "he.yaml").exists()


def test_parallel_rotation_axes_are_refused(tmp_path):
    _synthetic_camera_poses(tmp_path, "eye-in-hand", [[180, 0, 0], [200, 0, 0], [160, 0, 0], [215, 0, 0]])
    proc = run_cli("handeye", "--poses", tmp_path / "poses.yaml", "--camera-poses", tmp_path / "cams.yaml",
                   "--out", tmp_path / "he.yaml")
    assert proc.returncode == 2 and "nearly one axis" in proc.stderr


def test_refine_intrinsics_pulls_a_wrong_focal_length_back(true_camera_file, tmp_path, handeye_truth):
    """A camera file whose fx, fy are 3 px long, with a loose prior: the joint solve moves them toward the truth."""
    from calib.handeye.refine import RefinementOptions

    data = yaml.safe_load(true_camera_file.read_text())
    data["camera_matrix"]["data"][0] += 3.0
    data["camera_matrix"]["data"][4] += 3.0
    data["calibration"] = {"rms_px": 0.15, "std_devs": {"fx": 5.0, "fy": 5.0, "cx": 2.0, "cy": 2.0}}
    wrong = tmp_path / "camera_wrong.yaml"
    wrong.write_text(yaml.safe_dump(data))
    board = load_board(DEFAULT_BOARD_FILE)
    run = calibrate_handeye(HANDEYE_SAMPLES / "poses.yaml", wrong, board, images=HANDEYE_SAMPLES / "images",
                            options=RefinementOptions(refine_intrinsics=True))
    fx_true = handeye_truth["camera_matrix"][0][0]
    assert abs(run.refinement.camera_matrix[0, 0] - fx_true) < 1.0
    fixed = calibrate_handeye(HANDEYE_SAMPLES / "poses.yaml", wrong, board, images=HANDEYE_SAMPLES / "images",
                              options=RefinementOptions(refine_intrinsics=False))
    truth = np.array(handeye_truth["T_ee_cam"])
    assert transform_distance(run.X, truth)[0] < transform_distance(fixed.X, truth)[0]
