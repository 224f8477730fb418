"""Straight-line Cartesian TCP motions as joint waypoints: IK along the line, continuity checked, and the line
deviation of any joint-space curve through them measured with the forward kinematics."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from grasp.kinematics.ur_kinematics import URKinematics

LINE_STEP_M = 0.005
MAX_JOINT_STEP_RAD = 0.1


class LineFailed(RuntimeError):
    """No continuous IK along the line (unreachable pose or a branch switch)."""


def interpolate_poses(T_from, T_to, count: int) -> np.ndarray:
    """`count` + 1 poses from T_from to T_to: positions linear, rotations by slerp, both ends included."""
    fractions = np.linspace(0.0, 1.0, count + 1)
    rotations = Slerp([0.0, 1.0], Rotation.from_matrix([T_from[:3, :3], T_to[:3, :3]]))(fractions).as_matrix()
    poses = np.tile(np.eye(4), (count + 1, 1, 1))
    poses[:, :3, :3] = rotations
    poses[:, :3, 3] = T_from[:3, 3] + fractions[:, None] * (T_to[:3, 3] - T_from[:3, 3])
    return poses


def line_waypoints(kinematics: URKinematics, T_from, T_to, q_from, step_m: float = LINE_STEP_M,
                   max_joint_step_rad: float = MAX_JOINT_STEP_RAD, step_rad: float | None = None) -> np.ndarray:
    """Joint waypoints (n, 6) for the TCP going straight from T_from to T_to, starting at q_from (which must reach
    T_from), one every `step_m` (and, when given, at least one every `step_rad` of TCP rotation); each IK
    solution is the one nearest the previous. Raises LineFailed."""
    length = float(np.linalg.norm(T_to[:3, 3] - T_from[:3, 3]))
    count = int(np.ceil(length / step_m))
    if step_rad is not None:
        angle = Rotation.from_matrix(T_to[:3, :3] @ T_from[:3, :3].T).magnitude()
        count = max(count, int(np.ceil(angle / step_rad)))
    return pose_waypoints(kinematics, interpolate_poses(T_from, T_to, max(1, count)), q_from, max_joint_step_rad)


def pose_waypoints(kinematics: URKinematics, poses, q_from, max_joint_step_rad: float = MAX_JOINT_STEP_RAD) -> np.ndarray:
    """Joint waypoints (n, 6) through a dense sequence of TCP poses (n, 4, 4), the first reached by q_from; each
    IK solution is the one nearest the previous, and no joint may step more than `max_joint_step_rad`.
    Raises LineFailed."""
    waypoints = [np.asarray(q_from, dtype=np.float64)]
    for T in poses[1:]:
        q = kinematics.ik_continuing(T, waypoints[-1])
        if q is None:
            raise LineFailed(f"no IK solution at TCP position {np.round(T[:3, 3], 4).tolist()} m")
        if np.abs(q - waypoints[-1]).max() > max_joint_step_rad:
            raise LineFailed(f"the IK branch changes near TCP position {np.round(T[:3, 3], 4).tolist()} m")
        waypoints.append(q)
    return np.array(waypoints)


def line_deviation_m(kinematics: URKinematics, joint_positions, T_from, T_to) -> float:
    """Largest distance (m) of the TCP, at the given joint positions (n, 6), from the segment T_from -> T_to."""
    p = kinematics.forward(np.asarray(joint_positions))[:, :3, 3]
    a, b = T_from[:3, 3], T_to[:3, 3]
    direction = b - a
    t = np.clip((p - a) @ direction / float(direction @ direction), 0.0, 1.0)
    return float(np.linalg.norm(p - (a + t[:, None] * direction), axis=1).max())
