"""The cell's static scene in the robot base frame: table, tube rack, tubes and other obstacles; YAML loading.

Scene YAML (all keys optional except where noted; metres and radians, UR controller Base frame):

    robot: ur5                       # ur5 | ur5e
    clearance_m: 0.01                # minimum distance kept between the robot and everything else
    gripper: {body_size_m: [x, y, z], finger_size_m: [x, y, z], opening_m: 0.04, grasp_depth_m: 0.015}
    table: {center_m: [x, y, z], size_m: [x, y, z]}                  # a box; the robot stands on it
    rack: {center_m: [x, y, z], size_m: [x, y, z]}                   # a box; tubes stand in holes in its top
    tubes: {radius_m: 0.008, length_m: 0.1, inserted_m: 0.05, positions_m: [[x, y], ...]}
    obstacles:                                                       # extra boxes, cylinders or spheres
      - {name: post, kind: box, center_m: [x, y, z], size_m: [x, y, z], rotvec_rad: [rx, ry, rz]}
      - {name: bottle, kind: cylinder, center_m: [x, y, z], radius_m: 0.03, length_m: 0.2}
      - {name: ball, kind: sphere, center_m: [x, y, z], radius_m: 0.05}

Every number is checked against its range in calib.limits (centres within +-5 m, sizes, radii and lengths
0.0001..5 m, clearance 0..0.5 m, rotation vectors +-2 pi rad); a value that fits in millimetres is named as such.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property, lru_cache

import numpy as np
from scipy.spatial.transform import Rotation

from calib.errors import InputError
from calib.files import load_mapping
from calib.limits import CLEARANCE_M, ROTATION_RAD, SCENE_COORDINATE_M, SCENE_SIZE_M, Range
from calib.transforms import make_transform
from grasp.kinematics.dh import NOMINAL_MODELS
from grasp.motion.robot_geometry import GripperModel
from grasp.motion.shapes import Shape, box_at, cylinder_at

DEFAULT_CLEARANCE_M = 0.01


@dataclass(frozen=True)
class Tube:
    """An upright tube: axis at (x, y), radius, bottom and top heights (metres, base frame)."""

    name: str
    x: float
    y: float
    radius: float
    bottom_z: float
    top_z: float

    def shape(self) -> Shape:
        """The tube as a cylinder in the base frame (built once per tube: scenes are rebuilt for every planner)."""
        return _tube_cylinder(self)


@lru_cache(maxsize=4096)
def _tube_cylinder(tube: Tube) -> Shape:
    """The cylinder of a tube (shared: shapes are never changed in place)."""
    return cylinder_at(tube.name, (tube.x, tube.y, (tube.bottom_z + tube.top_z) / 2), tube.radius,
                       tube.top_z - tube.bottom_z)


@dataclass(frozen=True)
class Scene:
    """Everything the robot must not touch, plus the robot model name, the clearance and the gripper."""

    robot: str = "ur5"
    clearance_m: float = DEFAULT_CLEARANCE_M
    gripper: GripperModel = field(default_factory=GripperModel)
    table: Shape | None = None
    rack: Shape | None = None
    tubes: tuple = ()
    obstacles: tuple = ()

    def environment(self, without_tube: str | None = None) -> list[Shape]:
        """All static shapes in the base frame, leaving out the tube named `without_tube` (the one held)."""
        shapes = [s for s in (self.table, self.rack) if s is not None]
        shapes += [tube.shape() for tube in self.tubes if tube.name != without_tube]
        return shapes + list(self.obstacles)

    @cached_property
    def tube_columns(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The tubes as arrays: axis positions (n, 2), radii (n,) and [bottom, top] heights (n, 2), metres."""
        return (np.array([[t.x, t.y] for t in self.tubes]).reshape(-1, 2), np.array([t.radius for t in self.tubes]),
                np.array([[t.bottom_z, t.top_z] for t in self.tubes]).reshape(-1, 2))

    def tube(self, name: str) -> Tube:
        """The tube called `name` (ValueError when there is none)."""
        for tube in self.tubes:
            if tube.name == name:
                return tube
        raise ValueError(f"no tube named {name!r} in the scene")


def rack_tubes(rack: Shape, positions_xy, radius=0.008, length=0.10, inserted=0.05) -> tuple:
    """Tubes standing in the rack's top at the given (x, y) positions, `inserted` metres deep."""
    rack_top = rack.T_frame_shape[2, 3] + rack.dims[2] / 2
    return tuple(Tube(f"tube_{i}", float(x), float(y), float(radius), rack_top - inserted, rack_top - inserted + length)
                 for i, (x, y) in enumerate(positions_xy))


def default_scene() -> Scene:
    """The default cell: a table at z = 0 (the robot's mounting face), a 2 x 5 rack at x = 0.45 m and 10 tubes.

    Rack pitch 32 mm along x and 52 mm along y, so that the open fingers fit between the rows; tubes 16 mm wide and
    100 mm long, 50 mm of it in the rack.
    """
    table = box_at("table", (0.30, 0.0, -0.025), (1.4, 1.6, 0.05))
    rack = box_at("rack", (0.45, 0.0, 0.03), (0.20, 0.10, 0.06))
    positions = [(0.45 + 0.032 * column, 0.026 * row) for row in (-1, 1) for column in range(-2, 3)]
    return Scene(table=table, rack=rack, tubes=rack_tubes(rack, positions))


def load_scene(path) -> Scene:
    """Read a scene YAML file (see the module docstring); InputError names the file and the bad key."""
    data = load_mapping(path, "scene file")
    known = {"robot", "clearance_m", "gripper", "table", "rack", "tubes", "obstacles"}
    unknown = sorted(set(data) - known)
    if unknown:
        raise InputError(f"unknown scene key {unknown[0]!r} (known: {', '.join(sorted(known))})", path)
    reader = _Reader(path)
    robot = data.get("robot", "ur5")
    if robot not in NOMINAL_MODELS:
        raise InputError(f"robot must be one of {', '.join(sorted(NOMINAL_MODELS))}, got {robot!r}", path)
    clearance = reader.number(data.get("clearance_m", DEFAULT_CLEARANCE_M), "clearance_m", CLEARANCE_M)
    gripper = reader.gripper(data.get("gripper", {}))
    table = reader.box("table", data["table"]) if data.get("table") is not None else None
    rack = reader.box("rack", data["rack"]) if data.get("rack") is not None else None
    tubes = reader.tubes(data.get("tubes"), rack)
    obstacles = tuple(reader.obstacle(i, entry) for i, entry in enumerate(reader.list_of(data.get("obstacles", []),
                                                                                          "obstacles")))
    return Scene(robot, clearance, gripper, table, rack, tubes, obstacles)


class _Reader:
    """Typed access to the parts of a scene mapping; every failure is an InputError naming the file and key."""

    def __init__(self, path):
        self.path = path

    def fail(self, message):
        """Raise the InputError naming the scene file."""
        raise InputError(message, self.path)

    def mapping(self, value, key) -> dict:
        """value, which must be a mapping."""
        if not isinstance(value, dict):
            self.fail(f"{key} must be a mapping")
        return value

    def list_of(self, value, key) -> list:
        """value, which must be a list."""
        if not isinstance(value, list):
            self.fail(f"{key} must be a list")
        return value

    def number(self, value, key, allowed: Range = SCENE_COORDINATE_M) -> float:
        """value as a float within `allowed` (a coordinate in the base frame, m, by default)."""
        return allowed.check(value, key, self.path)

    def positive(self, value, key, allow_zero=False) -> float:
        """value as a size, radius or length (m) within SCENE_SIZE_M (from 0 with allow_zero)."""
        return self.number(value, key, replace(SCENE_SIZE_M, low=0) if allow_zero else SCENE_SIZE_M)

    def vector(self, value, key, size, allowed: Range = SCENE_COORDINATE_M) -> np.ndarray:
        """value as an array of `size` floats, each within `allowed`."""
        if not isinstance(value, list) or len(value) != size:
            self.fail(f"{key} must be a list of {size} numbers")
        return np.array([self.number(v, key, allowed) for v in value])

    def entry(self, mapping, key, where):
        """mapping[key], which must be present."""
        if key not in mapping:
            self.fail(f"{where} needs {key}")
        return mapping[key]

    def rotation(self, mapping, where) -> np.ndarray:
        """The 3x3 rotation of an optional rotvec_rad entry (identity when absent)."""
        return Rotation.from_rotvec(self.vector(mapping.get("rotvec_rad", [0, 0, 0]), f"{where}.rotvec_rad", 3,
                                                ROTATION_RAD)).as_matrix()

    def box(self, name, value) -> Shape:
        """A box from center_m, size_m and rotvec_rad."""
        value = self.mapping(value, name)
        size = self.vector(self.entry(value, "size_m", name), f"{name}.size_m", 3, SCENE_SIZE_M)
        return box_at(name, self.vector(self.entry(value, "center_m", name), f"{name}.center_m", 3), size,
                      self.rotation(value, name))

    def obstacle(self, index, value) -> Shape:
        """A box, cylinder or sphere obstacle entry."""
        value = self.mapping(value, f"obstacles[{index}]")
        name = str(value.get("name", f"obstacle_{index}"))
        kind = value.get("kind")
        if kind == "box":
            return self.box(name, value)
        center = self.vector(self.entry(value, "center_m", name), f"{name}.center_m", 3)
        radius = self.positive(self.entry(value, "radius_m", name), f"{name}.radius_m")
        if kind == "sphere":
            return Shape(name, "sphere", (radius,), make_transform(np.eye(3), center))
        if kind == "cylinder":
            length = self.positive(self.entry(value, "length_m", name), f"{name}.length_m")
            return cylinder_at(name, center, radius, length, self.rotation(value, name))
        self.fail(f"{name}.kind must be box, cylinder or sphere, got {kind!r}")

    def gripper(self, value) -> GripperModel:
        """The gripper sizes, each defaulting to GripperModel()."""
        value = self.mapping(value, "gripper")
        defaults = GripperModel()
        body = self.vector(value.get("body_size_m", list(defaults.body_size_m)), "gripper.body_size_m", 3,
                           SCENE_SIZE_M)
        finger = self.vector(value.get("finger_size_m", list(defaults.finger_size_m)), "gripper.finger_size_m", 3,
                             SCENE_SIZE_M)
        return GripperModel(tuple(body), tuple(finger),
                            self.positive(value.get("opening_m", defaults.opening_m), "gripper.opening_m"),
                            self.positive(value.get("grasp_depth_m", defaults.grasp_depth_m), "gripper.grasp_depth_m",
                                          allow_zero=True))

    def tubes(self, value, rack) -> tuple:
        """The tubes standing in the rack."""
        if value is None:
            return ()
        value = self.mapping(value, "tubes")
        if rack is None:
            self.fail("tubes need a rack to stand in")
        positions = self.list_of(self.entry(value, "positions_m", "tubes"), "tubes.positions_m")
        xy = [self.vector(p, "tubes.positions_m[]", 2) for p in positions]
        return rack_tubes(rack, xy, self.positive(value.get("radius_m", 0.008), "tubes.radius_m"),
                          self.positive(value.get("length_m", 0.10), "tubes.length_m"),
                          self.positive(value.get("inserted_m", 0.05), "tubes.inserted_m", allow_zero=True))
