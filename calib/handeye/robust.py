"""Finding bad views before the hand-eye solve: wrong image/pose pairings, blurred or moved views.

Two tests, each reported with the views it excludes:
1. Board-pose quality: a view whose PnP RMS exceeds `PNP_RATIO` x the median and `PNP_FLOOR_PX` (blur, glare).
2. Chain agreement, RANSAC over views: Tsai-Lenz on random sets of `RANSAC_SAMPLE` views; each candidate predicts every view's
   board through Y = A_i X C_i. The largest consensus (chain residual below `RANSAC_INLIER_PX`, or for pose-only data
   below `POSE_RATIO` x the median deviation) wins; the solve on its members is then re-tested with the final rule:
   a view is excluded when its chain residual exceeds `CHAIN_RATIO` x the median and `CHAIN_FLOOR_PX`.
"""

from __future__ import annotations

import contextlib
import itertools

import cv2
import numpy as np

from calib.handeye.chain import pose_deviations, predicted_cam_board
from calib.handeye.closed_form import board_from_x, solve_closed_form
from calib.handeye.board_poses import project_board

PNP_RATIO, PNP_FLOOR_PX = 3.0, 0.5
RANSAC_INLIER_PX = 8.0
CHAIN_RATIO, CHAIN_FLOOR_PX = 4.0, 2.0
POSE_RATIO = 4.0
POSE_FLOOR_MM, POSE_FLOOR_DEG = 1.0, 0.1
RANSAC_TRIALS = 150
RANSAC_SAMPLE = 4


def pnp_outliers(rms_px) -> list[int]:
    """Indices of views whose PnP RMS (px) is far above the others'."""
    rms = np.asarray(rms_px)
    limit = max(PNP_RATIO * float(np.median(rms)), PNP_FLOOR_PX)
    return [i for i, r in enumerate(rms) if r > limit]


def chain_residuals_px(A_list, X, Y, views, camera) -> np.ndarray:
    """Per-view RMS (px) between detected corners and corners predicted through the whole chain."""
    out = []
    for A, view in zip(A_list, views):
        predicted = project_board(predicted_cam_board(A, X, Y), view.object_points_m, camera)
        out.append(np.sqrt(np.mean(np.sum((predicted - view.image_points_px) ** 2, axis=1))))
    return np.array(out)


def _samples(n, rng):
    size = min(RANSAC_SAMPLE, n)
    combos = list(itertools.combinations(range(n), size))
    if len(combos) <= RANSAC_TRIALS:
        return combos
    return [tuple(rng.choice(n, size, replace=False)) for _ in range(RANSAC_TRIALS)]


@contextlib.contextmanager
def _quiet_opencv():
    """Silence OpenCV's log while degenerate samples are tried (calibrateHandEye logs instead of raising)."""
    level = cv2.utils.logging.getLogLevel()
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)
    try:
        yield
    finally:
        cv2.utils.logging.setLogLevel(level)


def _normalised_pose_residuals(A_list, X, C_list):
    _, mm, deg = pose_deviations(A_list, X, C_list)
    scale_mm = max(float(np.median(mm)), POSE_FLOOR_MM)
    scale_deg = max(float(np.median(deg)), POSE_FLOOR_DEG)
    return np.maximum(mm / scale_mm, deg / scale_deg)


def find_chain_outliers(A_list, C_list, views=None, camera=None, seed=0) -> list[int]:
    """Indices of views that disagree with the consensus of the others (see the module docstring).

    With `views` and `camera`, agreement is measured in pixels by reprojecting the corners; without them (board
    poses from another detector), by the spread of Y_i in mm and degrees.
    """
    n = len(A_list)
    rng = np.random.default_rng(seed)

    def residuals(X, members):
        Y = board_from_x([A_list[i] for i in members], X, [C_list[i] for i in members])
        if views is not None:
            return chain_residuals_px(A_list, X, Y, views, camera)
        _, mm, deg = pose_deviations(A_list, X, C_list, Y)
        return np.maximum(mm / POSE_FLOOR_MM, deg / POSE_FLOOR_DEG)

    best, best_score = np.ones(n, bool), None
    for sample in _samples(n, rng):
        try:
            with _quiet_opencv():
                X = solve_closed_form([A_list[i] for i in sample], [C_list[i] for i in sample], "TSAI")
        except (cv2.error, np.linalg.LinAlgError):  # a degenerate sample
            continue
        if not np.all(np.isfinite(X)):
            continue
        r = residuals(X, sample)
        if views is not None:
            inliers = r < RANSAC_INLIER_PX
        else:
            inliers = r < POSE_RATIO * max(float(np.median(r)), 1.0)
        score = (int(inliers.sum()), -float(np.sum(np.minimum(r, RANSAC_INLIER_PX))))
        if best_score is None or score > best_score:
            best, best_score = inliers, score
    members = [i for i in range(n) if best[i]]
    if len(members) < 3:
        members = list(range(n))
    X = solve_closed_form([A_list[i] for i in members], [C_list[i] for i in members], "TSAI")
    if views is not None:
        r = residuals(X, members)
        limit = max(CHAIN_RATIO * float(np.median(r[members])), CHAIN_FLOOR_PX)
    else:
        r = _normalised_pose_residuals(A_list, X, C_list)
        limit = POSE_RATIO
    return [i for i in range(n) if r[i] > limit]

