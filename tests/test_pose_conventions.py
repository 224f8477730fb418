"""Inputs that are well-formed but wrong in meaning (calib.handeye.conventions): each wrong reading of the poses,
the other --setup, and intrinsics of another camera exit 1 with one FAIL line naming it, and nothing is written; the
correct input still passes with its usual accuracy; --force writes with a warning. `calib validate` refuses the
calibration's own training views."""

from __future__ import annotations

import time

import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

import cli
from calib.boards import resolve_board
from calib.camera_file import read_camera_file
from calib.handeye.board_poses import estimate_board_pose
from calib.handeye.conventions import check_intrinsics
from calib.handeye.inputs import board_views_for_camera
from calib.handeye.pose_file import read_robot_poses
from calib.transforms import from_ur_pose, invert, nested_list, quaternion_xyzw, transform_distance
from conftest import SAMPLE_BOARDS, shared_data
from handeye_fixtures import HANDEYE_SAMPLES
from test_handeye_reference_data import _camodocal_pairs, _eth_pairs

IMAGES = HANDEYE_SAMPLES / "images"
SAMPLE_POSES = HANDEYE_SAMPLES / "poses.yaml"
ROBOT_KEYS = {"matrix": "T_base_ee", "rotvec": "tcp_pose"}
CAMERA_KEYS = {"matrix": "T_cam_board", "rotvec": "rvec"}


def _calib(argv, capsys) -> tuple[int, str, str]:
    """Run `calib ...` in this process; (exit code, stdout, stderr)."""
    code = cli.main([str(a) for a in argv])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def _entry(name, T, form, keys, wrong=None) -> dict:
    """A pose entry of T in `form` (matrix, rotvec or quaternion), written with the mistake `wrong` (None, degrees,
    wxyz, transposed or inverted)."""
    T = invert(T) if wrong == "inverted" else T.copy()
    if form == "matrix":
        if wrong == "transposed":
            T[:3, :3] = T[:3, :3].T
        return {"image": name, keys["matrix"]: nested_list(T, 15)}
    if form == "quaternion":
        q = quaternion_xyzw(T)
        return {"image": name, "position": T[:3, 3].tolist(),
                "quaternion": (np.roll(q, 1) if wrong == "wxyz" else q).tolist()}
    rotvec = Rotation.from_matrix(T[:3, :3]).as_rotvec()
    rotvec = np.degrees(rotvec) if wrong == "degrees" else rotvec
    if keys is ROBOT_KEYS:
        return {"image": name, "tcp_pose": [*T[:3, 3].tolist(), *rotvec.tolist()]}
    return {"image": name, "rvec": rotvec.tolist(), "tvec": T[:3, 3].tolist()}


def _write(path, poses: dict, form, keys, wrong=None):
    """Write {name: T} as a `poses:` file; `form` is one form for all entries or {name: form}."""
    forms = form if isinstance(form, dict) else dict.fromkeys(poses, form)
    path.write_text(yaml.safe_dump({"poses": [_entry(n, T, forms[n], keys, wrong) for n, T in poses.items()]}))
    return path


def _sample_forms() -> dict:
    """{image: form} of the shipped sample poses.yaml, which mixes tcp_pose, T_base_ee and position + quaternion."""
    entries = yaml.safe_load(SAMPLE_POSES.read_text())["poses"]
    return {e["image"]: "rotvec" if "tcp_pose" in e else "matrix" if "T_base_ee" in e else "quaternion"
            for e in entries}


def _fail_line(code, out, err, *fragments) -> str:
    """Check a failed input check: exit 1, one 'FAIL:' line on stderr naming every fragment, no traceback."""
    assert code == 1, (code, out, err)
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("FAIL: "), err
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])
    return lines[0]


@pytest.fixture(scope="module")
def sample_robot():
    return read_robot_poses(SAMPLE_POSES)


@pytest.fixture(scope="module")
def long_focal_camera(sample_camera_file, tmp_path_factory):
    """The sample camera with fx and fy 3 % too long: a camera file of another unit of the same model."""
    data = yaml.safe_load(sample_camera_file.read_text())
    data["camera_matrix"]["data"][0] *= 1.03
    data["camera_matrix"]["data"][4] *= 1.03
    path = tmp_path_factory.mktemp("long_focal") / "camera.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _left_intrinsics():
    return shared_data("opencv_samples_left_right") / "left_intrinsics.yml"


SAMPLE_CASES = {  # name: (forms of the entries, mistake, extra arguments, the reading the FAIL line names)
    "quaternions w first": ("quaternion", "wxyz", [], "as quaternions in w, x, y, z order"),
    "quaternions w first in the quaternion entries only": ("mixed", "wxyz", [], "as quaternions in w, x, y, z order"),
    "rotation blocks transposed": ("matrix", "transposed", [], "with their rotation matrices transposed"),
    "rotation blocks transposed in the matrix entries only": ("mixed", "transposed", [],
                                                              "with their rotation matrices transposed"),
    "T_ee_base for T_base_ee": ("mixed", "inverted", [], "as T_ee_base, the inverse of the flange pose"),
    "eye-to-hand on eye-in-hand data": ("mixed", None, ["--setup", "eye-to-hand"], "with --setup eye-in-hand"),
}


@pytest.mark.parametrize("case", SAMPLE_CASES)
def test_a_wrong_pose_convention_on_the_sample_cell_is_named(case, sample_robot, sample_camera_file, tmp_path, capsys):
    form, wrong, extra, reading = SAMPLE_CASES[case]
    poses = _write(tmp_path / "poses.yaml", sample_robot, _sample_forms() if form == "mixed" else form, ROBOT_KEYS,
                   wrong)
    out = tmp_path / "handeye.yaml"
    code, stdout, err = _calib(["handeye", "--poses", poses, "--images", IMAGES, "--intrinsics", sample_camera_file,
                                "--out", out, *extra], capsys)
    line = _fail_line(code, stdout, err, f"{poses}: the poses fit {reading}", "not as given",
                      "--force writes the result anyway")
    print(f"{case}: {line}")
    assert not out.exists() and not (tmp_path / "handeye_report.png").exists()


@pytest.mark.parametrize("which", ["another camera (OpenCV's left camera)", "fx and fy 3 % long"])
def test_intrinsics_of_another_camera_are_named(which, long_focal_camera, tmp_path, capsys):
    camera = _left_intrinsics() if which.startswith("another") else long_focal_camera
    out = tmp_path / "handeye.yaml"
    code, stdout, err = _calib(["handeye", "--poses", SAMPLE_POSES, "--images", IMAGES, "--intrinsics", camera,
                                "--out", out], capsys)
    line = _fail_line(code, stdout, err, f"{camera}: the intrinsics do not fit these images", "focal length")
    print(f"{which}: {line}")
    assert not out.exists()


def test_the_correct_sample_input_passes_with_its_accuracy_and_the_check_is_cheap(sample_camera_file, handeye_truth,
                                                                                  tmp_path, capsys):
    out = tmp_path / "handeye.yaml"
    start = time.perf_counter()
    code, stdout, err = _calib(["handeye", "--poses", SAMPLE_POSES, "--images", IMAGES, "--intrinsics",
                                sample_camera_file, "--out", out, "--no-report"], capsys)
    total = time.perf_counter() - start
    assert code == 0, err
    data = yaml.safe_load(out.read_text())
    dt, dr = transform_distance(np.array(data["T_ee_cam"]), np.array(handeye_truth["T_ee_cam"]))
    assert dt < 1e-3 and np.degrees(dr) < 0.1
    checks = {c["check"]: c for c in data["input_checks"]}
    assert checks["intrinsics"]["passed"] and checks["pose conventions"]["passed"]
    assert len(checks["pose conventions"]["others"]) == 3  # quaternions, transposed blocks, the other set-up
    assert "pose conventions: as given" in stdout and "intrinsics: board reprojection median" in stdout
    check_seconds = sum(c["seconds"] for c in data["input_checks"])
    print(f"sample cell: {dt * 1000:.3f} mm / {np.degrees(dr):.4f} deg from the truth; input checks "
          f"{check_seconds:.2f} s of a {total:.1f} s calib handeye run (--no-report)")
    assert check_seconds < 0.25 * total


def test_force_writes_a_result_that_fails_the_check_with_a_warning(sample_robot, sample_camera_file, tmp_path,
                                                                   capsys):
    poses = _write(tmp_path / "poses.yaml", sample_robot, "matrix", ROBOT_KEYS, "inverted")
    out = tmp_path / "handeye.yaml"
    code, stdout, err = _calib(["handeye", "--poses", poses, "--images", IMAGES, "--intrinsics", sample_camera_file,
                                "--out", out, "--no-leave-one-out", "--no-report", "--force"], capsys)
    assert code == 0, err
    warning = next(line for line in stdout.splitlines() if line.startswith("warning: ") and "T_ee_base" in line)
    assert warning.endswith("(written anyway: --force)")
    data = yaml.safe_load(out.read_text())
    assert any("as T_ee_base" in w for w in data["warnings"])
    assert not {c["check"]: c for c in data["input_checks"]}["pose conventions"]["passed"]


# ---- pose pairs without images: the real data sets and an eye-to-hand cell built from the sample poses ----


def _regression_24871():
    data = yaml.safe_load((shared_data("opencv_handeye_regression_24871") / "pairs.yaml").read_text())
    views = data["views"]
    return ([np.array(v["T_base_gripper"]) for v in views], [np.array(v["T_cam_target"]) for v in views],
            np.array(data["T_gripper_cam_true"]))


@pytest.fixture(scope="module")
def real_pairs():
    """{data set: ({name: T_base_ee}, {name: T_cam_board})} of camodocal's and ETH's recorded pairs."""
    sets = {}
    for label, (robot, cams) in (("camodocal", _camodocal_pairs()), ("eth", _eth_pairs()[:2])):
        names = [f"pair_{i:02d}" for i in range(len(robot))]
        sets[label] = (dict(zip(names, robot)), dict(zip(names, cams)))
    return sets


POSE_CASES = {  # name: (robot form, robot mistake, camera form, camera mistake, --setup, a reading the line names)
    "robot rotation blocks transposed": ("matrix", "transposed", "matrix", None, "eye-in-hand",
                                         "poses fit with their rotation matrices transposed"),
    "robot quaternions w first": ("quaternion", "wxyz", "matrix", None, "eye-in-hand",
                                  "poses fit as quaternions in w, x, y, z order"),
    "T_ee_base for T_base_ee": ("matrix", "inverted", "matrix", None, "eye-in-hand", "as T_ee_base"),
    "eye-to-hand on eye-in-hand data": ("matrix", None, "matrix", None, "eye-to-hand", "with --setup eye-in-hand"),
    "camera rotation blocks transposed": ("matrix", None, "matrix", "transposed", "eye-in-hand",
                                          "camera poses fit with their rotation matrices transposed"),
    "camera quaternions w first": ("matrix", None, "quaternion", "wxyz", "eye-in-hand",
                                   "camera poses fit as quaternions in w, x, y, z order"),
    "camera rvec in degrees": ("matrix", None, "rotvec", "degrees", "eye-in-hand",
                               "camera poses fit as rotation vectors in degrees"),
    "T_board_cam for T_cam_board": ("matrix", None, "matrix", "inverted", "eye-in-hand", "as T_board_cam"),
}


def _pose_only(tmp_path, capsys, robot, cams, case, *extra):
    """Write the pose files of `case` (a POSE_CASES tuple) into a fresh folder and run calib handeye on them;
    (exit code, stdout, stderr, the output path)."""
    robot_form, robot_wrong, camera_form, camera_wrong, setup, _ = case
    folder = tmp_path / f"run_{len(list(tmp_path.iterdir()))}"
    folder.mkdir()
    poses = _write(folder / "poses.yaml", robot, robot_form, ROBOT_KEYS, robot_wrong)
    camera_poses = _write(folder / "camera_poses.yaml", cams, camera_form, CAMERA_KEYS, camera_wrong)
    out = folder / "handeye.yaml"
    code, stdout, err = _calib(["handeye", "--poses", poses, "--camera-poses", camera_poses, "--setup", setup,
                                "--out", out, "--no-leave-one-out", "--no-report", *extra], capsys)
    return code, stdout, err, out


@pytest.mark.parametrize("data_set", ["camodocal", "eth"])
@pytest.mark.parametrize("case", POSE_CASES)
def test_a_wrong_pose_convention_on_real_pairs_is_named(data_set, case, real_pairs, tmp_path, capsys):
    robot, cams = real_pairs[data_set]
    code, stdout, err, out = _pose_only(tmp_path, capsys, robot, cams, POSE_CASES[case])
    line = _fail_line(code, stdout, err, POSE_CASES[case][-1], "not as given")
    print(f"{data_set}, {case}: {line}")
    assert not out.exists()


@pytest.mark.parametrize("data_set", ["camodocal", "eth"])
def test_the_correct_real_pairs_still_pass(data_set, real_pairs, tmp_path, capsys):
    robot, cams = real_pairs[data_set]
    code, stdout, err, out = _pose_only(tmp_path, capsys, robot, cams, ("matrix", None, "matrix", None,
                                                                       "eye-in-hand", ""))
    assert code == 0, err
    data = yaml.safe_load(out.read_text())
    assert {c["check"]: c for c in data["input_checks"]}["pose conventions"]["passed"]
    if data_set == "camodocal":  # its usual result: the one bad pair excluded
        assert "pair_36" in [e["image"] for e in data["excluded_views"]]
    print(f"{data_set}: {next(line for line in stdout.splitlines() if line.startswith('pose conventions'))}")


def test_opencv_regression_pairs_stay_exact_and_their_wrong_readings_are_named(tmp_path, capsys):
    robot, cams, truth = _regression_24871()
    names = [f"pair_{i:02d}" for i in range(len(robot))]
    robot, cams = dict(zip(names, robot)), dict(zip(names, cams))
    code, stdout, err, out = _pose_only(tmp_path, capsys, robot, cams, ("matrix", None, "matrix", None,
                                                                       "eye-in-hand", ""))
    assert code == 0, err
    assert np.abs(np.array(yaml.safe_load(out.read_text())["T_ee_cam"]) - truth).max() < 1e-9
    for case in ("robot rotation blocks transposed", "robot quaternions w first", "eye-to-hand on eye-in-hand data"):
        code, stdout, err, out = _pose_only(tmp_path, capsys, robot, cams, POSE_CASES[case])
        _fail_line(code, stdout, err, POSE_CASES[case][-1])
        assert not out.exists()


@pytest.fixture(scope="module")
def eye_to_hand_cell(sample_robot):
    """Board poses of an eye-to-hand cell driven through the sample cell's flange poses: a fixed camera 1.2 m from
    the base, the board 8 cm from the flange, board poses with 0.2 mm / 0.06 deg noise. ({name: T_base_ee},
    {name: T_cam_board}, T_base_cam)."""
    rng = np.random.default_rng(5)
    T_base_cam = from_ur_pose([0.9, 0.3, 0.8, 2.2, -0.4, 0.3])
    T_ee_board = from_ur_pose([0.01, -0.03, 0.08, 0.1, 0.0, 0.3])
    cams = {name: invert(T_base_cam) @ T @ T_ee_board @ from_ur_pose(
        np.concatenate([rng.normal(0, 2e-4, 3), rng.normal(0, 1e-3, 3)])) for name, T in sample_robot.items()}
    return sample_robot, cams, T_base_cam


def test_eye_to_hand_data_pass_as_eye_to_hand_and_fail_as_eye_in_hand(eye_to_hand_cell, tmp_path, capsys):
    robot, cams, T_base_cam = eye_to_hand_cell
    code, stdout, err, out = _pose_only(tmp_path, capsys, robot, cams, ("matrix", None, "matrix", None,
                                                                       "eye-to-hand", ""))
    assert code == 0, err
    dt, dr = transform_distance(np.array(yaml.safe_load(out.read_text())["T_base_cam"]), T_base_cam)
    assert dt < 1e-3 and np.degrees(dr) < 0.1
    code, stdout, err, out = _pose_only(tmp_path, capsys, robot, cams, ("matrix", None, "matrix", None,
                                                                       "eye-in-hand", ""))
    print(_fail_line(code, stdout, err, "with --setup eye-to-hand", "not as given"))
    assert not out.exists()


def test_the_intrinsics_check_on_opencvs_real_images(sample_camera_file):
    """OpenCV's left camera images: its own intrinsics fit them; the sample D435 camera's (the same image size) do
    not, by focal length and by reprojection."""
    folder = shared_data("opencv_samples_left_right")
    board = resolve_board(None, "9x6", 0.025)
    verdicts = {}
    for label, path in (("left", folder / "left_intrinsics.yml"), ("sample", sample_camera_file)):
        camera = read_camera_file(path)
        _, views, _ = board_views_for_camera(str(folder / "left*.jpg"), board, camera, "classic", path)
        verdicts[label] = check_intrinsics(views, camera, [estimate_board_pose(v, camera).rms_px for v in views],
                                           path)
        print(f"{label}: {verdicts[label].summary()}; {verdicts[label].message or 'passed'}")
    assert verdicts["left"].passed, verdicts["left"].failures
    assert not verdicts["sample"].passed
    assert "focal length" in verdicts["sample"].message and "reprojects with a median" in verdicts["sample"].message


# ---- calib validate on the calibration's own training views ----


def test_validate_refuses_the_training_views_unless_allowed(cell_copy, capsys):
    """The calibrated cell was solved from the sample hand-eye images: validating on them is refused (exit 1, no
    record); with --allow-training-views it goes on with a warning and records which views they were."""
    camera, handeye = cell_copy
    record = handeye.with_name("verification.yaml")
    argv = ["validate", "--intrinsics", camera, "--handeye", handeye, "--poses", SAMPLE_POSES, "--images", IMAGES]
    code, stdout, err = _calib(argv, capsys)
    line = _fail_line(code, stdout, err, "18 of 18 views", f"images the calibration {handeye} was solved from",
                      "--allow-training-views")
    print(line)
    assert not record.exists()
    code, stdout, err = _calib([*argv, "--allow-training-views"], capsys)
    assert code == 0, stdout + err
    assert any(line.startswith("warning: 18 of 18 views") for line in stdout.splitlines())
    assert "validate PASS" in stdout
    assert len(yaml.safe_load(record.read_text())["training_views"]) == 18
    fresh = SAMPLE_BOARDS / "validation" / "ok"
    code, stdout, err = _calib(["validate", "--intrinsics", camera, "--handeye", handeye, "--poses",
                                fresh / "poses.yaml", "--images", fresh / "images"], capsys)
    assert code == 0 and "warning" not in stdout and yaml.safe_load(record.read_text())["training_views"] == []
