"""Collision geometry of the arm (capsules in the DH link frames) and of the parallel gripper (boxes on the flange).

Link k's parts live in DH frame k (0 = base, 6 = flange; see grasp.kinematics.dh). Capsule radii are the housings'
outer radii rounded up; the upper arm and forearm sit at their published offsets along the joint-2 axis (the
URDF's shoulder offset and the shoulder offset minus the elbow offset).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib.transforms import make_transform
from grasp.kinematics.dh import DHParameters
from grasp.motion.shapes import Shape, box_at, capsule_between

# (upper-arm offset, forearm offset) along the joint-2 axis, metres.
ARM_OFFSETS = {"ur5": (0.13585, 0.01615), "ur5e": (0.138, 0.007)}
BASE_RADIUS_M = 0.075
SHOULDER_RADIUS_M = 0.06
UPPER_ARM_RADIUS_M = 0.055
WRIST_RADIUS_M = 0.045

# Parts that touch or nearly touch by design in every configuration: never checked against each other.
ALWAYS_TOUCHING = frozenset({frozenset({"base", "upper_arm"}), frozenset({"wrist_1", "wrist_3"})})


@dataclass(frozen=True)
class RobotPart:
    """A collision shape rigidly attached to DH frame `link` (0..6)."""

    link: int
    shape: Shape


def arm_parts(dh: DHParameters) -> list[RobotPart]:
    """The arm's capsules for a UR5 or UR5e DH table (metres)."""
    upper, fore = ARM_OFFSETS[dh.name]
    d1, d4, d5, d6 = dh.d[0], dh.d[3], dh.d[4], dh.d[5]
    a2, a3 = -dh.a[1], -dh.a[2]
    return [
        RobotPart(0, capsule_between("base", (0, 0, 0), (0, 0, d1), BASE_RADIUS_M)),
        RobotPart(1, capsule_between("shoulder", (0, 0, 0), (0, 0, upper), SHOULDER_RADIUS_M)),
        RobotPart(2, capsule_between("upper_arm", (a2, 0, upper), (0, 0, upper), UPPER_ARM_RADIUS_M)),
        RobotPart(2, capsule_between("elbow", (0, 0, fore), (0, 0, upper), UPPER_ARM_RADIUS_M)),
        RobotPart(3, capsule_between("forearm", (a3, 0, fore), (0, 0, fore), WRIST_RADIUS_M)),
        RobotPart(3, capsule_between("wrist_1", (0, 0, fore), (0, 0, d4), WRIST_RADIUS_M)),
        RobotPart(4, capsule_between("wrist_2", (0, 0, 0), (0, 0, d5), WRIST_RADIUS_M)),
        RobotPart(5, capsule_between("wrist_3", (0, 0, 0), (0, 0, d6), WRIST_RADIUS_M)),
    ]


@dataclass(frozen=True)
class GripperModel:
    """A parallel gripper on the flange: a body box and two finger boxes closing along the tool y axis.

    Sizes are (x, y, z) full lengths in metres, z along the flange normal. `opening_m` is the gap between the open
    fingers; the TCP (grasp point) is on the tool z axis `grasp_depth_m` above the fingertips.
    """

    body_size_m: tuple = (0.06, 0.09, 0.11)
    finger_size_m: tuple = (0.02, 0.008, 0.045)
    opening_m: float = 0.04
    grasp_depth_m: float = 0.015

    def T_flange_tcp(self) -> np.ndarray:
        """The grasp point's pose on the flange (4x4): same axes as the flange, on its z axis."""
        return make_transform(np.eye(3), (0.0, 0.0, self.body_size_m[2] + self.finger_size_m[2] - self.grasp_depth_m))

    def parts(self, gap_m: float | None = None) -> list[RobotPart]:
        """Body and fingers on link 6, fingers `gap_m` apart (default: open)."""
        gap = self.opening_m if gap_m is None else gap_m
        body_z = self.body_size_m[2]
        finger_x, finger_y, finger_z = self.finger_size_m
        y = gap / 2 + finger_y / 2
        z = body_z + finger_z / 2
        return [RobotPart(6, box_at("gripper_body", (0, 0, body_z / 2), self.body_size_m)),
                RobotPart(6, box_at("finger_left", (0, y, z), self.finger_size_m)),
                RobotPart(6, box_at("finger_right", (0, -y, z), self.finger_size_m))]
