"""Intrinsics refined with the hand-eye chain by default, on the weak simulated cell (`sim.weak_cell`), and the real
pose-pair sets unchanged."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import yaml

from calib.camera_file import read_camera_file
from calib.files import sha256_file
from calib.handeye.pipeline import calibrate_handeye
from calib.handeye.refine import RefinementOptions
from calib.transforms import invert, nested_list, transform_distance
from conftest import run_cli, shared_data
from sim.weak_cell import generate_weak_cell


@pytest.fixture(scope="module")
def cell(tmp_path_factory):
    """The weak cell and its reduced-model intrinsics (k3 held, tangential zeroed), asked for explicitly so that the
    test does not depend on what the automatic model choice picks on these views."""
    folder = tmp_path_factory.mktemp("weak_cell")
    truth = yaml.safe_load(generate_weak_cell(folder).read_text())
    proc = run_cli("intrinsics", "--detections", folder / "detections.yaml", "--out", folder / "camera.yaml",
                   "--zero-tangential", "--fix-k3", "--no-report")
    assert proc.returncode == 0, proc.stderr
    return folder, truth


def _handeye(cell, name, *flags):
    folder, _ = cell
    out = folder / name / "handeye.yaml"
    before = sha256_file(folder / "camera.yaml")
    proc = run_cli("handeye", "--poses", folder / "handeye" / "poses.yaml", "--images", folder / "handeye" / "images",
                   "--intrinsics", folder / "camera.yaml", "--out", out, "--no-report", "--no-leave-one-out", *flags)
    assert proc.returncode == 0, proc.stderr
    assert sha256_file(folder / "camera.yaml") == before
    return out, yaml.safe_load(out.read_text()), proc.stdout


@pytest.fixture(scope="module")
def default_run(cell):
    return _handeye(cell, "default")


@pytest.fixture(scope="module")
def fixed_run(cell):
    return _handeye(cell, "fixed", "--no-refine-intrinsics")


def _errors(mapping, truth):
    dt, dr = transform_distance(np.array(mapping["T_ee_cam"]), np.array(truth["T_ee_cam"]))
    return dt * 1000, np.degrees(dr)


def test_the_reduced_model_is_off_as_on_the_users_cell(cell):
    folder, truth = cell
    camera = read_camera_file(folder / "camera.yaml")
    K_true = np.array(truth["camera_matrix"])
    offset = np.abs(camera.camera_matrix[:2, 2] - K_true[:2, 2])
    print(f"reduced model principal point off by {offset} px")
    assert offset.min() > 0.8 and np.all(camera.dist_coeffs[2:] == 0)


def test_default_frees_the_tangential_terms_and_meets_the_goals(default_run, cell):
    _, truth = cell
    out, mapping, stdout = default_run
    decision = mapping["intrinsics_refinement"]
    print(decision["reason"])
    assert decision["refined"] and {"p1", "p2"} <= set(decision["freed_coefficients"])
    assert "intrinsics: refined with the chain (" in stdout
    refined = read_camera_file(out.parent / decision["refined_camera_file"]["file"])
    true_dist, K_true = np.array(truth["distortion_coefficients"]), np.array(truth["camera_matrix"])
    for index in (2, 3):
        print(f"p{index - 1}: {refined.dist_coeffs[index]:.5f} (truth {true_dist[index]:.5f})")
        assert np.sign(refined.dist_coeffs[index]) == np.sign(true_dist[index])
        assert abs(refined.dist_coeffs[index] - true_dist[index]) < 0.5 * abs(true_dist[index])
    pp = np.abs(refined.camera_matrix[:2, 2] - K_true[:2, 2])
    mm, deg = _errors(mapping, truth)
    print(f"default: {mm:.3f} mm, {deg:.4f} deg, principal point off by {pp} px")
    assert mm <= 0.2 and deg <= 0.04 and np.all(pp <= 0.4)


def test_with_no_flags_at_all_the_cell_meets_the_goals(cell):
    """The user's path: `calib intrinsics` with its automatic model choice, then `calib handeye` with no flags. The
    hand-eye views agree with the intrinsics views, so the joint solve combines both."""
    folder, truth = cell
    auto = folder / "auto"
    proc = run_cli("intrinsics", "--detections", folder / "detections.yaml", "--out", auto / "camera.yaml",
                   "--no-report")
    assert proc.returncode == 0, proc.stderr
    out = auto / "handeye.yaml"
    proc = run_cli("handeye", "--poses", folder / "handeye" / "poses.yaml", "--images", folder / "handeye" / "images",
                   "--intrinsics", auto / "camera.yaml", "--out", out, "--no-report", "--no-leave-one-out")
    assert proc.returncode == 0, proc.stderr
    mapping = yaml.safe_load(out.read_text())
    decision = mapping["intrinsics_refinement"]
    print(decision["reason"])
    assert decision["refined"] and "agree" in decision["reason"]
    refined = read_camera_file(auto / decision["refined_camera_file"]["file"])
    pp = np.abs(refined.camera_matrix[:2, 2] - np.array(truth["camera_matrix"])[:2, 2])
    mm, deg = _errors(mapping, truth)
    print(f"no flags: {mm:.3f} mm, {deg:.4f} deg, principal point off by {pp} px")
    assert mm <= 0.2 and deg <= 0.04 and np.all(pp <= 0.4)


def test_no_refine_intrinsics_reproduces_the_fixed_solve(fixed_run, default_run, cell):
    folder, truth = cell
    out, mapping, stdout = fixed_run
    assert mapping["intrinsics_refinement"] == {"refined": False, "reason": "--no-refine-intrinsics",
                                                "freed_coefficients": [], "not_significant": {},
                                                "held_out_rms_px": {}}
    assert not (out.parent / "camera.refined.yaml").exists()
    assert "intrinsics: held fixed (--no-refine-intrinsics)" in stdout
    from calib.boards import DEFAULT_BOARD_FILE, load_board

    held = calibrate_handeye(folder / "handeye" / "poses.yaml", folder / "camera.yaml", load_board(DEFAULT_BOARD_FILE),
                             folder / "handeye" / "images", options=RefinementOptions(refine_intrinsics=False),
                             with_leave_one_out=False)
    assert np.abs(held.X - np.array(mapping["T_ee_cam"])).max() < 1e-8
    fixed_deg, default_deg = _errors(mapping, truth)[1], _errors(default_run[1], truth)[1]
    print(f"rotation error: fixed intrinsics {fixed_deg:.4f} deg, default {default_deg:.4f} deg")
    assert fixed_deg > 0.1 and fixed_deg > 2 * default_deg


def test_refined_camera_file_is_a_new_version_beside_the_output(default_run, cell):
    folder, _ = cell
    out, mapping, _ = default_run
    entry = mapping["intrinsics_refinement"]["refined_camera_file"]
    path = out.parent / entry["file"]
    assert path.name == "camera.refined.yaml" and sha256_file(path) == entry["sha256"]
    data = yaml.safe_load(path.read_text())
    for key in ("image_width", "image_height", "camera_name", "camera_matrix", "distortion_model",
                "distortion_coefficients", "rectification_matrix", "projection_matrix"):
        assert key in data, key
    block = data["calibration"]
    assert block["refined_from"] == {"file": "camera.yaml", "sha256": sha256_file(folder / "camera.yaml")}
    assert block["reason"] == mapping["intrinsics_refinement"]["reason"] and block["created_at"]
    assert block["std_devs"]["k3"] == 0.0 and block["std_devs"]["p1"] > 0
    camera = read_camera_file(path)
    assert np.allclose(camera.camera_matrix, np.array(data["camera_matrix"]["data"]).reshape(3, 3))
    original = read_camera_file(folder / "camera.yaml")
    assert not np.allclose(camera.dist_coeffs, original.dist_coeffs)


def _pose_files(folder, robot, cams):
    names = [f"pair_{i:02d}" for i in range(len(robot))]
    (folder / "poses.yaml").write_text(yaml.safe_dump(
        {"poses": [{"image": n, "T_base_ee": nested_list(T, 17)} for n, T in zip(names, robot)]}))
    (folder / "cams.yaml").write_text(yaml.safe_dump(
        {"poses": [{"image": n, "T_cam_board": nested_list(T, 17)} for n, T in zip(names, cams)]}))
    return folder / "poses.yaml", folder / "cams.yaml"


def _real_sets():
    pairs = yaml.safe_load((shared_data("opencv_handeye_regression_24871") / "pairs.yaml").read_text())
    yield ("opencv_handeye_regression_24871", [np.array(v["T_base_gripper"]) for v in pairs["views"]],
           [np.array(v["T_cam_target"]) for v in pairs["views"]])
    storage = cv2.FileStorage(str(shared_data("camodocal_example_pairs") / "TransformPairsInput.yml"),
                              cv2.FILE_STORAGE_READ)
    count = int(storage.getNode("frameCount").real())
    yield ("camodocal_example_pairs", [storage.getNode(f"T1_{i}").mat() for i in range(count)],
           [invert(storage.getNode(f"T2_{i}").mat()) for i in range(count)])


def test_real_sets_are_unchanged(tmp_path):
    for name, robot, cams in _real_sets():
        folder = tmp_path / name
        folder.mkdir()
        poses, cam_poses = _pose_files(folder, robot, cams)
        default = calibrate_handeye(poses, None, camera_poses_path=cam_poses, with_leave_one_out=False)
        fixed = calibrate_handeye(poses, None, camera_poses_path=cam_poses, with_leave_one_out=False,
                                  options=RefinementOptions(refine_intrinsics=False))
        print(f"{name}: intrinsics decision {default.intrinsics_decision}, "
              f"max |X difference| {np.abs(default.X - fixed.X).max():.1e}")
        assert default.intrinsics_decision is None and np.abs(default.X - fixed.X).max() < 1e-12


def test_commands_that_read_the_chain_take_its_refined_camera_file(default_run, cell, tmp_path):
    """Given the camera file the hand-eye solve refined, validate, the gate, the pick and locate-tubes use the
    refined model beside handeye.yaml, with which T_ee_cam was solved; a refined file that was changed is refused."""
    import shutil

    from calib.errors import InputError
    from calib.handeye.handeye_file import read_handeye_file

    folder, _ = cell
    out, mapping, _ = default_run
    handeye = read_handeye_file(out)
    refined = out.parent / mapping["intrinsics_refinement"]["refined_camera_file"]["file"]
    assert handeye.camera_file(folder / "camera.yaml") == refined
    assert handeye.camera_file(refined) == refined
    assert handeye.solved_with(sha256_file(folder / "camera.yaml")) and handeye.solved_with(sha256_file(refined))
    assert not handeye.solved_with("0" * 64)
    copy = tmp_path / "copy"
    shutil.copytree(out.parent, copy)
    (copy / refined.name).write_text((copy / refined.name).read_text().replace("camera_name", "camera_name_"))
    with pytest.raises(InputError, match="missing or changed"):
        read_handeye_file(copy / out.name).camera_file(folder / "camera.yaml")
