"""The cell's fixed furniture the executor must know: the source rack the tubes stand in and the destination rack
with its slots. Read from a layout YAML file or, in the simulated cell, from its world control port.

Layout YAML (metres, base frame; `T_base_rack` places the centre of the rack's top face, z up):

    racks:
      source:      {T_base_rack: 4x4, size_m: [x, y, z], depth_m: 0.04, rows: 5, cols: 10, pitch_m: 0.02}
      destination: {T_base_rack: 4x4, size_m: [x, y, z], depth_m: 0.04, rows: 2, cols: 5, pitch_m: 0.024}

Optional per rack: `hole_radius_m` (round holes) or `hole_side_m` (square ones; half of it is taken), and
`tube_radius_range_m: [min, max]`, the outer radii of the tubes it holds: the tube finder searches the source
rack's holes with them (grasp.tubes.rack.RackDescription's defaults otherwise).

Every number is checked against its range in calib.limits (pitch 0.005..0.2 m, 1..100 rows and columns, radii
0.0005..0.1 m, sizes and depth 0.001..2 m, T_base_rack a rigid transform within 2 m of the base).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib.errors import InputError
from calib.files import load_mapping
from calib.limits import POSITION_M, RACK_SIZE_M
from grasp.motion.shapes import Shape, box_at
from grasp.tubes.rack import RackDescription, rack_fields

RACK_ROLES = ("source", "destination")


@dataclass(frozen=True)
class RackLayout:
    """A rack: its top-face pose (4x4), box size (m), hole depth (m), its rows x cols grid of holes, and for the
    tube finder the holes' radius (m) and the outer radii of its tubes (m), when known."""

    name: str
    T_base_rack: np.ndarray
    size_m: np.ndarray
    depth_m: float
    rows: int
    cols: int
    pitch_m: float
    hole_radius_m: float | None = None
    tube_radius_range_m: tuple | None = None

    def description(self) -> RackDescription:
        """The rack as the tube finder describes it (its defaults for what the layout leaves out)."""
        default = RackDescription()
        hole = self.hole_radius_m if self.hole_radius_m is not None else min(default.hole_radius_m,
                                                                             0.45 * self.pitch_m)
        radii = self.tube_radius_range_m or (default.tube_radius_m[0], min(default.tube_radius_m[1], hole))
        return RackDescription(self.pitch_m, self.rows, self.cols, hole, tuple(radii), default.max_tilt_deg)

    @property
    def top_z(self) -> float:
        """Height of the top face (m)."""
        return float(self.T_base_rack[2, 3])

    @property
    def yaw_rad(self) -> float:
        """The rack's turn about the vertical (rad)."""
        return float(np.arctan2(self.T_base_rack[1, 0], self.T_base_rack[0, 0]))

    def box(self) -> Shape:
        """The rack as a collision box in the base frame."""
        centre = self.T_base_rack @ np.array([0.0, 0.0, -self.size_m[2] / 2, 1.0])
        return box_at(self.name, centre[:3], self.size_m, self.T_base_rack[:3, :3])

    def check_slot(self, row: int, col: int) -> None:
        """InputError unless (row, col) is a hole of this rack."""
        if not (0 <= row < self.rows and 0 <= col < self.cols):
            raise InputError(f"slot {row},{col} is outside the {self.rows} x {self.cols} {self.name} rack")

    def slot_top(self, row: int, col: int) -> np.ndarray:
        """The centre of the opening of hole (row, col) in the base frame (m)."""
        self.check_slot(row, col)
        local = np.array([(col - (self.cols - 1) / 2) * self.pitch_m, (row - (self.rows - 1) / 2) * self.pitch_m,
                          0.0, 1.0])
        return (self.T_base_rack @ local)[:3]


@dataclass(frozen=True)
class CellLayout:
    """The source and destination racks."""

    source: RackLayout
    destination: RackLayout


def parse_slot(text: str) -> tuple[int, int]:
    """'ROW,COL' (0-based, neither negative) -> (row, col); InputError names --place."""
    try:
        row, col = (int(v) for v in str(text).split(","))
    except ValueError:
        raise InputError(f"--place must be ROW,COL of the destination rack (0-based), got {text!r}") from None
    if row < 0 or col < 0:
        raise InputError(f"argument --place: rows and columns count from 0 (the first slot is 0,0), got {text!r}")
    return row, col


RACK_KEYS = "T_base_rack, size_m, depth_m, rows, cols, pitch_m"


def _rack_numbers(entry: dict, key: str, shape: tuple, form: str, name: str, where) -> np.ndarray:
    """entry[key] as finite float64 numbers of `shape`; one-line InputError naming the rack, the key and the form
    expected (`form`) when it is missing or anything else (no Python object or exception dump)."""
    if key not in entry:
        raise InputError(f"rack {name!r} lacks {key} ({form}; a rack needs {RACK_KEYS})", where)
    try:
        values = np.asarray(entry[key], dtype=np.float64)
    except (TypeError, ValueError):
        values = None
    if values is None or values.shape != shape or not np.all(np.isfinite(values)):
        raise InputError(f"rack {name!r}: {key} must be {form}", where)
    return values


def _rack(name: str, entry: dict, where) -> RackLayout:
    """One rack from a mapping with T_base_rack, size_m, depth_m, rows, cols, pitch_m: the grid fields as
    grasp.tubes.rack.rack_fields checks them, the pose a rigid transform within reach (calib.limits.POSITION_M),
    the box sides and the hole depth within RACK_SIZE_M."""
    if not isinstance(entry, dict):
        raise InputError(f"rack {name!r} must be a mapping ({RACK_KEYS}), got {type(entry).__name__}", where)
    prefix = f"rack {name!r} "
    fields = rack_fields(entry, where, prefix)
    T = _rack_numbers(entry, "T_base_rack", (4, 4), "a 4x4 matrix: 4 rows of 4 finite numbers", name, where)
    size = _rack_numbers(entry, "size_m", (3,), "[x, y, z]: 3 finite numbers in metres", name, where)
    R = T[:3, :3]
    if not (np.allclose(R @ R.T, np.eye(3), atol=1e-3) and np.linalg.det(R) > 0 and np.allclose(T[3], [0, 0, 0, 1])):
        raise InputError(f"rack {name!r}: T_base_rack is not a rigid transform (a rotation to 1e-3, last row "
                         f"0 0 0 1)", where)
    for axis, value in zip("xyz", T[:3, 3]):
        POSITION_M.check(float(value), f"{prefix}T_base_rack translation {axis}", where)
    for value in size:
        RACK_SIZE_M.check(float(value), f"{prefix}size_m", where)
    depth = RACK_SIZE_M.check(entry.get("depth_m"), f"{prefix}depth_m", where)
    return RackLayout(name, T, size, depth, fields["rows"], fields["cols"], fields["pitch_m"],
                      fields.get("hole_radius_m"), fields.get("tube_radius_range_m"))


def layout_from_mapping(racks: dict, where=None) -> CellLayout:
    """A CellLayout from {"source": {...}, "destination": {...}} (the layout file's `racks`)."""
    if not isinstance(racks, dict) or any(role not in racks for role in RACK_ROLES):
        raise InputError("the layout needs racks: source and destination", where)
    return CellLayout(*(_rack(role, racks[role], where) for role in RACK_ROLES))


def read_layout(path) -> CellLayout:
    """Read a layout YAML file (see the module docstring)."""
    return layout_from_mapping(load_mapping(path, "layout file").get("racks"), path)


def layout_from_world(world: dict) -> CellLayout:
    """The layout from the simulated cell's `world` reply (racks named source and destination)."""
    return layout_from_mapping({rack["name"]: rack for rack in world["racks"]}, "the simulated cell's world port")
