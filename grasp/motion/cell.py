"""The collision world of the cell: the arm, the gripper (open, closed, or holding a tube) and the scene.

Checkers are cached by their content (DH table, robot parts, scene shapes, clearance, ignored pairs): an executor
plans the approach, the place and a retry in the same rack scene, and building a checker (about 8 ms) would
otherwise be repeated for each.
"""

from __future__ import annotations

from collections import OrderedDict

from grasp.kinematics.dh import NOMINAL_MODELS, DHParameters
from grasp.motion.collision import CollisionChecker
from grasp.motion.robot_geometry import RobotPart, arm_parts
from grasp.motion.scene import Scene
from grasp.motion.shapes import Shape

# The base stands on the table and the shoulder only turns about the vertical axis above it: neither can change
# its distance to the table, so these pairs are not checked.
TABLE_FIXED_PARTS = ("base", "shoulder")
CACHED_CHECKERS = 32
_cache: OrderedDict = OrderedDict()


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
    environment = scene.environment(without_tube=held_tube)
    clearance = scene.clearance_m if clearance_m is None else clearance_m
    key = (dh.name, *(getattr(dh, k).tobytes() for k in ("d", "a", "alpha", "theta_offset")),
           tuple((part.link, _shape_key(part.shape)) for part in parts), tuple(map(_shape_key, environment)),
           float(clearance), frozenset(frozenset(pair) for pair in ignored))
    checker = _cache.pop(key, None) or CollisionChecker(dh, parts, environment, clearance, ignored)
    _cache[key] = checker
    while len(_cache) > CACHED_CHECKERS:
        _cache.popitem(last=False)
    return checker


def clear_checker_cache() -> None:
    """Forget every cached checker (a benchmark's cold start)."""
    _cache.clear()


def _shape_key(shape: Shape) -> tuple:
    """A hashable description of a shape's name, kind, size and pose."""
    return shape.name, shape.kind, tuple(shape.dims), shape.T_frame_shape.tobytes()
