"""Errors name the cause the data show, not the first check that happened to fail, and a few newcomer papercuts.

Each wrong-cause case runs the command in this process and asserts the exit code, exactly one line on stderr and the
fragment of the right cause: identical robot poses, roll-pitch-yaw or degrees where a rotation vector belongs, an
entry without `image`, rack errors without a Python dump, a folder where a file belongs, an absurd translation, a
CSV with a byte order mark, the MiB limit, and argument errors of `grasp pick`, `calib drift` and `grasp plan` that
come before anything is connected. Then: the Kalibr export's measured error, the pick and complete defaults, the
camera report's values and the README's examples run from another folder.
"""

from __future__ import annotations

import csv
import os
import re
import shlex
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

import cli
from calib.files import dump_yaml
from calib.handeye.pose_file import read_robot_poses
from conftest import SAMPLE_BOARDS, assert_one_error_line
from test_bad_input_names import run

REPO = Path(__file__).resolve().parent.parent
HANDEYE = SAMPLE_BOARDS / "handeye"
POSES = HANDEYE / "poses.yaml"
NOWHERE = "127.0.0.250"  # our loopback range; nothing listens there, and nothing must try to


@pytest.fixture(scope="module")
def robot_poses():
    """The sample cell's flange poses: {image name: T_base_ee}."""
    return read_robot_poses(POSES)


@pytest.fixture(scope="module")
def sample_camera(tmp_path_factory):
    """camera.yaml calibrated from data/sample_boards/intrinsics (k3 fitted, as the demo's)."""
    camera = tmp_path_factory.mktemp("camera") / "camera.yaml"
    assert cli.main(["intrinsics", "--images", str(SAMPLE_BOARDS / "intrinsics"), "--out", str(camera),
                     "--no-report"]) == 0
    return camera


def write_tcp_poses(path, poses: dict, rotation=lambda T: Rotation.from_matrix(T[:3, :3]).as_rotvec(),
                    translation=lambda T: T[:3, 3]):
    """A poses.yaml of tcp_pose entries, the rotation and translation of each written by the given functions."""
    entries = [{"image": name, "tcp_pose": [float(v) for v in (*translation(T), *rotation(T))]}
               for name, T in poses.items()]
    path.write_text(dump_yaml({"poses": entries}))
    return path


def handeye(poses, camera, tmp_path, capsys):
    """`calib handeye --poses POSES` with the sample's images and a camera file; (code, stdout, stderr)."""
    return run("calib", ["handeye", "--poses", poses, "--images", HANDEYE / "images", "--intrinsics", camera,
                         "--out", tmp_path / "out" / "handeye.yaml"], capsys)


# ---- pose files ----

def test_identical_poses_say_the_robot_did_not_move(robot_poses, sample_camera, tmp_path, capsys):
    first = next(iter(robot_poses.values()))
    poses = write_tcp_poses(tmp_path / "same.yaml", {name: first for name in robot_poses})
    code, _, err = handeye(poses, sample_camera, tmp_path, capsys)
    line = assert_one_error_line(code, err, "same.yaml", "robot poses are identical for 18 of the 18 views",
                          "did not move between views")
    assert "usable view" not in line


def test_roll_pitch_yaw_in_a_rotation_vector_is_named(robot_poses, sample_camera, tmp_path, capsys):
    rpy = write_tcp_poses(tmp_path / "rpy.yaml", robot_poses,
                          rotation=lambda T: Rotation.from_matrix(T[:3, :3]).as_euler("xyz"))
    code, _, err = handeye(rpy, sample_camera, tmp_path, capsys)
    line = assert_one_error_line(code, err, "rpy.yaml", "more than pi", "roll, pitch, yaw")
    assert "usable view" not in line
    degrees = write_tcp_poses(tmp_path / "deg.yaml", robot_poses,
                              rotation=lambda T: Rotation.from_matrix(T[:3, :3]).as_euler("xyz", degrees=True))
    code, _, err = handeye(degrees, sample_camera, tmp_path, capsys)
    assert_one_error_line(code, err, "deg.yaml", "looks like degrees: give radians")


@pytest.mark.parametrize("text, fragments", [
    ("poses:\n  - tcp_pose: [0.1, 0.2, 0.3, 0, 0, 0]\n", ("poses[0] (entry 1) lacks the key 'image'",)),
    ("poses:\n  - image: a.png\n    tcp_pose: [0.1, 0.2, 0.3, 0, 0, 0]\n  - tcp_pose: [0.1, 0.2, 0.3, 0, 0, 0]\n",
     ("poses[1] (entry 2) lacks the key 'image'",)),
    ("poses:\n  tcp_pose: [0.1, 0.2, 0.3, 0, 0, 0]\n", ("'poses' holds one mapping (tcp_pose), not a list",
                                                        "lacks the key 'image'")),
])
def test_a_pose_without_image_names_the_entry_and_the_key(text, fragments, tmp_path, capsys):
    poses = tmp_path / "poses.yaml"
    poses.write_text(text)
    code, _, err = run("calib", ["handeye", "--poses", poses, "--camera-poses", POSES, "--out",
                                 tmp_path / "h.yaml"], capsys)
    line = assert_one_error_line(code, err, "poses.yaml", *fragments)
    assert "non-empty list" not in line


def test_an_absurd_translation_is_not_called_millimetres(robot_poses, sample_camera, tmp_path, capsys):
    poses = write_tcp_poses(tmp_path / "huge.yaml", robot_poses, translation=lambda T: [1e300, 0.0, 0.0])
    code, _, err = handeye(poses, sample_camera, tmp_path, capsys)
    line = assert_one_error_line(code, err, "huge.yaml", "is absurd", "1e+300")
    assert "looks like millimetres" not in line
    mm = write_tcp_poses(tmp_path / "mm.yaml", robot_poses, translation=lambda T: T[:3, 3] * 1000)
    code, _, err = handeye(mm, sample_camera, tmp_path, capsys)
    assert_one_error_line(code, err, "mm.yaml", "looks like millimetres")  # a millimetre pose is still named as such


def _csv(path, poses: dict, bom: bool):
    rows = [["image", "x", "y", "z", "rx", "ry", "rz"]]
    rows += [[name, *T[:3, 3], *Rotation.from_matrix(T[:3, :3]).as_rotvec()] for name, T in poses.items()]
    with open(path, "w", newline="", encoding="utf-8-sig" if bom else "utf-8") as stream:
        csv.writer(stream).writerows(rows)
    return path


def test_a_csv_with_a_byte_order_mark_is_read(robot_poses, sample_camera, tmp_path, capsys):
    bom = _csv(tmp_path / "excel.csv", robot_poses, bom=True)
    assert bom.read_bytes().startswith(b"\xef\xbb\xbfimage,")
    plain = read_robot_poses(_csv(tmp_path / "plain.csv", robot_poses, bom=False))
    read = read_robot_poses(bom)
    assert list(read) == list(plain)
    for name in plain:
        np.testing.assert_allclose(read[name], plain[name], atol=1e-12)
    # through the command: the header is accepted, so the next check (here: a robot that never moved) speaks
    first = next(iter(robot_poses.values()))
    same = _csv(tmp_path / "same.csv", {name: first for name in robot_poses}, bom=True)
    code, _, err = handeye(same, sample_camera, tmp_path, capsys)
    line = assert_one_error_line(code, err, "same.csv", "robot poses are identical")
    assert "header" not in line


def test_a_folder_where_a_file_belongs_is_a_directory(tmp_path, capsys):
    code, _, err = run("calib", ["handeye", "--poses", HANDEYE, "--camera-poses", POSES, "--out",
                                 tmp_path / "h.yaml"], capsys)
    line = assert_one_error_line(code, err, str(HANDEYE), "pose file is a directory, not a file")
    assert "not found" not in line
    code, _, err = run("calib", ["export", "--intrinsics", tmp_path, "--format", "opencv"], capsys)
    assert_one_error_line(code, err, "camera file is a directory")


def test_the_size_limit_is_32_mib_in_the_message_and_the_docs(tmp_path, capsys):
    big = tmp_path / "big.yaml"
    with open(big, "wb") as stream:
        stream.truncate(40 * 2**20)
    code, _, err = run("calib", ["handeye", "--poses", big, "--camera-poses", POSES, "--out", tmp_path / "h.yaml"],
                       capsys)
    assert_one_error_line(code, err, "40.0 MiB, above the 32 MiB limit")
    for doc in ("docs/bad-input.md", "README.md"):
        text = (REPO / doc).read_text()
        assert "32 MiB" in text and "32 MB" not in text and "34 MB" not in text, doc


# ---- layouts and argument errors before anything is connected ----

RACK = {"size_m": [0.25, 0.13, 0.05], "depth_m": 0.04, "rows": 5, "cols": 10, "pitch_m": 0.022,
        "T_base_rack": [[1, 0, 0, 0.4], [0, 1, 0, 0.1], [0, 0, 1, 0.05], [0, 0, 0, 1]]}


def pick(tmp_path, capsys, *extra):
    """`grasp pick` against an address where nothing listens (and the calibration files do not exist)."""
    return run("grasp", ["pick", "--robot", NOWHERE, "--gripper", NOWHERE, "--camera", f"sim:{NOWHERE}",
                         "--intrinsics", tmp_path / "camera.yaml", "--handeye", tmp_path / "handeye.yaml",
                         "--timeout", "1", "--log", tmp_path / "out" / "picks.jsonl", "--png-dir", tmp_path / "out",
                         *extra], capsys)


def layout(tmp_path, source) -> Path:
    path = tmp_path / "layout.yaml"
    path.write_text(dump_yaml({"racks": {"source": source, "destination": {**RACK, "rows": 2, "cols": 5}}}))
    return path


@pytest.mark.parametrize("source, fragments", [
    ({k: v for k, v in RACK.items() if k != "size_m"}, ("rack 'source' lacks size_m", "[x, y, z]")),
    ({**RACK, "T_base_rack": [[1, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]},
     ("rack 'source': T_base_rack must be a 4x4 matrix",)),
    ({**RACK, "size_m": "big"}, ("rack 'source': size_m must be [x, y, z]",)),
    ("rack", ("rack 'source' must be a mapping", "got str")),
])
def test_rack_errors_are_one_clean_line(source, fragments, tmp_path, capsys):
    code, _, err = pick(tmp_path, capsys, "--layout", layout(tmp_path, source))
    line = assert_one_error_line(code, err, "layout.yaml", *fragments)
    assert not re.search(r"KeyError|ValueError|TypeError|inhomogeneous|\(\w+Error", line), line


@pytest.mark.parametrize("extra, fragments", [
    (("--layout", "missing.yaml"), ("missing.yaml", "layout file not found")),
    (("--place", "-1,0"), ("--place", "count from 0")),
    (("--place=-1,0",), ("--place", "count from 0")),
    (("--layout", "@ok", "--place", "3,0"), ("slot 3,0 is outside the 2 x 5 destination rack",)),
])
def test_pick_argument_errors_come_before_connecting(extra, fragments, tmp_path, capsys):
    extra = [str(layout(tmp_path, RACK)) if arg == "@ok" else arg for arg in extra]
    code, stdout, err = pick(tmp_path, capsys, *extra)
    assert_one_error_line(code, err, *fragments)  # exit 2: not the gate's or the cell's exit 1
    assert "not reachable" not in stdout + err and not stdout


def test_drift_with_an_unknown_camera_is_an_argument_error(sample_camera, tmp_path, capsys):
    code, stdout, err = run("calib", ["drift", "--intrinsics", sample_camera, "--handeye", tmp_path / "h.yaml",
                                      "--live", "--robot-host", NOWHERE, "--check-poses", POSES, "--camera",
                                      "webcam:0", "--timeout", "1"], capsys)
    assert_one_error_line(code, err, "webcam:0")
    assert "capturing" not in stdout


@pytest.mark.parametrize("option, value, hint", [
    ("--from-q", "-90,-90,90,-90,-90,0", "looks like degrees"),
    ("--to-pose", "450,250,230,3.1416,0,0", "looks like millimetres"),
    ("--to-pose", "0.45,0.25,0.23,180,0,0", "looks like degrees"),
])
def test_plan_in_degrees_or_millimetres_is_an_argument_error(option, value, hint, capsys):
    argv = {"--from-q": "-1.57,-1.57,1.57,-1.57,-1.57,0", "--to-pose": "0.45,0.25,0.23,3.1416,0,0"}
    argv[option] = value
    code, stdout, err = run("grasp", ["plan", *(f"{k}={v}" for k, v in argv.items())], capsys)
    assert_one_error_line(code, err, option, hint)
    assert not stdout


# ---- papercuts ----

def _kalibr_shift_px(camera_path, kalibr_path) -> float:
    """The largest pixel shift over the image between the camera file's model and the Kalibr file's radtan."""
    from calib.camera_file import read_camera_file

    camera, radtan = read_camera_file(camera_path), read_camera_file(kalibr_path)
    K, dist = np.asarray(camera.camera_matrix), np.asarray(camera.dist_coeffs, dtype=np.float64)
    width, height = camera.image_size_px
    u, v = np.meshgrid(np.linspace(0, width - 1, 81), np.linspace(0, height - 1, 61))
    pixels = np.column_stack([u.ravel(), v.ravel()])
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)
    rays = cv2.undistortPoints(pixels.reshape(-1, 1, 2), K, dist, criteria=criteria).reshape(-1, 2)
    rays = np.column_stack([rays, np.ones(len(rays))])
    projected, _ = cv2.projectPoints(rays, np.zeros(3), np.zeros(3), np.asarray(radtan.camera_matrix),
                                     np.asarray(radtan.dist_coeffs, dtype=np.float64))
    return float(np.linalg.norm(projected.reshape(-1, 2) - pixels, axis=1).max())


def test_kalibr_export_states_the_error_of_dropping_k3(sample_camera, tmp_path, capsys):
    out = tmp_path / "kalibr.yaml"
    code, _, err = run("calib", ["export", "--intrinsics", sample_camera, "--format", "kalibr", "--out", out], capsys)
    line = assert_one_error_line(code, err, "radtan", "dropping k3", "above 0.1 px", "--force", "--fix-k3")
    refused_px = float(re.search(r"up to ([0-9.]+) px", line).group(1))
    assert not out.exists()
    code, stdout, err = run("calib", ["export", "--intrinsics", sample_camera, "--format", "kalibr", "--out", out,
                                      "--force"], capsys)
    assert code == 0, err
    stated_px = float(re.search(r"up to ([0-9.]+) px", stdout).group(1))
    assert stated_px == refused_px > 0.1
    assert out.read_text().startswith("# radtan: dropping k3")
    cam0 = yaml.safe_load(out.read_text())["cam0"]
    assert cam0["distortion_model"] == "radtan" and len(cam0["distortion_coeffs"]) == 4
    # the stated shift is what the file does: measured independently on a finer grid, it is no larger than stated
    # (to rounding) and far below the 3 px of dropping k3 alone
    measured = _kalibr_shift_px(sample_camera, out)
    assert measured == pytest.approx(stated_px, abs=2e-3)
    assert measured < 1.0


def test_pick_and_complete_default_to_the_same_cues():
    from grasp.depth.learned_cues import default_model_available
    from grasp.pick.perception import completion_method

    parser = cli.build_grasp_parser()
    common = ["--intrinsics", "c.yaml"]
    pick_args = parser.parse_args(["pick", "--robot", "h", "--gripper", "h", "--camera", "sim:h", "--handeye",
                                   "h.yaml", *common])
    complete_args = parser.parse_args(["complete", "--rgb", "a.png", "--depth", "a.exr", "--out", "o.exr", *common])
    assert pick_args.method == complete_args.cues == "auto"
    assert completion_method(pick_args.method).name == ("learned" if default_model_available() else "geometric")


def test_the_camera_report_writes_the_fitted_values():
    from calib.boards import resolve_board
    from calib.intrinsics.pipeline import calibrate_from_images
    from calib.intrinsics.report import camera_lines

    run_ = calibrate_from_images(SAMPLE_BOARDS / "intrinsics", resolve_board(None, None, None))
    result = run_.result
    text = "\n".join(camera_lines(result))
    K = result.camera_matrix
    for name, value in (("fx", K[0, 0]), ("fy", K[1, 1]), ("cx", K[0, 2]), ("cy", K[1, 2])):
        assert f"{name} {value:.2f} +-{result.std_devs[name]:.2f}" in text
    for name, value in zip(("k1", "k2", "p1", "p2", "k3"), result.dist_coeffs):
        assert f"{name} {value:.5f}" in text
    assert f"distortion ({result.options.ros_model})" in text


def _readme_commands(prefix: str) -> list[str]:
    """The README's example command lines that start with `$ PREFIX`, continuation lines joined."""
    text = (REPO / "README.md").read_text().replace("\\\n", " ")
    return [line[2:] for line in text.splitlines() if line.startswith(f"$ {prefix}")]


def test_readme_examples_run_from_another_folder(tmp_path, monkeypatch, capsys):
    cwd, out = tmp_path / "elsewhere", tmp_path / "examples"
    cwd.mkdir()
    out.mkdir()
    monkeypatch.chdir(cwd)
    monkeypatch.setenv("REPO", str(REPO))
    monkeypatch.setenv("OUT", str(out))
    intrinsics = [c for c in _readme_commands("calib intrinsics") if "data/sample_boards/intrinsics" in c]
    kalibr = [c for c in _readme_commands("calib export") if "kalibr" in c]
    assert len(intrinsics) == 1 and len(kalibr) == 2
    codes = []
    for command in (*intrinsics, *kalibr):
        argv = [os.path.expandvars(arg) for arg in shlex.split(command)]
        codes.append(run(argv[0], argv[1:], capsys)[0])
    assert codes == [0, 2, 0]  # the plain kalibr export is refused (k3), the forced one written
    assert not list(cwd.iterdir())  # nothing written where the commands ran
    assert sorted(p.name for p in out.iterdir()) == ["kalibr.yaml", "sample_camera.yaml"]
