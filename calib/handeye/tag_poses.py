"""The pose of a single square tag per view, with IPPE's two-fold ambiguity resolved by the robot's motion.

Four corners of one square fix its pose only up to a near-ambiguity: cv2.SOLVEPNP_IPPE_SQUARE returns two poses,
the second the first tilted back through the line of sight, and when the tag is small in the image, dimly lit or
faces the camera nearly square on, the wrong one can reproject as well or better. A flipped pose tilts the tag by
about twice its angle to the line of sight: one flipped view in a hand-eye set is an observation off by tens of
degrees.

Both solutions of every view (each refined by Levenberg-Marquardt) are kept as candidates; the reprojection picks
first, and the robot checks: the chain Y = A_i X C_i is solved on the reprojection's choices with the views that
disagree with the consensus left out (`calib.handeye.robust.find_chain_outliers`, least median of squares, so that
flipped views, a minority, do not decide; then Tsai-Lenz on the others), and every view takes the candidate nearest
in rotation to the pose the chain predicts for it, X^-1 A_i^-1 Y. This runs `ROUNDS` times, the chain solved again
on the new choices. A view is refused when neither candidate lies within `MAX_CHAIN_DEVIATION_RAD` of the
prediction (a wrong image/pose pairing, a tag that moved on the flange). A view of the tag's pose is only needed
for the closed-form start and the checks: the refinement fits the corners through the chain, whatever the choice.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from calib.handeye.board_poses import BoardPose, project_board
from calib.handeye.chain import predicted_cam_board
from calib.handeye.closed_form import board_from_x, solve_closed_form
from calib.handeye.robust import find_chain_outliers, quiet_opencv
from calib.transforms import from_rvec_tvec, rotation_angle_rad

# A 48 mm tag's pose from 4 corners is off by up to ~10 deg when far and dim; a flip moves it by 2 x its tilt.
MAX_CHAIN_DEVIATION_RAD = np.radians(15.0)
ROUNDS = 2
SAME_SOLUTION_RAD = np.radians(0.01)  # LM may carry both IPPE solutions to one minimum: then one candidate
MIN_VIEWS = 4  # the chain's consensus needs a few views beyond the 3 of a solve


@dataclass
class ResolvedTagPoses:
    """The pose chosen per view (`poses`, BoardPose in view order), the views whose choice went against the lower
    reprojection error (`flipped`: indices), the refused views ({index: reason}), every view's candidates and the
    chosen candidates' rotation from the chain's prediction (`deviation_rad`, empty with too few views)."""

    poses: list
    flipped: list = field(default_factory=list)
    refused: dict = field(default_factory=dict)
    candidates: list = field(default_factory=list)
    deviation_rad: list = field(default_factory=list)


def square_pose_candidates(view, camera) -> list[BoardPose]:
    """IPPE_SQUARE's solutions for a view of the tag's 4 corners (tag frame of `calib.single_tag`), each refined by
    solvePnPRefineLM, lowest reprojection RMS first; one when both refine to the same pose."""
    obj = view.object_points_m.astype(np.float64)
    img = view.image_points_px.astype(np.float64)
    _, rvecs, tvecs, _ = cv2.solvePnPGeneric(obj, img, camera.camera_matrix, camera.dist_coeffs,
                                             flags=cv2.SOLVEPNP_IPPE_SQUARE)
    poses = []
    for rvec, tvec in zip(rvecs, tvecs):
        rvec, tvec = cv2.solvePnPRefineLM(obj, img, camera.camera_matrix, camera.dist_coeffs, rvec, tvec)
        T = from_rvec_tvec(rvec, tvec)
        residuals = img - project_board(T, obj, camera)
        pose = BoardPose(view, T, float(np.sqrt(np.mean(np.sum(residuals**2, axis=1)))), residuals)
        if all(rotation_angle_rad(T[:3, :3] @ p.T_cam_board[:3, :3].T) > SAME_SOLUTION_RAD for p in poses):
            poses.append(pose)
    return sorted(poses, key=lambda p: p.rms_px)


def _chain_predictions(A, C):
    """The pose X^-1 A_i^-1 Y the chain predicts per view, X and Y solved on the views that agree (see the module
    docstring); None when the solve fails (degenerate motion)."""
    try:
        with quiet_opencv():
            outliers = set(find_chain_outliers(A, C))
            agree = [i for i in range(len(A)) if i not in outliers]
            X = solve_closed_form([A[i] for i in agree], [C[i] for i in agree], "TSAI")
    except (cv2.error, np.linalg.LinAlgError, ValueError):
        return None
    if not np.all(np.isfinite(X)):
        return None
    Y = board_from_x([A[i] for i in agree], X, [C[i] for i in agree])
    return [predicted_cam_board(a, X, Y) for a in A]


def resolve_tag_poses(views, camera, A, max_deviation_rad=MAX_CHAIN_DEVIATION_RAD) -> ResolvedTagPoses:
    """Choose each view's tag pose T_cam_board among its IPPE solutions (see the module docstring).

    views: ObservedView per view (the tag's 4 corners), camera: a CameraModel, A: the robot side per view (4x4,
    `calib.handeye.chain.robot_side`). With fewer than MIN_VIEWS views the reprojection decides alone.
    """
    candidates = [square_pose_candidates(v, camera) for v in views]
    choice = [0] * len(views)
    result = ResolvedTagPoses([c[0] for c in candidates], candidates=candidates)
    if len(views) < MIN_VIEWS:
        return result
    deviation = None
    for _ in range(ROUNDS):
        predicted = _chain_predictions(A, [c[k].T_cam_board for c, k in zip(candidates, choice)])
        if predicted is None:
            return result
        deviation = [[rotation_angle_rad(p.T_cam_board[:3, :3] @ P[:3, :3].T) for p in c]
                     for c, P in zip(candidates, predicted)]
        choice = [int(np.argmin(d)) for d in deviation]
    result.poses = [c[k] for c, k in zip(candidates, choice)]
    result.deviation_rad = [d[k] for d, k in zip(deviation, choice)]
    for j, (d, k) in enumerate(zip(deviation, choice)):
        if d[k] > max_deviation_rad:
            result.refused[j] = (f"both IPPE solutions of the tag's pose are {np.degrees(d[k]):.0f} deg or more from "
                                 "where the robot motion puts it (wrong image/pose pairing, or the tag moved?)")
        elif k != 0:
            result.flipped.append(j)
    return result
