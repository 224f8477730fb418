"""UR5 (CB3) forward kinematics from UR's published standard-DH table, and a numeric IK for the simulated cell.

Frames: the DH base frame (z up, the URDF `base_link` is this frame turned by pi about z) to the flange (`tool0`),
no TCP offset. Joint angles in radians, lengths in metres.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

UR5_DH_D = np.array([0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823])
UR5_DH_A = np.array([0.0, -0.425, -0.39225, 0.0, 0.0, 0.0])
UR5_DH_ALPHA = np.array([np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0])


def dh_link_transform(theta, d, a, alpha) -> np.ndarray:
    """Standard DH link transform Rz(theta) Tz(d) Tx(a) Rx(alpha)."""
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st], [0, sa, ca, d], [0, 0, 0, 1.0]])


def ur5_forward_kinematics(q) -> np.ndarray:
    """T_base_ee (4x4) of the UR5 flange for joint angles q (6, radians)."""
    T = np.eye(4)
    for theta, d, a, alpha in zip(q, UR5_DH_D, UR5_DH_A, UR5_DH_ALPHA):
        T = T @ dh_link_transform(theta, d, a, alpha)
    return T


def _pose_error(q, T_target):
    T = ur5_forward_kinematics(q)
    rotation_error = Rotation.from_matrix(T_target[:3, :3].T @ T[:3, :3]).as_rotvec()
    return np.concatenate([T[:3, 3] - T_target[:3, 3], 0.3 * rotation_error])


def ur5_numeric_ik(T_base_ee, seeds, tolerance_m=1e-9):
    """Joint angles (radians) reaching T_base_ee from the first seed that converges, or None when unreachable.

    Least squares on position and rotation-vector error; joint limits +-2 pi. Used by the simulated cell to keep
    only reachable poses; the robot's own IK lives with the motion code.
    """
    for seed in seeds:
        fit = least_squares(_pose_error, np.asarray(seed, dtype=float), args=(T_base_ee,),
                            bounds=(-2 * np.pi, 2 * np.pi), xtol=1e-14, ftol=1e-14, gtol=1e-14)
        if np.abs(fit.fun).max() < tolerance_m:
            return fit.x
    return None
