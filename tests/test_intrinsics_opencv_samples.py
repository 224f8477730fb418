"""Intrinsics on OpenCV's real left01..14 images (9x6 inner corners, 25 mm), against the published numbers."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from calib.boards import board_from_pattern
from calib.camera_file import read_camera_file
from calib.files import sha256_file
from calib.intrinsics.image_set import list_images
from calib.intrinsics.pipeline import calibrate_from_images
from calib.intrinsics.worst_view import explain_worst_view
from conftest import run_cli, shared_data


@pytest.fixture(scope="module")
def left_glob():
    return str(shared_data("opencv_samples_left_right") / "left*.jpg")


@pytest.fixture(scope="module")
def left_run(left_glob):
    return calibrate_from_images(left_glob, board_from_pattern("9x6", 0.025))


def test_reaches_published_accuracy(left_run):
    result = left_run.result
    fx = result.camera_matrix[0, 0]
    print(f"OpenCV left images: fx {fx:.3f} px, RMS {result.rms_px:.4f} px, views {len(result.used)}")
    assert len(result.used) == 13
    assert result.rms_px <= 0.25
    assert 531.5 <= fx <= 537.0
    assert 531.5 <= result.camera_matrix[1, 1] <= 537.0


def test_beats_the_plain_opencv_loop_on_the_same_images(left_glob, left_run):
    """The customary 11x11 cornerSubPix loop reproduces the published RMS 0.409 px; ours must be lower."""
    object_points = board_from_pattern("9x6", 0.025).object_points().astype(np.float32)
    corners = []
    for path in list_images(left_glob):
        gray = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        found, c = cv2.findChessboardCorners(gray, (9, 6))
        assert found
        criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.001)
        corners.append(cv2.cornerSubPix(gray, c, (11, 11), (-1, -1), criteria))
    rms, K, *_ = cv2.calibrateCamera([object_points] * len(corners), corners, (640, 480), None, None)
    assert rms == pytest.approx(0.409, abs=0.005)
    assert K[0, 0] == pytest.approx(536.07, abs=0.05)
    assert left_run.result.rms_px < 0.75 * rms


def test_sb_detector_gives_the_same_accuracy(left_glob, left_run):
    sb_run = calibrate_from_images(left_glob, board_from_pattern("9x6", 0.025), detector="sb")
    assert {v.method for v in sb_run.detection.views} == {"sb"}
    assert sb_run.result.rms_px <= 0.25
    assert sb_run.result.camera_matrix[0, 0] == pytest.approx(left_run.result.camera_matrix[0, 0], abs=0.5)


def test_worst_view_is_explained(left_run):
    worst = explain_worst_view(left_run.result)
    rms = {f.view.name: f.rms_px for f in left_run.result.fits}
    assert worst["name"] == max(rms, key=rms.get)
    assert worst["name"] in worst["explanation"]
    assert "Likely cause" in worst["explanation"]


def test_cli_writes_ros_camera_file_and_report(left_glob, tmp_path):
    out = tmp_path / "camera.yaml"
    proc = run_cli("intrinsics", "--images", left_glob, "--pattern", "9x6", "--square", "0.025", "--out", out, "--json")
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert set(summary) == {"fx", "fy", "cx", "cy", "dist", "rms_px", "views_used", "views_rejected"}
    assert summary["rms_px"] <= 0.25 and len(summary["dist"]) == 5
    camera = read_camera_file(out)
    assert camera.distortion_model == "plumb_bob"
    assert camera.camera_matrix[0, 0] == pytest.approx(summary["fx"])
    assert (tmp_path / "camera_report.png").stat().st_size > 10_000
    assert "left01.jpg: 54 corners" in proc.stderr
    import yaml

    data = yaml.safe_load(out.read_text())
    extra = data["calibration"]
    assert extra["format_version"] == 1 and extra["software_version"] and extra["created_at"].endswith("Z")
    hashes = extra["inputs_sha256"]["images"]
    first = sorted(list_images(left_glob))[0]
    assert hashes[first.name] == sha256_file(first)
    assert set(extra["per_view_rms_px"]) == {p.name for p in list_images(left_glob)}
    assert extra["board"] == {"type": "checkerboard", "inner_corners": [9, 6], "square_size_m": 0.025}


def test_rational_model_and_constraints(left_glob, tmp_path):
    out = tmp_path / "camera.yaml"
    proc = run_cli("intrinsics", "--images", left_glob, "--pattern", "9x6", "--square", "0.025", "--out", out,
                   "--distortion", "rational", "--fix-aspect", "--zero-tangential", "--json")
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert len(summary["dist"]) == 8
    assert summary["fx"] == pytest.approx(summary["fy"], abs=1e-9)
    assert summary["dist"][2] == 0.0 and summary["dist"][3] == 0.0
    assert read_camera_file(out).distortion_model == "rational_polynomial"
