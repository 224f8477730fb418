"""Intrinsics that cannot lie: false grids refused by name, a failed fit exits 1 without a camera file, the model
chosen (and said) on weak data, and uncertainty numbers that match what the data really allow."""

from __future__ import annotations

import shutil

import cv2
import numpy as np
import pytest
import yaml

from calib.boards import DEFAULT_BOARD_FILE, board_from_pattern, load_board
from calib.detection_checks import grid_order_cause, projective_residual_cause
from calib.intrinsics.detect_views import detect_board_in_images
from calib.intrinsics.image_set import list_images
from calib.intrinsics.pipeline import solve_and_assess
from calib.intrinsics.uncertainty import parameter_covariance, projection_uncertainty
from calib.intrinsics.zhang import calibrate_zhang
from calib.projection import pixel_rays, project_camera_points
from calib.views import ObservedView
from conftest import assert_clean_input_error, run_cli, shared_data

K_TRUE = np.array([[614.367, 0, 325.077], [0, 614.705, 240.572], [0, 0, 1.0]])
DIST_TRUE = np.array([0.12, -0.25, 0.0008, -0.0006, 0.10])


@pytest.fixture(scope="module")
def left_glob():
    return str(shared_data("opencv_samples_left_right") / "left*.jpg")


@pytest.mark.parametrize("pattern, detector", [("6x5", "sb"), ("7x6", "classic")])
def test_a_wrong_pattern_that_detects_is_refused_with_its_images_named(left_glob, tmp_path, pattern, detector):
    """On the 9x6 board, 6x5 (sb) and 7x6 (classic) 'detect' in most views: false or partial grids, refused."""
    out = tmp_path / "camera.yaml"
    proc = run_cli("intrinsics", "--images", left_glob, "--pattern", pattern, "--square", "0.025",
                   "--detector", detector, "--out", out)
    line = assert_clean_input_error(proc, "grids found for the", "are not that board", "check --board or --pattern")
    assert "left0" in line and ("larger board" in line or "projective image" in line)
    assert "grid refused, skipped" in proc.stdout
    assert not out.exists()


def test_true_grids_pass_every_check(left_glob):
    run = detect_board_in_images(list_images(left_glob), board_from_pattern("9x6", 0.025), "classic")
    assert run.refused == [] and len(run.views) == 13


def test_a_scrambled_or_folded_grid_is_refused(left_glob):
    view = detect_board_in_images(list_images(left_glob)[:1], board_from_pattern("9x6", 0.025), "classic").views[0]
    swapped = view.image_points_px.copy()
    swapped[[10, 30]] = swapped[[30, 10]]
    assert grid_order_cause(swapped, (9, 6)) is not None
    assert projective_residual_cause(view.object_points_m, swapped) is not None
    assert grid_order_cause(view.image_points_px, (9, 6)) is None
    assert projective_residual_cause(view.object_points_m, view.image_points_px) is None


def _views(count, noise_px, seed, dist=DIST_TRUE):
    """Projections of the default board at varied tilted poses covering the image, with pixel noise; and the poses."""
    rng = np.random.default_rng(seed)
    obj = load_board(DEFAULT_BOARD_FILE).object_points()
    targets = [(u, v) for v in (110, 240, 370) for u in (120, 250, 390, 520)]
    views, poses = [], []
    for i in range(count):
        u, v = targets[i % len(targets)]
        rvec = np.array([rng.uniform(-0.6, 0.6), rng.uniform(-0.6, 0.6), rng.uniform(-0.3, 0.3)])
        z = rng.uniform(0.4, 0.55)
        centre = np.array([(u - K_TRUE[0, 2]) / K_TRUE[0, 0] * z, (v - K_TRUE[1, 2]) / K_TRUE[1, 1] * z, z])
        tvec = centre - cv2.Rodrigues(rvec)[0] @ np.array([0.08, 0.06, 0.0])
        px, _ = cv2.projectPoints(obj, rvec, tvec, K_TRUE, dist)
        views.append(ObservedView(f"v{i:02d}", px.reshape(-1, 2) + rng.normal(0, noise_px, (len(obj), 2)), obj))
        poses.append((rvec, tvec))
    return views, poses


def _write_detections(path, views):
    path.write_text(yaml.safe_dump({"image_size": [640, 480], "views": [
        {"name": v.name, "image_points": v.image_points_px.tolist(), "object_points": v.object_points_m.tolist()}
        for v in views]}))


def _calibrate_detections(tmp_path, noise_px):
    """`calib intrinsics --detections` on 12 synthetic views (seed 4) with `noise_px` pixels of noise, in tmp_path;
    returns the finished process and the camera file path it was asked to write."""
    views, _ = _views(12, noise_px=noise_px, seed=4)
    detections = tmp_path / "detections.yaml"
    _write_detections(detections, views)
    out = tmp_path / "camera.yaml"
    return run_cli("intrinsics", "--detections", detections, "--out", out), out


def test_a_failed_fit_exits_1_without_a_camera_file_and_blames_no_single_view(tmp_path):
    proc, out = _calibrate_detections(tmp_path, noise_px=2.0)
    assert proc.returncode == 1, (proc.stdout, proc.stderr)
    assert "FAIL" in proc.stderr and "exceeds 1 px" in proc.stderr and "camera file not written" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not out.exists() and (tmp_path / "camera_report.png").stat().st_size > 10_000
    assert "nothing needs doing" not in proc.stdout
    assert "the whole fit failed" in proc.stdout


def test_a_good_fit_passes_its_verdict(tmp_path):
    proc, out = _calibrate_detections(tmp_path, noise_px=0.2)
    assert proc.returncode == 0, proc.stderr
    calibration = yaml.safe_load(out.read_text())["calibration"]
    assert calibration["verdict"]["passed"] is True
    assert set(calibration["projection_uncertainty_px"]) >= {"working_distance_m", "centre", "top_left", "max"}
    assert calibration["cross_validation_px"]["max"] > 0


def test_five_views_get_the_simplest_model_they_support_and_say_so(left_glob, tmp_path):
    """The 5-view case of the requirements: no model option given, so the model is chosen by held-out views and named."""
    folder = tmp_path / "five"
    folder.mkdir()
    for path in list_images(left_glob)[:5]:
        shutil.copy(path, folder / path.name)
    out = tmp_path / "camera.yaml"
    proc = run_cli("intrinsics", "--images", folder, "--pattern", "9x6", "--square", "0.025", "--out", out)
    assert proc.returncode == 0, proc.stderr
    assert "chosen automatically (only 5 views)" in proc.stdout
    choice = yaml.safe_load(out.read_text())["calibration"]["model_choice"]
    scores = choice["prediction_rms_px"]
    labels = list(scores)
    assert labels[0] == "full 5-coefficient model" and choice["chosen"] != labels[0]
    assert scores[choice["chosen"]] <= min(scores.values()) + choice["score_noise_px"]
    assert any(not decision["kept"] for decision in choice["terms"].values())
    explicit = run_cli("intrinsics", "--images", folder, "--pattern", "9x6", "--square", "0.025", "--out",
                       tmp_path / "explicit.yaml", "--distortion", "plumb_bob")
    assert explicit.returncode == 0 and "chosen automatically" not in explicit.stdout
    assert yaml.safe_load((tmp_path / "explicit.yaml").read_text())["calibration"]["model_choice"] is None


def test_covariance_matches_opencv_standard_deviations():
    views, _ = _views(10, noise_px=0.3, seed=7)
    result = calibrate_zhang(views, (640, 480))
    names, covariance, _ = parameter_covariance(result)
    for index, name in enumerate(names):
        assert np.sqrt(covariance[index, index]) == pytest.approx(result.std_devs[name], rel=1e-3), name


def test_projection_uncertainty_predicts_the_monte_carlo_spread():
    """Solve 40 noisy copies of one set of views; the spread of projecting a point fixed in the board frames (at the
    working distance, through each solve's own poses) is what `projection_uncertainty` predicts from one solve."""
    noise_px, count = 0.3, 8
    reference = calibrate_zhang(_views(count, noise_px, seed=11)[0], (640, 480), reject_outliers=False)
    predicted, distance = projection_uncertainty(reference)
    pixels = np.array([[320.0, 240.0], [20.0, 20.0], [620.0, 460.0]])
    point_cam = pixel_rays(pixels, K_TRUE, DIST_TRUE) * distance
    _, poses = _views(count, noise_px, seed=11)
    points_board = [cv2.Rodrigues(r)[0].T @ (point_cam - t).T for r, t in poses]
    projections = []
    for trial in range(40):
        views, _ = _views(count, noise_px, seed=11)
        rng = np.random.default_rng(100 + trial)
        noisy = [ObservedView(v.name, v.image_points_px + rng.normal(0, noise_px, v.image_points_px.shape),
                              v.object_points_m) for v in views]
        solved = calibrate_zhang(noisy, (640, 480), reject_outliers=False)
        moved = np.mean([(cv2.Rodrigues(f.rvec)[0] @ p).T + f.tvec_m for f, p in zip(solved.used, points_board)],
                        axis=0)
        projections.append(project_camera_points(moved, solved.camera_matrix, solved.dist_coeffs))
    spread = np.array(projections).std(axis=0).max(axis=1)  # worst axis, px
    grid = predicted.grid_px.reshape(-1, 2)
    for pixel, empirical in zip(pixels, spread):
        nearest = np.argmin(np.linalg.norm(grid - pixel, axis=1))
        ratio = predicted.values_px.ravel()[nearest] / empirical
        assert 0.6 < ratio < 1.7, (pixel, predicted.values_px.ravel()[nearest], empirical)


def test_cross_validation_is_small_where_the_data_are_and_grows_outside():
    views, _ = _views(16, noise_px=0.2, seed=5)
    solved = solve_and_assess(views, (640, 480))
    halves = solved["cross_validation"].summary()
    assert halves["centre"] < 0.3 < halves["max"]
    uncertainty = solved["uncertainty"].summary()
    assert uncertainty["centre"] < 0.1 < uncertainty["max"]
