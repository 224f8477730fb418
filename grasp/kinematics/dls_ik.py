"""Damped-least-squares (Levenberg-Marquardt style) Jacobian IK for any kinematic model.

A model is anything with `forward(q) -> T_base_tcp (4x4)` and `jacobian(q) -> 6x6 [v; w]` in the base frame: the DH
model (`URKinematics`) or the Fourier-series model (`FourierKinematics`). It refines closed-form solutions, and it
solves on calibrated kinematics, where the closed form is no longer exact.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation


@dataclass(frozen=True)
class DLSResult:
    """q (6, rad), whether both tolerances were met, the final position (m) and rotation (rad) errors, iterations."""

    q: np.ndarray
    converged: bool
    position_error_m: float
    rotation_error_rad: float
    iterations: int


def pose_error(T_current, T_target) -> np.ndarray:
    """The 6-vector [p_target - p (m); rotation vector of R_target R^T (rad)], both in the base frame."""
    rotation = Rotation.from_matrix(T_target[:3, :3] @ T_current[:3, :3].T).as_rotvec()
    return np.concatenate([T_target[:3, 3] - T_current[:3, 3], rotation])


def solve_dls(model, T_target, q_start, limits=None, damping=1e-4, position_tolerance_m=1e-12,
              rotation_tolerance_rad=1e-12, max_iterations=50) -> DLSResult:
    """Iterate dq = J^T (J J^T + lambda^2 I)^-1 e from q_start (rad) towards T_target; clip to `limits` if given.

    lambda starts at `damping` (units of J); a step that does not reduce the error is rejected and lambda grows
    tenfold, an accepted step shrinks it tenfold (never below `damping`), as in Levenberg-Marquardt.
    """
    q = np.array(q_start, dtype=np.float64)
    error = pose_error(model.forward(q), T_target)
    size = float(np.linalg.norm(error))
    lam = damping
    iteration = 0
    while iteration < max_iterations and not _within(error, position_tolerance_m, rotation_tolerance_rad):
        iteration += 1
        J = model.jacobian(q)
        trial = q + J.T @ np.linalg.solve(J @ J.T + lam**2 * np.eye(6), error)
        if limits is not None:
            trial = np.clip(trial, limits.lower, limits.upper)
        trial_error = pose_error(model.forward(trial), T_target)
        trial_size = float(np.linalg.norm(trial_error))
        if trial_size < size:
            q, error, size, lam = trial, trial_error, trial_size, max(lam / 10, damping)
        else:
            lam *= 10
    return DLSResult(q, _within(error, position_tolerance_m, rotation_tolerance_rad),
                     float(np.linalg.norm(error[:3])), float(np.linalg.norm(error[3:])), iteration)


def _within(error, position_tolerance_m, rotation_tolerance_rad) -> bool:
    """True when both parts of the pose error are within their tolerances."""
    return bool(np.linalg.norm(error[:3]) <= position_tolerance_m
                and np.linalg.norm(error[3:]) <= rotation_tolerance_rad)
