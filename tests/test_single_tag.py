"""Eye-to-hand with one AprilTag: a fixed camera and a 48 mm tag36h11 tag on the flange (the simulated cell of
sim.tag_cell, shipped as data/sample_boards/handeye_tag): corner accuracy, the hand-eye result against the truth,
IPPE's flipped poses, bad tag specifications, a view without the tag, and the set's regeneration."""

from __future__ import annotations

import json
import shutil

import cv2
import numpy as np
import pytest
import yaml

from calib.boards import load_board, resolve_board
from calib.camera_file import CameraModel
from calib.handeye.chain import robot_side
from calib.handeye.pose_file import read_robot_poses
from calib.handeye.tag_poses import resolve_tag_poses, square_pose_candidates
from calib.transforms import rotation_angle_rad, transform_distance
from calib.views import ObservedView
from conftest import SAMPLE_BOARDS, assert_clean_input_error, run_cli
from sim.camera_model import d435i_color_camera
from sim.tag_cell import FAR_VIEWS, TAG_FILE_NAME, generate_tag_cell_samples
from test_sample_data_regeneration import _same_file  # YAML numbers to their last bits, other files byte for byte

CELL = SAMPLE_BOARDS / "handeye_tag"
TAG_SPEC = "36h11:3:0.048"


@pytest.fixture(scope="module")
def truth():
    return yaml.safe_load((CELL / "ground_truth.yaml").read_text())


@pytest.fixture(scope="module")
def detections(truth):
    """{image: (detected 4 x 2 corners, true 4 x 2 corners)} for every view of the cell (px)."""
    tag, camera = load_board(CELL / TAG_FILE_NAME), d435i_color_camera()
    found = {}
    for view in truth["views"]:
        detection = tag.detect(cv2.imread(str(CELL / "images" / view["image"]), cv2.IMREAD_GRAYSCALE))
        T = np.array(view["T_cam_board"])
        found[view["image"]] = (None if detection is None else detection.image_points_px,
                                camera.project(tag.object_points() @ T[:3, :3].T + T[:3, 3]))
    return found


def _angle_deg(T_a, T_b) -> float:
    return float(np.degrees(rotation_angle_rad(T_a[:3, :3] @ T_b[:3, :3].T)))


def test_the_tag_file_and_the_command_line_name_the_same_tag():
    assert load_board(CELL / TAG_FILE_NAME) == resolve_board(tag=TAG_SPEC)
    assert load_board(CELL / TAG_FILE_NAME).describe() == {"type": "apriltag", "family": "36h11", "id": 3,
                                                            "tag_size_m": 0.048}


def test_detection_finds_the_four_corners_within_a_third_of_a_pixel(truth, detections):
    far = set(truth["far_views"])
    errors = {name: np.linalg.norm(found - true, axis=1) for name, (found, true) in detections.items()
              if found is not None}
    assert set(errors) == set(detections), "the tag was missed in some views"
    regular = np.concatenate([e for name, e in errors.items() if name not in far])
    dim = np.concatenate([e for name, e in errors.items() if name in far])
    print(f"tag corners: {len(regular)} in good light mean {regular.mean():.3f} max {regular.max():.3f} px; "
          f"{len(dim)} far and dim mean {dim.mean():.3f} max {dim.max():.3f} px")
    assert regular.max() < 0.3 and regular.mean() < 0.15
    assert dim.max() < 1.0


@pytest.fixture(scope="module")
def tag_run(sample_camera_file, tmp_path_factory):
    """`calib handeye --setup eye-to-hand --tag` on the cell, intrinsics from the checkerboard sample set."""
    out = tmp_path_factory.mktemp("tag_run") / "handeye.yaml"
    proc = run_cli("handeye", "--setup", "eye-to-hand", "--poses", CELL / "poses.yaml", "--images", CELL / "images",
                   "--intrinsics", sample_camera_file, "--tag", TAG_SPEC, "--out", out, "--json")
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout), out


def test_eye_to_hand_on_the_tag_cell_within_a_millimetre(tag_run, truth):
    result, out = tag_run
    dt, dr = transform_distance(np.array(result["T_base_cam"]), np.array(truth["T_base_cam"]))
    bt, br = transform_distance(np.array(result["T_ee_board"]), np.array(truth["T_ee_board"]))
    sigma_mm = np.array(result["uncertainty_1sigma"]["translation_mm"])
    print(f"tag cell, {len(result['per_view'])} views: T_base_cam {dt * 1000:.3f} mm / {np.degrees(dr):.4f} deg "
          f"(1-sigma {np.round(sigma_mm, 3)} mm), T_ee_tag {bt * 1000:.3f} mm / {np.degrees(br):.4f} deg")
    assert dt < 1e-3 and np.degrees(dr) < 0.1
    assert bt < 1e-3 and np.degrees(br) < 0.1
    assert result["setup"] == "eye-to-hand" and result["board"]["type"] == "apriltag"
    assert {check["check"] for check in result["input_checks"]} == {"intrinsics", "pose conventions"}
    assert all(check["passed"] for check in result["input_checks"])
    assert out.is_file() and out.with_name("handeye_report.png").is_file()
    assert len(result["per_view"]) >= 15 and result["board_not_found"] == []


def test_the_refinement_beats_every_closed_form_method(tag_run, truth):
    """The closed forms see the tag's poses (a far one off by degrees), the refinement its corners."""
    result, _ = tag_run
    T_true = np.array(truth["T_base_cam"])
    refined = transform_distance(np.array(result["T_base_cam"]), T_true)
    for name, entry in result["closed_form"].items():
        if entry is not None:
            assert refined[0] < transform_distance(np.array(entry["T_base_cam"]), T_true)[0], name


def _noisy_flip(view, camera, T_true, seed=0, sigma_px=0.3, draws=400):
    """The view with Gaussian corner noise (px per coordinate, as a poorer camera gives) drawn until IPPE's
    lower-error solution is the flipped one, at least 10 deg farther from the truth than the other."""
    rng = np.random.default_rng(seed)
    for _ in range(draws):
        noisy = ObservedView(view.name, view.image_points_px + rng.normal(0, sigma_px, (4, 2)), view.object_points_m)
        candidates = square_pose_candidates(noisy, camera)
        if len(candidates) == 2 and _angle_deg(candidates[0].T_cam_board, T_true) > 10 + _angle_deg(
                candidates[1].T_cam_board, T_true):
            return noisy
    raise AssertionError(f"no draw of {draws} flips {view.name}")


def test_a_flipped_pose_is_resolved_by_the_robot_motion(truth, detections):
    sim = d435i_color_camera()
    camera = CameraModel(sim.K, sim.dist, (sim.width_px, sim.height_px), "plumb_bob")
    tag = load_board(CELL / TAG_FILE_NAME)
    robot = read_robot_poses(CELL / "poses.yaml")
    names = [v["image"] for v in truth["views"]]
    T_true = {v["image"]: np.array(v["T_cam_board"]) for v in truth["views"]}
    views = [ObservedView(n, detections[n][0], tag.object_points()) for n in names]
    flipped_at = names.index(truth["far_views"][0])
    views[flipped_at] = _noisy_flip(views[flipped_at], camera, T_true[names[flipped_at]])
    resolved = resolve_tag_poses(views, camera, [robot_side(robot[n], "eye-to-hand") for n in names])
    naive = square_pose_candidates(views[flipped_at], camera)[0].T_cam_board
    chosen = resolved.poses[flipped_at].T_cam_board
    print(f"{names[flipped_at]} with 0.3 px corner noise: the lower reprojection error "
          f"{_angle_deg(naive, T_true[names[flipped_at]]):.1f} deg off, the robot's choice "
          f"{_angle_deg(chosen, T_true[names[flipped_at]]):.1f} deg off")
    assert flipped_at in resolved.flipped or flipped_at in resolved.refused
    if flipped_at in resolved.flipped:
        assert _angle_deg(chosen, T_true[names[flipped_at]]) < _angle_deg(naive, T_true[names[flipped_at]]) - 10
    for j, name in enumerate(names):  # every view ends at the candidate nearer the truth
        if j not in resolved.refused:
            nearest = min(resolved.candidates[j], key=lambda p: _angle_deg(p.T_cam_board, T_true[name]))
            assert resolved.poses[j] is nearest, name


def test_a_robot_pose_of_another_station_is_refused(truth, detections):
    """A view paired with the wrong flange pose agrees with the chain in neither IPPE solution."""
    sim = d435i_color_camera()
    camera = CameraModel(sim.K, sim.dist, (sim.width_px, sim.height_px), "plumb_bob")
    tag = load_board(CELL / TAG_FILE_NAME)
    robot = read_robot_poses(CELL / "poses.yaml")
    names = [v["image"] for v in truth["views"]]
    A = [robot_side(robot[n], "eye-to-hand") for n in names]
    A[2] = A[9]
    resolved = resolve_tag_poses([ObservedView(n, detections[n][0], tag.object_points()) for n in names], camera, A)
    assert 2 in resolved.refused and "robot motion" in resolved.refused[2]
    assert set(resolved.refused) <= {2, 9}


@pytest.mark.parametrize("spec, fragments", [
    ("25h9:3:0.048", ["unknown tag family '25h9'", "36h11"]),
    ("36h11:3:0", ["tag_size_m must be in 0.001..0.5 m, got 0"]),
    ("36h11:3:48", ["tag_size_m", "looks like millimetres"]),
    ("36h11:587:0.048", ["id must be in 0..586, got 587"]),
    ("36h11:-1:0.048", ["id must be in 0..586, got -1"]),
    ("36h11:3", ["must be FAMILY:ID:SIZE_M"]),
    ("36h11:three:0.048", ["the id must be an integer"]),
])
def test_a_bad_tag_spec_exits_2_with_one_line(spec, fragments, sample_camera_file, tmp_path):
    proc = run_cli("handeye", "--setup", "eye-to-hand", "--poses", CELL / "poses.yaml", "--images", CELL / "images",
                   "--intrinsics", sample_camera_file, "--tag", spec, "--out", tmp_path / "he.yaml")
    assert_clean_input_error(proc, *fragments)
    assert not (tmp_path / "he.yaml").exists()


@pytest.mark.parametrize("text, fragments", [
    ("type: apriltag\nfamily: 16h5\nid: 3\ntag_size_m: 0.048\n", ["unknown tag family '16h5'"]),
    ("type: apriltag\nfamily: 36h11\nid: 3\ntag_size_m: 48\n", ["tag_size_m", "looks like millimetres"]),
    ("type: apriltag\nfamily: 36h11\nid: 1000\ntag_size_m: 0.048\n", ["id must be in 0..586"]),
    ("type: apriltag\nfamily: 36h11\ntag_size_m: 0.048\n", ["id must be an integer"]),
])
def test_a_bad_tag_board_file_exits_2_with_one_line(text, fragments, sample_camera_file, tmp_path):
    board = tmp_path / "tag.yaml"
    board.write_text(text)
    proc = run_cli("handeye", "--setup", "eye-to-hand", "--poses", CELL / "poses.yaml", "--images", CELL / "images",
                   "--intrinsics", sample_camera_file, "--board", board, "--out", tmp_path / "he.yaml")
    assert_clean_input_error(proc, str(board), *fragments)


def test_a_view_without_the_tag_is_skipped_with_a_note(sample_camera_file, truth, tmp_path):
    """The tag hidden in one view (a gripper finger over it): that view is named and skipped, the rest solve."""
    shutil.copytree(CELL / "images", tmp_path / "images")
    hidden = "tag_05.png"
    image = cv2.imread(str(tmp_path / "images" / hidden), cv2.IMREAD_GRAYSCALE)
    T = np.array(next(v for v in truth["views"] if v["image"] == hidden)["T_cam_board"])
    centre = d435i_color_camera().project(T[:3, 3][None])[0]
    cv2.circle(image, tuple(int(v) for v in np.round(centre)), 40, 90, -1)
    cv2.imwrite(str(tmp_path / "images" / hidden), image)
    out = tmp_path / "he.yaml"
    proc = run_cli("handeye", "--setup", "eye-to-hand", "--poses", CELL / "poses.yaml", "--images",
                   tmp_path / "images", "--intrinsics", sample_camera_file, "--tag", TAG_SPEC, "--out", out,
                   "--no-leave-one-out", "--no-report")
    assert proc.returncode == 0, proc.stderr
    assert f"  {hidden}: board not found" in proc.stdout
    result = yaml.safe_load(out.read_text())
    assert result["board_not_found"] == [hidden] and hidden not in [v["image"] for v in result["per_view"]]
    dt, dr = transform_distance(np.array(result["T_base_cam"]), np.array(truth["T_base_cam"]))
    assert dt < 1e-3 and np.degrees(dr) < 0.1


def test_the_tag_cell_regenerates_identically(truth, tmp_path):
    """The generator makes the shipped set: the truth, the poses, the tag file and two views (one far) byte for
    byte (each view renders from its own generator)."""
    rendered = (0, len(truth["views"]) - FAR_VIEWS)
    generate_tag_cell_samples(tmp_path, seed=truth["seed"], render_views=rendered)
    written = sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*") if p.is_file())
    assert written == sorted(["ground_truth.yaml", "poses.yaml", TAG_FILE_NAME,
                              *(f"images/tag_{i:02d}.png" for i in rendered)])
    for name in written:
        assert _same_file(tmp_path / name, CELL / name), name
