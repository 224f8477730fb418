"""The collision world of the cell: the arm, the gripper (open, closed, or holding a tube) and the scene."""

from __future__ import annotations

from grasp.kinematics.dh import NOMINAL_MODELS, DHParameters
from grasp.motion.collision import CollisionChecker
from grasp.motion.robot_geometry import RobotPart, arm_parts
from grasp.motion.scene import Scene
from grasp.motion.shapes import Shape

# The base stands on the table and the shoulder only turns about the vertical axis above it: neither can change
# its distance to the table, so these pairs are not checked.
TABLE_FIXED_PARTS = ("base", "shoulder")


def cell_checker(scene: Scene, dh: DHParameters | None = None, clearance_m: float | None = None,
                 gripper_gap_m: float | None = None, held: Shape | None = None, held_tube: str | None = None,
                 ignored_pairs=()) -> CollisionChecker:
    """A checker for the scene: the arm of `dh` (default: the scene's nominal robot), the gripper with its fingers
    `gripper_gap_m` apart (default open), and optionally a held shape on the flange (`held`, in the flange frame)
    that replaces the scene tube `held_tube`. Clearance defaults to the scene's (metres)."""
    dh = dh or NOMINAL_MODELS[scene.robot]
    parts = arm_parts(dh) + scene.gripper.parts(gripper_gap_m)
    if held is not None:
        parts.append(RobotPart(6, held))
    ignored = [("table", name) for name in TABLE_FIXED_PARTS] + list(ignored_pairs)
    return CollisionChecker(dh, parts, scene.environment(without_tube=held_tube),
                            scene.clearance_m if clearance_m is None else clearance_m, ignored)
