"""UR5 (CB3) kinematics for the simulated cell: the product's DH model (grasp.kinematics) and a numeric IK.

Frames: the DH base frame (z up, the URDF `base_link` is this frame turned by pi about z) to the flange (`tool0`),
no TCP offset. Joint angles in radians, lengths in metres. The DH table lives in grasp.kinematics.dh; the names
below re-export it for the simulators.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from grasp.kinematics.dh import UR5, dh_transform, flange_pose

UR5_DH_D = UR5.d
UR5_DH_A = UR5.a
UR5_DH_ALPHA = UR5.alpha
dh_link_transform = dh_transform


def ur5_forward_kinematics(q) -> np.ndarray:
    """T_base_ee (4x4) of the UR5 flange for joint angles q (6, radians)."""
    return flange_pose(UR5, q)


def _pose_error(q, T_target):
    """Position error (m) and 0.3 x rotation-vector error (rad) of the flange at q."""
    T = ur5_forward_kinematics(q)
    rotation_error = Rotation.from_matrix(T_target[:3, :3].T @ T[:3, :3]).as_rotvec()
    return np.concatenate([T[:3, 3] - T_target[:3, 3], 0.3 * rotation_error])


def ur5_numeric_ik(T_base_ee, seeds, tolerance_m=1e-9):
    """Joint angles (radians) reaching T_base_ee from the first seed that converges, or None when unreachable.

    Least squares on position and rotation-vector error; joint limits +-2 pi. Used by the simulated cell to keep
    only reachable poses; the robot's own IK is grasp.kinematics.URKinematics.
    """
    for seed in seeds:
        fit = least_squares(_pose_error, np.asarray(seed, dtype=float), args=(T_base_ee,),
                            bounds=(-2 * np.pi, 2 * np.pi), xtol=1e-14, ftol=1e-14, gtol=1e-14)
        if np.abs(fit.fun).max() < tolerance_m:
            return fit.x
    return None
