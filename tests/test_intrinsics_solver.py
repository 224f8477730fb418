"""The Zhang solver's outlier rejection, weak-data findings, and the detections-file route, on projected corners."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
import yaml

from calib.boards import load_board, DEFAULT_BOARD_FILE
from calib.intrinsics.data_quality import assess_data_quality
from calib.intrinsics.zhang import calibrate_zhang
from calib.views import ObservedView
from conftest import run_cli

K_TRUE = np.array([[614.367, 0, 325.077], [0, 614.705, 240.572], [0, 0, 1.0]])
DIST_TRUE = np.array([0.12, -0.25, 0.0008, -0.0006, 0.10])


def _views(poses, noise_px=0.1, seed=3):
    """Project the default board through K_TRUE for (rvec, tvec) poses, with Gaussian pixel noise."""
    rng = np.random.default_rng(seed)
    board = load_board(DEFAULT_BOARD_FILE)
    obj = board.object_points()
    views = []
    for i, (rvec, tvec) in enumerate(poses):
        px, _ = cv2.projectPoints(obj, np.asarray(rvec, float), np.asarray(tvec, float), K_TRUE, DIST_TRUE)
        views.append(ObservedView(f"v{i:02d}", px.reshape(-1, 2) + rng.normal(0, noise_px, (len(obj), 2)), obj))
    return views


def _varied_poses(count=16, seed=1):
    """Tilted board poses whose centres visit a 4x3 grid of image positions (the whole image is covered)."""
    rng = np.random.default_rng(seed)
    targets = [(u, v) for v in (110, 240, 370) for u in (120, 250, 390, 520)]
    poses = []
    for i in range(count):
        u, v = targets[i % len(targets)]
        rvec = np.array([rng.uniform(-0.6, 0.6), rng.uniform(-0.6, 0.6), rng.uniform(-0.3, 0.3)])
        R, _ = cv2.Rodrigues(rvec)
        z = rng.uniform(0.4, 0.55)
        centre = np.array([(u - K_TRUE[0, 2]) / K_TRUE[0, 0] * z, (v - K_TRUE[1, 2]) / K_TRUE[1, 1] * z, z])
        poses.append((rvec, centre - R @ np.array([0.08, 0.06, 0.0])))
    return poses


def _assert_within_three_sigma(result):
    K = result.camera_matrix
    for name, value, truth in (("fx", K[0, 0], K_TRUE[0, 0]), ("fy", K[1, 1], K_TRUE[1, 1]),
                               ("cx", K[0, 2], K_TRUE[0, 2]), ("cy", K[1, 2], K_TRUE[1, 2])):
        assert abs(value - truth) < 3 * result.std_devs[name], (name, value, truth, result.std_devs[name])


def test_recovers_truth_and_rejects_a_corrupted_view():
    views = _views(_varied_poses())
    bad = views[5]
    rng = np.random.default_rng(9)
    views[5] = ObservedView(bad.name, bad.image_points_px + rng.normal(0, 2.0, bad.image_points_px.shape),
                            bad.object_points_m)
    result = calibrate_zhang(views, (640, 480))
    assert [f.view.name for f in result.rejected] == ["v05"]
    assert result.rejected[0].rms_px > 1.5
    _assert_within_three_sigma(result)
    assert result.rms_px < 0.15


def test_no_rejection_on_clean_data():
    result = calibrate_zhang(_views(_varied_poses()), (640, 480))
    assert result.rejected == []
    _assert_within_three_sigma(result)


def test_weak_data_is_named_with_advice():
    fronto = [(np.array([0.0, 0.0, 0.02 * i]), np.array([-0.08, -0.06, 0.45])) for i in range(6)]
    result = calibrate_zhang(_views(fronto), (640, 480))
    codes = {f.code: f for f in assess_data_quality(result)}
    assert "few_views" in codes
    assert "tilt" in codes and "tilted 30-45 deg" in codes["tilt"].advice
    assert "coverage" in codes and "top-left" in codes["coverage"].advice


def test_good_data_has_no_findings():
    assert assess_data_quality(calibrate_zhang(_views(_varied_poses(24)), (640, 480))) == []


def test_detections_file_route(tmp_path):
    views = _views(_varied_poses())
    data = {
        "image_size": [640, 480],
        "views": [
            {"name": v.name, "image_points": v.image_points_px.tolist(), "object_points": v.object_points_m.tolist()}
            for v in views
        ],
    }
    path = tmp_path / "detections.json"
    path.write_text(json.dumps(data))
    out = tmp_path / "camera.yaml"
    proc = run_cli("intrinsics", "--detections", path, "--out", out, "--json")
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary["views_used"] == len(views)
    assert summary["fx"] == pytest.approx(K_TRUE[0, 0], abs=1.0)
    record = yaml.safe_load(out.read_text())["calibration"]
    assert "detections.json" in record["inputs_sha256"]["detections_file"]
