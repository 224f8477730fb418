"""Every bad input to `calib intrinsics` gets one clear line naming the file and the cause, exit 2, no output."""

from __future__ import annotations

import shutil

import cv2
import numpy as np
import pytest

from conftest import assert_clean_input_error, run_cli, shared_data

PATTERN = ("--pattern", "9x6", "--square", "0.025")


@pytest.fixture()
def good_images(tmp_path):
    """A folder with eight of OpenCV's real left images (enough to calibrate)."""
    source = shared_data("opencv_samples_left_right")
    folder = tmp_path / "shots"
    folder.mkdir()
    for path in sorted(source.glob("left*.jpg"))[:8]:
        shutil.copy(path, folder / path.name)
    return folder


def _intrinsics(images, out, *extra):
    return run_cli("intrinsics", "--images", images, "--out", out, *extra)


def test_missing_folder(tmp_path):
    out = tmp_path / "camera.yaml"
    assert_clean_input_error(_intrinsics(tmp_path / "nowhere", out, *PATTERN), "nowhere", "folder not found")
    assert not out.exists()


def test_folder_without_images(tmp_path):
    (tmp_path / "notes.txt").write_text("no pictures here")
    out = tmp_path / "camera.yaml"
    assert_clean_input_error(_intrinsics(tmp_path, out, *PATTERN), str(tmp_path), "no images")
    assert not out.exists()


def test_glob_without_matches(tmp_path):
    assert_clean_input_error(_intrinsics(tmp_path / "*.png", tmp_path / "c.yaml", *PATTERN), "no files match")


def test_other_files_in_the_folder_are_ignored(good_images, tmp_path):
    (good_images / "README.txt").write_text("shots of the board")
    proc = _intrinsics(good_images, tmp_path / "camera.yaml", *PATTERN)
    assert proc.returncode == 0, proc.stderr
    assert "README" not in proc.stdout


def test_corrupt_image(good_images, tmp_path):
    (good_images / "left99.jpg").write_bytes(b"\xff\xd8\xff\xe0 this is not really a jpeg")
    out = tmp_path / "camera.yaml"
    assert_clean_input_error(_intrinsics(good_images, out, *PATTERN), "left99.jpg", "unreadable or corrupt")
    assert not out.exists() and not (tmp_path / "camera_report.png").exists()


def test_wrong_pattern_size_found_in_no_image(good_images, tmp_path):
    out = tmp_path / "camera.yaml"
    line = assert_clean_input_error(
        _intrinsics(good_images, out, "--pattern", "11x8", "--square", "0.025"), str(good_images), "not found in any"
    )
    assert "--pattern" in line
    assert not out.exists()


def test_board_missing_in_some_images_is_named_and_skipped(good_images, tmp_path):
    cv2.imwrite(str(good_images / "blank.png"), np.full((480, 640), 128, np.uint8))
    proc = _intrinsics(good_images, tmp_path / "camera.yaml", *PATTERN)
    assert proc.returncode == 0, proc.stderr
    assert "blank.png: board not found, skipped" in proc.stdout
    assert "board not found: 1" in proc.stdout


def test_mixed_image_sizes(good_images, tmp_path):
    gray = cv2.imread(str(next(good_images.glob("*.jpg"))), cv2.IMREAD_GRAYSCALE)
    cv2.imwrite(str(good_images / "zoomed.png"), cv2.resize(gray, (800, 600)))
    out = tmp_path / "camera.yaml"
    assert_clean_input_error(_intrinsics(good_images, out, *PATTERN), "zoomed.png", "800x600 differs from 640x480")
    assert not out.exists()


def test_too_few_usable_views(good_images, tmp_path):
    for path in sorted(good_images.glob("*.jpg"))[3:]:
        path.unlink()
    out = tmp_path / "camera.yaml"
    assert_clean_input_error(_intrinsics(good_images, out, *PATTERN), "only 3 usable view", "add views")
    assert not out.exists()


@pytest.mark.parametrize(
    "text, cause",
    [
        ("type: checkerboard\ninner_corners: [9]\nsquare_size_m: 0.02\n", "inner_corners"),
        ("type: checkerboard\ninner_corners: [9, 7]\nsquare_size_m: 20\n", "millimetres"),
        ("type: circles\ninner_corners: [9, 7]\nsquare_size_m: 0.02\n", "unsupported board type"),
        ("type: checkerboard\ninner_corners: [9, 7\n", "malformed board file"),
    ],
)
def test_malformed_board_file(good_images, tmp_path, text, cause):
    board = tmp_path / "board.yaml"
    board.write_text(text)
    out = tmp_path / "camera.yaml"
    assert_clean_input_error(_intrinsics(good_images, out, "--board", board), "board.yaml", cause)
    assert not out.exists()


@pytest.mark.parametrize(
    "text, cause",
    [
        ("views: [\n", "malformed detections file"),
        ("views: []\n", "image_size"),
        ("image_size: [640, 480]\nviews: []\n", "non-empty"),
        ("image_size: [640, 480]\nviews:\n  - name: a\n    image_points: [[1, 2]]\n    object_points: [[0, 0, 0]]\n",
         "at least 4"),
        ("image_size: [640, 480]\nviews:\n  - name: a\n    image_points: [[1, 2], [3, 4], [5, 6], [7, x]]\n"
         "    object_points: [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]]\n", "non-numbers"),
    ],
)
def test_malformed_detections_file(tmp_path, text, cause):
    detections = tmp_path / "detections.yaml"
    detections.write_text(text)
    out = tmp_path / "camera.yaml"
    proc = run_cli("intrinsics", "--detections", detections, "--out", out)
    assert_clean_input_error(proc, "detections.yaml", cause)
    assert not out.exists()


def test_bad_pattern_string(good_images, tmp_path):
    assert_clean_input_error(_intrinsics(good_images, tmp_path / "c.yaml", "--pattern", "nine", "--square", "0.02"),
                             "--pattern")
