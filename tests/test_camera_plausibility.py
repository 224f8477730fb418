"""Camera models no lens has are refused by every command that reads a camera file, with the file and the field.

Each bad model is a variant of a real camera.yaml (calibrated from the embedded intrinsics sample boards, as `calib
demo` makes it) with one field changed; `calib handeye`, `calib export` and `grasp complete` each exit 2 with one
line on stderr. The unchanged file, and real models near the limits, pass.
"""

from __future__ import annotations

import shutil

import cv2
import numpy as np
import pytest
import yaml

import cli
from calib.camera_file import read_camera_file
from calib.camera_plausibility import check_camera_model
from calib.errors import InputError
from calib.files import dump_yaml
from conftest import REPO, SAMPLE_BOARDS, assert_one_error_line, shared_data
from grasp.depth.camera import read_intrinsics
from grasp.depth.images import read_depth, write_exr

HANDEYE = SAMPLE_BOARDS / "handeye"
SCENES = REPO / "data" / "tube_scenes"
FRAME = "000000000"

# (name, change to the ROS camera_info mapping, the field the error line names)
VARIANTS = [
    ("fx_huge", lambda m: m["camera_matrix"]["data"].__setitem__(0, 1e12), "fx"),
    ("fx_tiny", lambda m: m["camera_matrix"]["data"].__setitem__(0, 1e-3), "fx"),
    ("fy_negative", lambda m: m["camera_matrix"]["data"].__setitem__(4, -600.0), "fy"),
    ("k1_huge", lambda m: m["distortion_coefficients"]["data"].__setitem__(0, 1e6), "k1"),
    ("k1_folding", lambda m: m["distortion_coefficients"]["data"].__setitem__(0, -3.0), "k1"),
    ("cx_beyond", lambda m: m["camera_matrix"]["data"].__setitem__(2, 5000.0), "cx"),
    ("cx_negative", lambda m: m["camera_matrix"]["data"].__setitem__(2, -300.0), "cx"),
    ("skew", lambda m: m["camera_matrix"]["data"].__setitem__(1, 50.0), "skew"),
    ("p1", lambda m: m["distortion_coefficients"]["data"].__setitem__(2, 0.5), "p1"),
    ("size_huge", lambda m: m.update(image_width=100000, image_height=100000), "image size"),
]


def _variant(source, folder, name, change):
    mapping = yaml.safe_load(source.read_text())
    change(mapping)
    path = folder / f"camera_{name}.yaml"
    path.write_text(dump_yaml(mapping))
    return path


@pytest.fixture(scope="module")
def variants(calibrated_cell, tmp_path_factory):
    """{name: path} of the bad variants of the calibrated camera.yaml, plus "good": an unchanged copy."""
    folder = tmp_path_factory.mktemp("camera variants")
    camera, _ = calibrated_cell
    paths = {name: _variant(camera, folder, name, change) for name, change, _ in VARIANTS}
    paths["good"] = folder / "camera_good.yaml"
    shutil.copy(camera, paths["good"])
    return paths


@pytest.fixture(scope="module")
def frame_640(tmp_path_factory):
    """A real tube scene's RGB and raw depth scaled to the calibrated camera's 640x480 px: (rgb, depth)."""
    folder = tmp_path_factory.mktemp("frame640")
    rgb = cv2.imread(str(SCENES / f"{FRAME}-transparent-rgb-img.jpg"))
    depth = read_depth(SCENES / f"{FRAME}-transparent-depth-img.exr")
    cv2.imwrite(str(folder / "rgb.png"), cv2.resize(rgb, (640, 480), interpolation=cv2.INTER_NEAREST))
    write_exr(folder / "depth.exr", cv2.resize(depth, (640, 480), interpolation=cv2.INTER_NEAREST), half=False)
    return folder / "rgb.png", folder / "depth.exr"


def _run(entry, argv, capsys):
    try:
        code = entry([str(a) for a in argv])
    except SystemExit as exit_:
        code = exit_.code
    return code, capsys.readouterr()


def _assert_refused(code, captured, *fragments) -> str:
    """assert_one_error_line on what capsys captured."""
    return assert_one_error_line(code, captured.err, *fragments, stdout=captured.out)


@pytest.mark.parametrize("name, field", [(name, field) for name, _, field in VARIANTS])
def test_calib_handeye_refuses_the_model(variants, name, field, tmp_path, capsys):
    out = tmp_path / "handeye.yaml"
    code, captured = _run(cli.main, ["handeye", "--poses", HANDEYE / "poses.yaml", "--images", HANDEYE / "images",
                                     "--intrinsics", variants[name], "--out", out, "--no-leave-one-out"], capsys)
    _assert_refused(code, captured, str(variants[name]), field)
    assert not out.exists()


@pytest.mark.parametrize("name, field", [(name, field) for name, _, field in VARIANTS])
def test_calib_export_refuses_the_model(variants, name, field, tmp_path, capsys):
    out = tmp_path / "camera.yml"
    code, captured = _run(cli.main, ["export", "--intrinsics", variants[name], "--format", "opencv", "--out", out],
                          capsys)
    _assert_refused(code, captured, str(variants[name]), field)
    assert not out.exists() and not captured.out


@pytest.mark.parametrize("name, field", [(name, field) for name, _, field in VARIANTS])
def test_grasp_complete_refuses_the_model(variants, frame_640, name, field, tmp_path, capsys):
    rgb, depth = frame_640
    out = tmp_path / "completed.npy"
    code, captured = _run(cli.grasp_main, ["complete", "--rgb", rgb, "--depth", depth, "--intrinsics",
                                           variants[name], "--out", out], capsys)
    _assert_refused(code, captured, str(variants[name]), field)
    assert not out.exists()


def test_the_real_camera_passes_every_command(variants, frame_640, tmp_path, capsys):
    code, captured = _run(cli.main, ["export", "--intrinsics", variants["good"], "--format", "opencv"], capsys)
    assert code == 0 and "camera_matrix" in captured.out, captured.err
    rgb, depth = frame_640
    out = tmp_path / "completed.npy"
    code, captured = _run(cli.grasp_main, ["complete", "--rgb", rgb, "--depth", depth, "--intrinsics",
                                           variants["good"], "--out", out, "--cues", "geometric"], capsys)
    assert code == 0 and out.is_file(), captured.err
    out = tmp_path / "handeye.yaml"
    code, captured = _run(cli.main, ["handeye", "--poses", HANDEYE / "poses.yaml", "--images", HANDEYE / "images",
                                     "--intrinsics", variants["good"], "--out", out, "--no-leave-one-out"], capsys)
    assert code == 0 and out.is_file(), captured.err


def test_cleargrasp_intrinsics_go_through_the_same_check(tmp_path):
    """grasp's ClearGrasp-style intrinsics (fx, fy, cx, cy, xres, yres) are checked by the same function."""
    real = read_intrinsics(SCENES / "camera_intrinsics.yaml")
    path = tmp_path / "camera_intrinsics.yaml"
    path.write_text(f"fx: {real.fx * 1e6}\nfy: {real.fy}\ncx: {real.cx}\ncy: {real.cy}\nxres: 320\nyres: 240\n")
    with pytest.raises(InputError, match="camera_intrinsics.yaml: implausible camera model: fx"):
        read_intrinsics(path)
    d435 = read_intrinsics(shared_data("cleargrasp_real_val_d435") / "camera_intrinsics.yaml")
    assert (d435.width_px, d435.height_px) == (1280, 720)


def test_models_near_the_limits_pass(calibrated_cell):
    """Real lenses at the edges of the bounds: a wide 150-degree (horizontal) lens with strong barrel distortion, a
    narrow telephoto, a principal point near a corner, a little skew."""
    camera = read_camera_file(calibrated_cell[0])
    K, dist, size = camera.camera_matrix, camera.dist_coeffs, camera.image_size_px
    check_camera_model(K, dist, size, "real")
    wide = np.array([[0.134 * 640, 0, 320], [0, 0.134 * 640, 240], [0, 0, 1]])
    check_camera_model(wide, [-0.02, 0.0005, 0, 0, 0], size, "wide")  # corner radius ~9: barrel keeps it monotonic
    check_camera_model(np.array([[15000.0, 0, 320], [0, 15000, 240], [0, 0, 1]]), np.zeros(5), size, "telephoto")
    check_camera_model(np.array([[600.0, 5.9, 5], [0, 600, 470], [0, 0, 1]]), dist, size, "corner and skew")
    rational = np.array([-0.3, 0.1, 0.001, -0.001, 0.0, 0.05, 0.02, 0.01])
    check_camera_model(K, rational, size, "rational")


def test_calib_intrinsics_does_not_pass_a_model_every_command_would_refuse():
    """The fit verdict applies the same check, so `calib intrinsics` never writes a camera file that no command
    would read: the sample boards' fit passes, the same fit with k1 = -3 (folding inside the image) fails."""
    from dataclasses import replace

    from calib.boards import DEFAULT_BOARD_FILE, load_board
    from calib.intrinsics.pipeline import calibrate_from_images
    from calib.intrinsics.verdict import fit_verdict

    result = calibrate_from_images(SAMPLE_BOARDS / "intrinsics", load_board(DEFAULT_BOARD_FILE)).result
    assert fit_verdict(result).passed
    folding = replace(result, dist_coeffs=np.array([-3.0, *result.dist_coeffs[1:]]))
    verdict = fit_verdict(folding)
    assert not verdict.passed and any("no lens" in f and "k1 -3" in f for f in verdict.failures), verdict.failures


def test_a_fit_that_folds_only_in_the_corners_is_read(tmp_path, capsys):
    """Five OpenCV sample views never reach the image corners; the plumb_bob fit folds just beyond them (k3 < 0)
    but holds over every row and column through the principal point, so it is written and read back."""
    left = shared_data("opencv_samples_left_right")
    folder = tmp_path / "five"
    folder.mkdir()
    for path in sorted(left.glob("left0[1-5].jpg")):
        shutil.copy(path, folder / path.name)
    out = tmp_path / "camera.yaml"
    code, captured = _run(cli.main, ["intrinsics", "--images", folder, "--pattern", "9x6", "--square", "0.025",
                                     "--distortion", "plumb_bob", "--no-report", "--out", out], capsys)
    assert code == 0, captured.err
    camera = read_camera_file(out)
    k1, k2, _, _, k3 = camera.dist_coeffs
    K = camera.camera_matrix
    r = np.linspace(0.0, 2.0, 4001)
    distorted = r * (1 + k1 * r**2 + k2 * r**4 + k3 * r**6)
    corner = np.hypot(K[0, 2] / K[0, 0], K[1, 2] / K[1, 1])  # the top-left corner, normalised
    assert distorted.max() < corner  # the model cannot reach that corner...
    assert distorted.max() > max(K[0, 2], 639 - K[0, 2]) / K[0, 0]  # ...but covers the farthest edge
