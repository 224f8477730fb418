"""Verifying a calibration against fresh views: chain residuals, and drift split into its causes.

For every fresh view the board corners are predicted through the whole chain (K and distortion, the robot's
flange pose, X = T_ee_cam, Y = T_base_board) and compared with the detected corners; residuals are reported in
pixels and in millimetres at the corner's depth. Then the drift is split into its causes:
- camera moved on the flange: X re-estimated with the board held (X_i = A_i^-1 Y C_i^-1 per view, then averaged);
- board moved on the table: Y re-estimated with the camera held (Y_i = A_i X C_i);
- intrinsics changed (focus): fx, fy, cx, cy refitted on the fresh views with the distortion held.
Each change is judged against `Thresholds` and against its own standard error (from the per-view scatter).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from calib.errors import InputError
from calib.handeye.board_poses import estimate_board_pose, project_board, turn_view
from calib.handeye.chain import predicted_cam_board, robot_side
from calib.transforms import invert, mean_transform, rotation_angle_rad, transform_distance
from calib.validation.thresholds import FOCAL_SIGNIFICANCE, SIGNIFICANCE, Thresholds

MIN_VIEWS = 3


@dataclass
class ViewResidual:
    """One fresh view through the calibrated chain: RMS and max residual in px and in metres at the board, and
    the chain excess (the RMS beyond what a free board pose leaves, see calib.validation.thresholds)."""

    name: str
    rms_px: float
    max_px: float
    rms_m: float
    max_m: float
    excess_m: float = 0.0


@dataclass
class Change:
    """A re-estimated quantity (`estimate`, 4x4) against its calibrated value: size, standard error, verdict."""

    translation_m: float
    rotation_rad: float
    translation_se_m: float
    rotation_se_rad: float
    exceeded: bool
    estimate: np.ndarray

    def as_record(self) -> dict:
        return {"translation_mm": self.translation_m * 1000, "rotation_deg": float(np.degrees(self.rotation_rad)),
                "translation_se_mm": self.translation_se_m * 1000,
                "rotation_se_deg": float(np.degrees(self.rotation_se_rad)), "exceeded": self.exceeded}


@dataclass
class VerificationResult:
    """Residuals, the drift split into causes, a pass/fail verdict and the diagnosis a technician can act on."""

    views: list[ViewResidual]
    rms_px: float
    max_px: float
    rms_m: float
    max_m: float
    excess_rms_m: float
    worst_excess_m: float
    camera_change: Change
    board_change: Change
    focal_change_relative: float | None
    focal_change_se: float | None
    focal_changed: bool
    failures: list[str] = field(default_factory=list)
    diagnosis: str = ""

    @property
    def passed(self) -> bool:
        return not self.failures


def _residual(view, A, X, Y, camera):
    """Residuals of a view against the chain, choosing the board order (as detected or half-turned) that fits."""
    C = predicted_cam_board(A, X, Y)
    predicted = project_board(C, view.object_points_m, camera)
    depth = (view.object_points_m @ C[:3, :3].T + C[:3, 3])[:, 2]
    best = None
    for candidate in (view, turn_view(view)):
        errors = np.linalg.norm(candidate.image_points_px - predicted, axis=1)
        if best is None or errors.mean() < best[1].mean():
            best = (candidate, errors)
    candidate, errors = best
    focal = float(np.mean(np.diag(camera.camera_matrix)[:2]))
    errors_m = errors * depth / focal
    return candidate, ViewResidual(view.name, float(np.sqrt(np.mean(errors**2))), float(errors.max()),
                                   float(np.sqrt(np.mean(errors_m**2))), float(errors_m.max()))


def _change(reference, estimates, limit_m, limit_rad) -> Change:
    """How far the mean of per-view estimates (4x4 each) moved from `reference`, with standard errors."""
    mean = mean_transform(estimates)
    dt, dr = transform_distance(reference, mean)
    n = len(estimates)
    t_scatter = np.linalg.norm(np.std([E[:3, 3] for E in estimates], axis=0, ddof=1)) / np.sqrt(n)
    r_scatter = np.sqrt(np.mean([rotation_angle_rad(mean[:3, :3].T @ E[:3, :3]) ** 2 for E in estimates])
                        / max(n - 1, 1))
    significant = dt > SIGNIFICANCE * t_scatter or dr > SIGNIFICANCE * r_scatter
    exceeded = significant and (dt > limit_m or dr > limit_rad)
    return Change(dt, dr, float(t_scatter), float(r_scatter), bool(exceeded), mean)


def _refit_focal(views, camera):
    """The focal length (px) that best explains the views with everything else in the camera held, or None."""
    flags = (cv2.CALIB_USE_INTRINSIC_GUESS | cv2.CALIB_FIX_PRINCIPAL_POINT | cv2.CALIB_FIX_ASPECT_RATIO
             | cv2.CALIB_FIX_K1 | cv2.CALIB_FIX_K2 | cv2.CALIB_FIX_K3 | cv2.CALIB_FIX_TANGENT_DIST)
    try:
        _, K, *_ = cv2.calibrateCamera(
            [v.object_points_m.astype(np.float32) for v in views],
            [v.image_points_px.astype(np.float32).reshape(-1, 1, 2) for v in views],
            tuple(camera.image_size_px), camera.camera_matrix.copy(), camera.dist_coeffs.copy(), flags=flags)
    except cv2.error:
        return None
    return float(np.mean(np.diag(K)[:2]))


def _focal_change(views, camera):
    """Relative change of the focal length refitted on the fresh views, and its jackknife standard error.

    Only the focal length is free (aspect ratio, principal point and distortion held): a focus change scales both
    focal lengths together. The standard error comes from leaving each view out in turn, which reflects the
    views' real scatter (OpenCV's own covariance understates it about twofold on 8 views).
    """
    f_old = float(np.mean(np.diag(camera.camera_matrix)[:2]))
    f_all = _refit_focal(views, camera)
    leave_one_out = [_refit_focal(views[:i] + views[i + 1:], camera) for i in range(len(views))]
    if f_all is None or any(f is None for f in leave_one_out):
        return None, None
    n = len(views)
    jackknife_se = np.sqrt((n - 1) / n * np.sum((np.array(leave_one_out) - np.mean(leave_one_out)) ** 2))
    return (f_all - f_old) / f_old, float(jackknife_se / f_old)


def _chain_confirms_focal_change(focal_change, X, X_estimate, C_list) -> bool:
    """True when the camera's apparent shift along its optical axis agrees with a focal change.

    Board poses solved with a focal length that is now too short put every board too far by focal_change x its
    depth, so the camera seems to have moved along its own z axis by about focal_change x the mean depth. A
    focal change without that shift is noise in the refit, not a changed lens.
    """
    shift_cam = X[:3, :3].T @ (X_estimate[:3, 3] - X[:3, 3])
    expected = focal_change * float(np.mean([C[2, 3] for C in C_list]))
    return bool(np.sign(shift_cam[2]) == np.sign(expected) and abs(shift_cam[2]) >= 0.5 * abs(expected))


def _chain_rms(views, A_list, X, Y, camera):
    errors = [np.linalg.norm(v.image_points_px - project_board(predicted_cam_board(A, X, Y), v.object_points_m,
                                                               camera), axis=1) for v, A in zip(views, A_list)]
    return float(np.sqrt(np.mean(np.concatenate(errors) ** 2)))


def verify(views, robot_poses, camera, handeye, thresholds=Thresholds()) -> VerificationResult:
    """Check a calibration (CameraModel + HandEyeCalibration) against fresh views paired with flange poses."""
    if len(views) < MIN_VIEWS:
        raise InputError(f"only {len(views)} usable fresh view(s); a verification needs at least {MIN_VIEWS}")
    X, Y = handeye.X, handeye.Y
    A_list = [robot_side(robot_poses[v.name], handeye.setup) for v in views]
    ordered, residuals = zip(*[_residual(v, A, X, Y, camera) for v, A in zip(views, A_list)])
    ordered = list(ordered)
    board_poses = [estimate_board_pose(v, camera) for v in ordered]
    C_list = [p.T_cam_board for p in board_poses]
    for residual, pose in zip(residuals, board_poses):
        excess_px = np.sqrt(max(residual.rms_px**2 - pose.rms_px**2, 0.0))
        residual.excess_m = float(excess_px * residual.rms_m / max(residual.rms_px, 1e-12))
    camera_change = _change(X, [invert(A) @ Y @ invert(C) for A, C in zip(A_list, C_list)],
                            thresholds.camera_shift_m, thresholds.camera_rotation_rad)
    board_change = _change(Y, [A @ X @ C for A, C in zip(A_list, C_list)],
                           thresholds.board_shift_m, thresholds.board_rotation_rad)
    focal, focal_se = _focal_change(ordered, camera)
    focal_changed = focal is not None and abs(focal) > thresholds.focal_change_relative and \
        abs(focal) > FOCAL_SIGNIFICANCE * focal_se and \
        _chain_confirms_focal_change(focal, X, camera_change.estimate, C_list)
    result = VerificationResult(
        list(residuals),
        float(np.sqrt(np.mean([r.rms_px**2 for r in residuals]))), max(r.max_px for r in residuals),
        float(np.sqrt(np.mean([r.rms_m**2 for r in residuals]))), max(r.max_m for r in residuals),
        float(np.sqrt(np.mean([r.excess_m**2 for r in residuals]))), max(r.excess_m for r in residuals),
        camera_change, board_change, focal, focal_se, focal_changed,
    )
    _judge(result, thresholds, ordered, A_list, camera, handeye)
    return result


def _describe(change: Change) -> str:
    return f"{change.translation_m * 1000:.1f} mm / {np.degrees(change.rotation_rad):.2f} deg"


def _judge(result, thresholds, views, A_list, camera, handeye) -> None:
    """Fill in the failures and the single diagnosis a technician acts on."""
    limits = thresholds
    if result.worst_excess_m > limits.view_excess_m:
        result.failures.append(f"worst view's chain excess {result.worst_excess_m * 1000:.2f} mm > "
                               f"{limits.view_excess_m * 1000:.2f} mm")
    if result.excess_rms_m > limits.excess_rms_m:
        result.failures.append(f"chain excess RMS {result.excess_rms_m * 1000:.2f} mm > "
                               f"{limits.excess_rms_m * 1000:.2f} mm")
    if result.focal_changed:
        result.failures.append(f"focal length changed {result.focal_change_relative * 100:+.2f} %")
    if result.camera_change.exceeded:
        result.failures.append(f"camera moved {_describe(result.camera_change)} on the flange")
    if not result.failures:
        result.diagnosis = (f"calibration verified: chain excess {result.excess_rms_m * 1000:.2f} mm RMS (worst view "
                            f"{result.worst_excess_m * 1000:.2f} mm), camera within "
                            f"{_describe(result.camera_change)} of its calibrated pose on the flange")
        return
    if result.focal_changed:
        f = float(np.mean(np.diag(camera.camera_matrix)[:2]))
        result.diagnosis = (f"intrinsics changed: focal length {result.focal_change_relative * 100:+.2f} % "
                            f"({result.focal_change_relative * f:+.1f} px; focus or zoom moved): recalibrate "
                            "intrinsics, then hand-eye")
        return
    moved_camera = result.camera_change.exceeded
    moved_board = result.board_change.exceeded
    if moved_camera and moved_board:  # both estimates absorb either cause: the better explanation wins
        camera_rms = _chain_rms(views, A_list, result.camera_change.estimate, handeye.Y, camera)
        board_rms = _chain_rms(views, A_list, handeye.X, result.board_change.estimate, camera)
        moved_camera, moved_board = camera_rms <= board_rms, board_rms < camera_rms
    if moved_camera:
        result.diagnosis = (f"camera moved {_describe(result.camera_change)} on the flange: recalibrate hand-eye")
    elif moved_board:
        result.diagnosis = (f"board moved {_describe(result.board_change)} on the table, the camera mount holds: "
                            "put the board back or recalibrate hand-eye")
    else:
        result.diagnosis = ("residuals exceed the limits but neither the camera, the board nor the focus moved "
                            "measurably: check the views (blur, glare, a moving robot) and recalibrate")
