"""Board pose per view (solvePnP, refined) and one consistent board frame across all views.

A 9x7-inner-corner checkerboard (10x8 squares) looks the same after a half turn, and detectors return its corners
starting from whichever corner suits the view: turned by 180 degrees, or mirrored, from one view to the next.
- Mirrored orders are made right-handed from the image alone: with the board frame's z pointing away from the
  camera, the image of the board x axis turns clockwise into the board y axis.
- The half turn is resolved with the robot: between two views the camera turns by the same angle as the flange
  (Y = A_i X C_i for every view, so C_i C_j^-1 = X^-1 A_i^-1 A_j X). The order whose relative rotation agrees with
  the robot's is kept; a view that agrees in neither order, or in both, is refused.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from calib.transforms import from_rvec_tvec, make_transform, rotation_angle_rad
from calib.views import ObservedView

ORDER_AGREEMENT_TOLERANCE_RAD = np.radians(2.0)


@dataclass(frozen=True)
class BoardPose:
    """A view's board pose `T_cam_board` (metres) from PnP, its RMS reprojection error (px) and residuals (N x 2)."""

    view: ObservedView
    T_cam_board: np.ndarray
    rms_px: float
    residuals_px: np.ndarray


def project_board(T_cam_board, object_points_m, camera) -> np.ndarray:
    """Pixels (N x 2) of board points seen through `camera` (a CameraModel) at pose T_cam_board."""
    R = T_cam_board[:3, :3]
    rvec, _ = cv2.Rodrigues(R)
    projected, _ = cv2.projectPoints(object_points_m, rvec, T_cam_board[:3, 3], camera.camera_matrix,
                                     camera.dist_coeffs)
    return projected.reshape(-1, 2)


def estimate_board_pose(view: ObservedView, camera) -> BoardPose:
    """solvePnP (IPPE for planar targets) refined by Levenberg-Marquardt; returns the pose and its residuals."""
    obj = view.object_points_m.astype(np.float64)
    img = view.image_points_px.astype(np.float64)
    ok, rvec, tvec = cv2.solvePnP(obj, img, camera.camera_matrix, camera.dist_coeffs, flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        ok, rvec, tvec = cv2.solvePnP(obj, img, camera.camera_matrix, camera.dist_coeffs)
    rvec, tvec = cv2.solvePnPRefineLM(obj, img, camera.camera_matrix, camera.dist_coeffs, rvec, tvec)
    T = from_rvec_tvec(rvec, tvec)
    residuals = img - project_board(T, obj, camera)
    return BoardPose(view, T, float(np.sqrt(np.mean(np.sum(residuals**2, axis=1)))), residuals)


def make_right_handed(view: ObservedView, pattern_size) -> ObservedView:
    """Reorder a full-grid checkerboard detection so that the board frame (z away from the camera) is right-handed."""
    cols, rows = pattern_size
    grid = view.image_points_px.reshape(rows, cols, 2)
    x_axis = grid[0, -1] - grid[0, 0]
    y_axis = grid[-1, 0] - grid[0, 0]
    if x_axis[0] * y_axis[1] - x_axis[1] * y_axis[0] > 0:
        return view
    mirrored = grid[:, ::-1].reshape(-1, 2)
    return ObservedView(view.name, mirrored, view.object_points_m, view.method, view.source_sha256)


def half_turn_transform(pattern_size, square_size_m) -> np.ndarray:
    """T_board_turned: the board frame turned by pi about z, with its origin moved to the last corner."""
    cols, rows = pattern_size
    return make_transform(np.diag([-1.0, -1.0, 1.0]), [(cols - 1) * square_size_m, (rows - 1) * square_size_m, 0])


def turn_view(view: ObservedView) -> ObservedView:
    """The same detection in the half-turned corner order (corner k becomes corner N-1-k)."""
    return ObservedView(view.name, view.image_points_px[::-1].copy(), view.object_points_m, view.method,
                        view.source_sha256)


def _order_errors(A, C, turn):
    """errors[i, j, s]: |angle(C_i C_j^-1 with view j turned s times) - angle(A_i^-1 A_j)| (radians)."""
    n = len(A)
    errors = np.zeros((n, n, 2))
    for i in range(n):
        for j in range(n):
            robot_angle = rotation_angle_rad((np.linalg.inv(A[i]) @ A[j])[:3, :3])
            for s, Cj in enumerate((C[j], C[j] @ turn)):
                camera_angle = rotation_angle_rad(C[i][:3, :3] @ Cj[:3, :3].T)
                errors[i, j, s] = abs(camera_angle - robot_angle)
    return errors


def choose_consistent_orders(A, C, turn, tolerance=ORDER_AGREEMENT_TOLERANCE_RAD):
    """Pick per view whether to half-turn its board frame so that all views agree with the robot motion.

    A: robot-side poses (4x4 each, see `calib.handeye.chain`), C: board poses T_cam_board. Returns (turned flags,
    refused indices). The reference view is the one that decides the most other views clearly.
    """
    n = len(A)
    errors = _order_errors(A, C, turn)
    best = errors.min(axis=2)
    clear = (best < tolerance) & (errors.max(axis=2) > 2 * tolerance)
    reference = int(np.argmax(clear.sum(axis=1)))
    turned = errors[reference].argmin(axis=1).astype(bool)
    refused = [j for j in range(n) if j != reference and not clear[reference, j]]
    return turned, refused
