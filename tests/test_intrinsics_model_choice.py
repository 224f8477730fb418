"""The automatic model choice by prediction of held-out boards: on a weak set (views covering the central 40 % of the
image, a lens with p1, p2 ~1e-3 and k3 0.1) it keeps the tangential terms and an unbiased principal point; on strong
sets (the sample boards, OpenCV's left images) it is stable and no worse than before; the bias risk is recorded."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import yaml

from calib.boards import DEFAULT_BOARD_FILE, board_from_pattern, load_board
from calib.intrinsics.data_quality import corner_coverage_counts
from calib.intrinsics.detect_views import detect_board_in_images
from calib.intrinsics.image_set import list_images
from calib.intrinsics.model_choice import (FOLDS, board_halves, choice_trigger, choose_model,
                                           cross_validated_scores, fold_of_each_view)
from calib.intrinsics.zhang import ModelOptions, calibrate_zhang
from calib.views import ObservedView
from conftest import SAMPLE_BOARDS, run_cli, shared_data
from sim import sample_intrinsics
from sim.board_renderer import project_board_corners
from sim.camera_model import PinholeCamera, d435i_color_camera

WEAK_DIST = np.array([0.12, -0.25, 0.001, -0.001, 0.10])
WEAK_COVERED_FRACTION = 0.32  # of the image area: the placement window, centred (corners reach 34-35 % of the cells)
CORNER_NOISE_PX = 0.045  # per coordinate: 0.064 px RMS, the renders' detector noise
SAMPLE_TRUTH_PP_PX = (325.077, 240.572)
# OpenCV samples/data/left_intrinsics.yml (see the data folder's README) and our result before this choice.
LEFT_PUBLISHED_PP_PX = (342.2832, 235.5708)
LEFT_BEFORE = {"cx": 342.305, "cy": 233.309, "rms_px": 0.1911}


def weak_views(seed: int, count: int):
    """`count` views of the default board, placed by the sample generator's own rules inside a centred window of
    WEAK_COVERED_FRACTION of the image (its placement camera is the true one cropped to the window), at 0.4-0.6 m;
    exact projections through a lens with WEAK_DIST plus Gaussian corner noise. Returns (camera, views)."""
    truth = d435i_color_camera()
    camera = PinholeCamera(truth.K, WEAK_DIST, truth.width_px, truth.height_px)
    scale = np.sqrt(WEAK_COVERED_FRACTION)
    width, height = round(camera.width_px * scale), round(camera.height_px * scale)
    window_K = camera.K.copy()
    window_K[0, 2] -= (camera.width_px - width) / 2
    window_K[1, 2] -= (camera.height_px - height) / 2
    window = PinholeCamera(window_K, WEAK_DIST, width, height)
    board = load_board(DEFAULT_BOARD_FILE)
    rng = np.random.default_rng(seed)
    views = []
    for index, anchor in enumerate(sample_intrinsics._placement_anchors(count, rng)):
        T_cam_board = sample_intrinsics._draw_pose(window, board, anchor, rng, (0.4, 0.6))
        corners_px, _ = project_board_corners(camera, board, T_cam_board)
        views.append(ObservedView(f"view_{index:02d}", corners_px + rng.normal(0, CORNER_NOISE_PX, corners_px.shape),
                                  board.object_points()))
    return camera, views


def principal_point_error_px(K, camera) -> np.ndarray:
    return np.abs(np.array([K[0, 2], K[1, 2]]) - camera.K[:2, 2])


@pytest.fixture(scope="module")
def weak_set():
    return weak_views(seed=1, count=60)


def test_weak_set_keeps_the_tangential_terms_and_an_unbiased_principal_point(weak_set):
    camera, views = weak_set
    coverage = (corner_coverage_counts(np.vstack([v.image_points_px for v in views]), (640, 480)) > 0).mean()
    assert coverage <= 0.40
    default = calibrate_zhang(views, (640, 480))
    trigger = choice_trigger(default)
    assert trigger is not None and "few corners in the image's" in trigger
    choice = choose_model(default, trigger)
    result = choice.solved
    zeroed = calibrate_zhang(views, (640, 480), ModelOptions(zero_tangential=True))
    print(f"weak set: chosen {choice.label}, cx/cy error {principal_point_error_px(result.camera_matrix, camera)} px; "
          f"zero tangential {principal_point_error_px(zeroed.camera_matrix, camera)} px; {choice.sentence()}")
    # The trap is real: zeroing p1, p2 fits as well and moves the principal point by about a pixel.
    assert abs(zeroed.rms_px - result.rms_px) < 0.002
    assert principal_point_error_px(zeroed.camera_matrix, camera).max() > 0.8
    assert not result.options.zero_tangential and choice.terms["tangential"].kept
    assert np.all(np.abs(result.dist_coeffs[2:4] - WEAK_DIST[2:4]) < 5e-4)
    assert principal_point_error_px(result.camera_matrix, camera).max() <= 0.4
    # ... and the bias risk of the dropped-tangential candidates is named.
    assert np.abs(choice.principal_point_shift_px["zero tangential"]).max() > 0.8
    assert "bias risk:" in choice.lines()[1] and "p1, p2 kept" in choice.lines()[1]


def test_linearised_scores_match_exact_refits(weak_set):
    """The scores' one-step refits against real ones: each fold solved again by calibrateCamera (warm-started), each
    held-out half-board pose by solvePnP; the scores agree to 1 %."""
    _, views = weak_set
    views = views[:20]
    full = calibrate_zhang(views, (640, 480), reject_outliers=False)
    candidates = {"full": ModelOptions(), "zero tangential": ModelOptions(zero_tangential=True)}
    solved = {label: calibrate_zhang(views, (640, 480), options, reject_outliers=False,
                                     initial=(full.camera_matrix, full.dist_coeffs))
              for label, options in candidates.items()}
    linearised, _, _ = cross_validated_scores(solved)
    folds = fold_of_each_view(len(views))
    for label, options in candidates.items():
        squared, count = 0.0, 0
        for fold in range(FOLDS):
            training = [v for v, k in zip(views, folds) if k != fold]
            model = calibrate_zhang(training, (640, 480), options, reject_outliers=False,
                                    initial=(full.camera_matrix, full.dist_coeffs))
            for fit in (f for f, k in zip(solved[label].used, folds) if k == fold):
                view = fit.view
                for fit_mask, predict_mask in board_halves(view.object_points_m):
                    _, rvec, tvec = cv2.solvePnP(view.object_points_m[fit_mask], view.image_points_px[fit_mask],
                                                 model.camera_matrix, model.dist_coeffs, fit.rvec.copy(),
                                                 fit.tvec_m.copy(), useExtrinsicGuess=True)
                    projected, _ = cv2.projectPoints(view.object_points_m[predict_mask], rvec, tvec,
                                                     model.camera_matrix, model.dist_coeffs)
                    squared += float(np.sum((view.image_points_px[predict_mask] - projected.reshape(-1, 2)) ** 2))
                    count += int(predict_mask.sum())
        exact = np.sqrt(squared / count)
        print(f"{label}: linearised {linearised[label]:.5f} px, exact {exact:.5f} px")
        assert linearised[label] == pytest.approx(exact, rel=0.01)


@pytest.fixture(scope="module")
def sample_views():
    folder = SAMPLE_BOARDS / "intrinsics"
    if not folder.is_dir():
        pytest.skip(f"sample board images {folder} are absent (regenerate them with `calib sample-boards`)")
    return detect_board_in_images(list_images(folder), load_board(DEFAULT_BOARD_FILE), "classic").views


def test_strong_sample_set_keeps_the_full_model_on_all_views_and_on_each_half(sample_views):
    """The sample boards cover the whole image: the choice (run here although the data do not trigger it) keeps every
    term on all 24 views and on either half of them; the principal point is within 0.1 px of the truth on all views
    (today's result) and within 3 sigma on each half."""
    for subset in (sample_views, sample_views[0::2], sample_views[1::2]):
        result = calibrate_zhang(subset, (640, 480))
        choice = choose_model(result, "asked")
        assert choice.label == "full 5-coefficient model", choice.sentence()
        assert all(decision.kept for decision in choice.terms.values())
        assert choice.prediction_rms_px["full 5-coefficient model"] < choice.prediction_rms_px["zero tangential"]
        error = np.abs(choice.solved.camera_matrix[:2, 2] - SAMPLE_TRUTH_PP_PX)
        sigma = np.array([choice.solved.std_devs["cx"], choice.solved.std_devs["cy"]])
        assert np.all(error <= (0.1 if subset is sample_views else 3 * sigma)), (error, sigma)
    assert choice_trigger(calibrate_zhang(sample_views, (640, 480))) is None


def test_opencv_left_images_choice_is_no_worse_and_records_the_bias_risk(tmp_path):
    left = shared_data("opencv_samples_left_right") / "left*.jpg"
    out = tmp_path / "camera.yaml"
    proc = run_cli("intrinsics", "--images", left, "--pattern", "9x6", "--square", "0.025", "--out", out,
                   "--no-report")
    assert proc.returncode == 0, proc.stderr
    lines = [line for line in proc.stdout.splitlines() if line.startswith(("model:", "bias risk:"))]
    print("\n".join(lines))
    assert len(lines) == 2 and "fold prediction of held-out boards" in lines[0]
    camera = yaml.safe_load(out.read_text())
    choice = camera["calibration"]["model_choice"]
    assert not {"bias_risk", "terms", "model_choice"} & set(camera) - {"calibration"}
    assert set(choice["terms"]) == {"k3", "tangential"}
    for decision in choice["terms"].values():
        assert {"kept", "reason", "significance_sigmas", "principal_point_shift_if_dropped_px"} <= set(decision)
    assert choice["terms"]["tangential"]["kept"] is True
    assert set(choice["bias_risk"]["principal_point_shift_px"]) == set(choice["prediction_rms_px"])
    K = np.array(camera["camera_matrix"]["data"]).reshape(3, 3)
    before = np.hypot(LEFT_BEFORE["cx"] - LEFT_PUBLISHED_PP_PX[0], LEFT_BEFORE["cy"] - LEFT_PUBLISHED_PP_PX[1])
    now = np.hypot(K[0, 2] - LEFT_PUBLISHED_PP_PX[0], K[1, 2] - LEFT_PUBLISHED_PP_PX[1])
    print(f"principal point vs the published one: {now:.3f} px (before {before:.3f} px), "
          f"RMS {camera['calibration']['rms_px']:.4f} px (before {LEFT_BEFORE['rms_px']})")
    assert now <= before
    assert camera["calibration"]["rms_px"] <= LEFT_BEFORE["rms_px"]
    again = choose_model(calibrate_zhang(
        detect_board_in_images(list_images(left), board_from_pattern("9x6", 0.025), "classic").views, (640, 480)),
        "again")
    assert again.label == choice["chosen"]
