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
from calib.validation.thresholds import SIGNIFICANCE, Thresholds

MIN_VIEWS = 3


@dataclass
class ViewResidual:
    """One fresh view through the calibrated chain: RMS and max residual in px and in metres at the board."""

    name: str
    rms_px: float
    max_px: float
    rms_m: float
    max_m: float


@dataclass
class Change:
    """A re-estimated quantity against its calibrated value: size, standard error, and the verdict on it."""

    translation_m: float
    rotation_rad: float
    translation_se_m: float
    rotation_se_rad: float
    exceeded: bool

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
    return Change(dt, dr, float(t_scatter), float(r_scatter), bool(exceeded))


def _focal_change(views, camera):
    """Relative change of the mean focal length refitted on the fresh views (distortion held), and its 1-sigma."""
    flags = (cv2.CALIB_USE_INTRINSIC_GUESS | cv2.CALIB_FIX_K1 | cv2.CALIB_FIX_K2 | cv2.CALIB_FIX_K3
             | cv2.CALIB_FIX_TANGENT_DIST)
    size = tuple(camera.image_size_px)
    try:
        _, K, _, _, _, std, _, _ = cv2.calibrateCameraExtended(
            [v.object_points_m.astype(np.float32) for v in views],
            [v.image_points_px.astype(np.float32).reshape(-1, 1, 2) for v in views],
            size, camera.camera_matrix.copy(), camera.dist_coeffs.copy(), flags=flags)
    except cv2.error:
        return None, None
    f_old = np.mean(np.diag(camera.camera_matrix)[:2])
    change = (np.mean(np.diag(K)[:2]) - f_old) / f_old
    return float(change), float(np.mean(std.ravel()[:2]) / f_old)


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
    C_list = [estimate_board_pose(v, camera).T_cam_board for v in ordered]
    camera_change = _change(X, [invert(A) @ Y @ invert(C) for A, C in zip(A_list, C_list)],
                            thresholds.camera_shift_m, thresholds.camera_rotation_rad)
    board_change = _change(Y, [A @ X @ C for A, C in zip(A_list, C_list)],
                           thresholds.board_shift_m, thresholds.board_rotation_rad)
    focal, focal_se = _focal_change(ordered, camera)
    focal_changed = focal is not None and abs(focal) > thresholds.focal_change_relative and \
        abs(focal) > SIGNIFICANCE * focal_se
    result = VerificationResult(
        list(residuals),
        float(np.sqrt(np.mean([r.rms_px**2 for r in residuals]))), max(r.max_px for r in residuals),
        float(np.sqrt(np.mean([r.rms_m**2 for r in residuals]))), max(r.max_m for r in residuals),
        camera_change, board_change, focal, focal_se, focal_changed,
    )
    _judge(result, thresholds, ordered, A_list, camera, handeye, C_list)
    return result


def _describe(change: Change) -> str:
    return f"{change.translation_m * 1000:.1f} mm / {np.degrees(change.rotation_rad):.2f} deg"


def _judge(result, thresholds, views, A_list, camera, handeye, C_list) -> None:
    """Fill in the failures and the single diagnosis a technician acts on."""
    limits = thresholds
    if result.max_m > limits.residual_max_m:
        result.failures.append(f"max residual {result.max_m * 1000:.2f} mm > {limits.residual_max_m * 1000:.2f} mm")
    if result.rms_m > limits.residual_rms_m:
        result.failures.append(f"RMS residual {result.rms_m * 1000:.2f} mm > {limits.residual_rms_m * 1000:.2f} mm")
    if result.focal_changed:
        result.failures.append(f"focal length changed {result.focal_change_relative * 100:+.2f} %")
    if result.camera_change.exceeded:
        result.failures.append(f"camera moved {_describe(result.camera_change)} on the flange")
    if result.board_change.exceeded:
        result.failures.append(f"board moved {_describe(result.board_change)}")
    if not result.failures:
        result.diagnosis = (f"calibration verified: max residual {result.max_m * 1000:.2f} mm, camera within "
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
    if moved_camera and moved_board:
        X_new = mean_transform([invert(A) @ handeye.Y @ invert(C) for A, C in zip(A_list, C_list)])
        Y_new = mean_transform([A @ handeye.X @ C for A, C in zip(A_list, C_list)])
        camera_rms = _chain_rms(views, A_list, X_new, handeye.Y, camera)
        board_rms = _chain_rms(views, A_list, handeye.X, Y_new, camera)
        moved_camera, moved_board = camera_rms <= board_rms, board_rms < camera_rms
    if moved_camera:
        result.diagnosis = (f"camera moved {_describe(result.camera_change)} on the flange: recalibrate hand-eye")
    elif moved_board:
        result.diagnosis = (f"board moved {_describe(result.board_change)} on the table, the camera mount holds: "
                            "put the board back or recalibrate hand-eye")
    else:
        result.diagnosis = ("residuals exceed the limits but neither the camera, the board nor the focus moved "
                            "measurably: check the views (blur, glare, a moving robot) and recalibrate")
