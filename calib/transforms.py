"""Rigid transforms in the project's convention: T_a_b (4x4) is the pose of b in frame a, mapping b-coords into a.

Rotations go through scipy's Rotation. UR poses are [x, y, z, rx, ry, rz] in metres with a rotation vector (rad).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

ORTHONORMAL_TOLERANCE = 1e-6


def make_transform(R, t) -> np.ndarray:
    """A 4x4 homogeneous transform from a 3x3 rotation and a translation (metres)."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.ravel(t)
    return T


def invert(T) -> np.ndarray:
    """The inverse of a rigid transform: T_b_a from T_a_b."""
    R, t = T[:3, :3], T[:3, 3]
    return make_transform(R.T, -R.T @ t)


def from_ur_pose(pose) -> np.ndarray:
    """4x4 from a UR pose [x, y, z, rx, ry, rz] (metres, rotation vector in radians)."""
    pose = np.asarray(pose, dtype=np.float64)
    return make_transform(Rotation.from_rotvec(pose[3:]).as_matrix(), pose[:3])


def to_ur_pose(T) -> np.ndarray:
    """UR pose [x, y, z, rx, ry, rz] from a 4x4."""
    return np.concatenate([T[:3, 3], Rotation.from_matrix(T[:3, :3]).as_rotvec()])


def from_quaternion(position, quaternion_xyzw) -> np.ndarray:
    """4x4 from a position (metres) and a unit quaternion (x, y, z, w)."""
    return make_transform(Rotation.from_quat(np.asarray(quaternion_xyzw, dtype=np.float64)).as_matrix(), position)


def quaternion_xyzw(T) -> np.ndarray:
    """The rotation of T as a unit quaternion (x, y, z, w) with w >= 0."""
    q = Rotation.from_matrix(T[:3, :3]).as_quat()
    return q if q[3] >= 0 else -q


def from_rvec_tvec(rvec, tvec) -> np.ndarray:
    """4x4 from OpenCV's (rvec, tvec) pair."""
    return make_transform(Rotation.from_rotvec(np.ravel(rvec)).as_matrix(), tvec)


def to_rvec_tvec(T) -> tuple[np.ndarray, np.ndarray]:
    """OpenCV's (rvec, tvec) pair from a 4x4."""
    return Rotation.from_matrix(T[:3, :3]).as_rotvec(), T[:3, 3].copy()


def rotation_angle_rad(R) -> float:
    """The angle (radians, 0..pi) of a rotation matrix."""
    return float(np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)))


def transform_distance(T_a, T_b) -> tuple[float, float]:
    """(translation distance in metres, rotation angle in radians) between two poses of the same frame."""
    delta = invert(T_a) @ T_b
    return float(np.linalg.norm(T_a[:3, 3] - T_b[:3, 3])), rotation_angle_rad(delta[:3, :3])


def orthonormality_error(R) -> float:
    """max |R^T R - I| plus |det R - 1|: zero for a proper rotation."""
    R = np.asarray(R, dtype=np.float64)
    return float(np.abs(R.T @ R - np.eye(3)).max() + abs(np.linalg.det(R) - 1.0))


def mean_transform(transforms) -> np.ndarray:
    """The chordal mean of rotations (scipy) and the arithmetic mean of translations."""
    transforms = np.asarray(transforms)
    mean_R = Rotation.from_matrix(transforms[:, :3, :3]).mean().as_matrix()
    return make_transform(mean_R, transforms[:, :3, 3].mean(axis=0))


def nested_list(T, digits=12) -> list:
    """A matrix as nested Python float lists (for YAML), rounded to `digits` decimals."""
    return [[round(float(v), digits) for v in row] for row in np.asarray(T)]
