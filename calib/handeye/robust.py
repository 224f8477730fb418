"""Finding bad views before the hand-eye solve: wrong image/pose pairings, blurred or moved views.

Two tests, each reported with the views it excludes:
1. Board-pose quality: a view whose PnP RMS exceeds `PNP_RATIO` x the median and `PNP_FLOOR_PX` (blur, glare).
2. Chain agreement, least median of squares over views: Tsai-Lenz on random sets of `RANSAC_SAMPLE` views; each
   candidate predicts every view's board through Y = A_i X C_i, and the candidate with the smallest median residual
   wins. Its members (residual within `CHAIN_RATIO` x that median) are solved again, and a view is excluded when its
   residual exceeds `CHAIN_RATIO` x the members' median and the floor: `CHAIN_FLOOR_PX` for pixels, or for
   pose-only data `POSE_FLOOR_MM` / `POSE_FLOOR_DEG`.
"""

from __future__ import annotations

import contextlib
import itertools
import math

import cv2
import numpy as np

from calib.handeye.chain import pose_deviations, predicted_cam_board
from calib.handeye.closed_form import board_from_x, solve_closed_form
from calib.handeye.board_poses import project_board

PNP_RATIO, PNP_FLOOR_PX = 3.0, 0.5
CHAIN_RATIO, CHAIN_FLOOR_PX = 4.0, 2.0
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


def _samples(n, rng, trials):
    """Every set of RANSAC_SAMPLE views when there are at most `trials` of them, else `trials` random ones."""
    size = min(RANSAC_SAMPLE, n)
    if math.comb(n, size) <= trials:
        return list(itertools.combinations(range(n), size))
    return [tuple(rng.choice(n, size, replace=False)) for _ in range(trials)]


@contextlib.contextmanager
def quiet_opencv():
    """Silence OpenCV's log while degenerate samples are tried (calibrateHandEye logs instead of raising)."""
    level = cv2.utils.logging.getLogLevel()
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)
    try:
        yield
    finally:
        cv2.utils.logging.setLogLevel(level)


def find_chain_outliers(A_list, C_list, views=None, camera=None, seed=0, trials=RANSAC_TRIALS) -> list[int]:
    """Indices of views that disagree with the consensus of the others (see the module docstring), from at most
    `trials` random sets of views.

    With `views` and `camera`, agreement is measured in pixels by reprojecting the corners; without them (board
    poses from another detector), by the deviation of Y_i in mm and degrees, each over its floor.
    """
    n = len(A_list)
    rng = np.random.default_rng(seed)
    floor = CHAIN_FLOOR_PX if views is not None else 1.0

    def residuals(members):
        X = solve_closed_form([A_list[i] for i in members], [C_list[i] for i in members], "TSAI")
        Y = board_from_x([A_list[i] for i in members], X, [C_list[i] for i in members])
        if views is not None:
            return chain_residuals_px(A_list, X, Y, views, camera)
        _, mm, deg = pose_deviations(A_list, X, C_list, Y)
        return np.maximum(mm / POSE_FLOOR_MM, deg / POSE_FLOOR_DEG)

    best, best_median = None, np.inf
    for sample in _samples(n, rng, trials):
        try:
            with quiet_opencv():
                r = residuals(sample)
        except (cv2.error, np.linalg.LinAlgError, ValueError):  # a degenerate sample
            continue
        if np.all(np.isfinite(r)) and np.median(r) < best_median:
            best, best_median = r, float(np.median(r))
    if best is None:
        return []
    members = [i for i in range(n) if best[i] <= max(CHAIN_RATIO * best_median, floor)]
    r = residuals(members) if len(members) >= 3 else best
    limit = max(CHAIN_RATIO * float(np.median(r[members])), floor)
    return [i for i in range(n) if r[i] > limit]
