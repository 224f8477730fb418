"""Refusing or warning about degenerate hand-eye motion, with advice on which poses to add.

AX = XB needs at least two motions (view pairs) that rotate by a useful angle about axes that are not parallel:
the translation of X along a common rotation axis is otherwise unobservable.
- refused: fewer than `MIN_VIEWS` views, no motion rotating more than `MIN_ROTATION_DEG`, or all such motions about
  nearly one axis (largest angle between their axes below `MIN_AXIS_SPREAD_DEG`);
- warned: fewer than `RECOMMENDED_VIEWS` views, largest rotation below `GOOD_ROTATION_DEG`, or axes spread below
  `GOOD_AXIS_SPREAD_DEG`.
"""

from __future__ import annotations

import itertools

import numpy as np
from scipy.spatial.transform import Rotation

from calib.errors import InputError
from calib.transforms import invert, transform_distance

MIN_VIEWS = 3
RECOMMENDED_VIEWS = 10
MIN_ROTATION_DEG = 10.0
GOOD_ROTATION_DEG = 30.0
MIN_AXIS_SPREAD_DEG = 10.0
GOOD_AXIS_SPREAD_DEG = 30.0

SAME_POSE_M, SAME_POSE_RAD = 1e-4, 1e-4  # robot poses closer than 0.1 mm and 0.006 deg are one pose
ADVICE = ("add stations that tilt the camera 20-40 deg about different axes (pitch the flange forward and back, "
          "roll it left and right, and turn it about the optical axis) while keeping the board in view")


def refuse_unmoved_robot(robot: dict, path) -> None:
    """InputError naming the pose file when its poses ({name: T_base_ee}) hold fewer than MIN_VIEWS different
    poses (within SAME_POSE_M / SAME_POSE_RAD) though there are enough views: the robot did not move between them."""
    groups: list[tuple[np.ndarray, list[str]]] = []
    for name, T in robot.items():
        for first, names in groups:
            distance_m, angle_rad = transform_distance(first, T)
            if distance_m < SAME_POSE_M and angle_rad < SAME_POSE_RAD:
                names.append(name)
                break
        else:
            groups.append((T, [name]))
    if len(robot) < MIN_VIEWS or len(groups) >= MIN_VIEWS:
        return
    names = max((names for _, names in groups), key=len)
    raise InputError(f"the robot poses are identical for {len(names)} of the {len(robot)} views ({names[0]}, "
                     f"{names[1]}, ...): the robot did not move between views (or the pose was logged once); "
                     f"hand-eye needs at least {MIN_VIEWS} different poses", path)


def _motions(A_list):
    """Rotation vectors (rad) of every pair's robot motion A_i^-1 A_j."""
    return np.array([Rotation.from_matrix((invert(A_list[i]) @ A_list[j])[:3, :3]).as_rotvec()
                     for i, j in itertools.combinations(range(len(A_list)), 2)])


def _axis_spread_deg(axes) -> float:
    if len(axes) < 2:
        return 0.0
    cosines = np.abs(axes @ axes.T)
    return float(np.degrees(np.arccos(np.clip(cosines.min(), -1.0, 1.0))))


def assess_motion(A_list) -> list[str]:
    """Raise InputError for degenerate motion; return warnings (each with advice) for weak motion."""
    if len(A_list) < MIN_VIEWS:
        raise InputError(f"only {len(A_list)} usable view(s); hand-eye needs at least {MIN_VIEWS}: {ADVICE}")
    rotvecs = _motions(A_list)
    angles = np.degrees(np.linalg.norm(rotvecs, axis=1))
    useful = angles > MIN_ROTATION_DEG
    if not useful.any():
        raise InputError(f"the robot rotates at most {angles.max():.1f} deg between views (need > "
                         f"{MIN_ROTATION_DEG:.0f}): {ADVICE}")
    axes = rotvecs[useful] / np.linalg.norm(rotvecs[useful], axis=1, keepdims=True)
    spread = _axis_spread_deg(axes)
    if spread < MIN_AXIS_SPREAD_DEG:
        raise InputError(f"all rotations are about nearly one axis (spread {spread:.1f} deg); the camera offset "
                         f"along it is unobservable: {ADVICE}")
    warnings = []
    if len(A_list) < RECOMMENDED_VIEWS:
        warnings.append(f"only {len(A_list)} views; {RECOMMENDED_VIEWS}-20 give a robust solve: {ADVICE}")
    if angles.max() < GOOD_ROTATION_DEG:
        warnings.append(f"largest rotation between views is {angles.max():.0f} deg: {ADVICE}")
    if spread < GOOD_AXIS_SPREAD_DEG:
        warnings.append(f"rotation axes spread only {spread:.0f} deg: {ADVICE}")
    return warnings
