"""The ranges numbers may take, one per kind of quantity, for command-line options and file fields alike.

Each `Range` is closed (low..high) and in the unit it names (SI: m, s, rad; px, %, h, mm, deg where the option
says so). A value outside it is refused with the range, and, when the value would fit in a unit users often give
by mistake (millimetres for metres, degrees for radians), that unit is named. The ranges are what the hardware and
its libraries take (UR5 joints +-2 pi rad, ur_rtde's speed caps, OpenCV's board sizes) and what makes sense in a
tube-picking cell; the table in docs/bad-input.md lists them.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

from calib.errors import InputError

MILLIMETRES = ((1e-3, "millimetres"),)  # a value v given in mm is v * 1e-3 m
METRES_FOR_MM = ((1e3, "metres"),)  # a value v given in m is v * 1e3 mm
DEGREES = ((math.pi / 180, "degrees"),)  # a value v given in deg is v * pi / 180 rad
RADIANS_FOR_DEG = ((180 / math.pi, "radians"),)


def _format(value) -> str:
    """A number as people write it: 86400, 0.001, 6.28319, 4294967295 (an integer too large for a float by its
    digits)."""
    if isinstance(value, numbers.Integral):
        return str(value) if abs(value) < 10**16 else f"a {len(str(abs(value)))}-digit integer"
    return str(int(value)) if float(value).is_integer() and abs(value) < 1e7 else f"{value:g}"


@dataclass(frozen=True)
class Range:
    """low..high (inclusive) in `unit`; `integer` for counts; `other_units` the (factor, name) of units a value is
    often given in by mistake (value * factor is the value in `unit`)."""

    low: float
    high: float
    unit: str = ""
    integer: bool = False
    other_units: tuple = ()

    def text(self) -> str:
        """The range as the error lines and the docs write it, e.g. `0.001..0.5 m`."""
        return f"{_format(self.low)}..{_format(self.high)}" + (f" {self.unit}" if self.unit else "")

    def problem(self, value: float, shown: str | None = None) -> str | None:
        """Why a finite `value` (as the user wrote it: `shown`) is outside the range, e.g. `must be in 0.001..0.5 m,
        got 20 (looks like millimetres; the unit is m)`, or None when it is inside."""
        if self.low <= value <= self.high:
            return None
        hint = next((f" (looks like {name}; the unit is {self.unit})" for factor, name in self.other_units
                     if self.low <= value * factor <= self.high), "")
        return f"must be in {self.text()}, got {_format(value) if shown is None else shown}{hint}"

    def check(self, value, key: str, where=None):
        """`value` from a file as a float (int for an integer range); InputError naming `key` and `where` (the
        file) when it is not a finite number in the range."""
        kind = "an integer" if self.integer else "a finite number"
        number_type = numbers.Integral if self.integer else numbers.Real
        if isinstance(value, bool) or not isinstance(value, number_type):
            raise InputError(f"{key} must be {kind} in {self.text()}, got {value!r}", where)
        if not self.integer:
            number = float(value) if abs(value) < 1e300 else math.inf  # a 400-digit integer does not fit a float
            if not math.isfinite(number):
                raise InputError(f"{key} must be {kind} in {self.text()}, got {_format(value)}", where)
            value = number
        cause = self.problem(value)
        if cause:
            raise InputError(f"{key} {cause}", where)
        return int(value) if self.integer else value


# ---- command-line quantities ----
TIMEOUT_S = Range(0.01, 86400, "s")  # up to a day
SHIFT_H = Range(0.01, 8760, "h")  # a verification's validity, up to a year
COUNT = Range(1, 1_000_000, integer=True)  # scenes, cells, epochs, steps, frames
INDEX = Range(0, 1_000_000, integer=True)  # the first frame's index
SEED = Range(0, 2**32 - 1, integer=True)  # what numpy's and Python's generators take
JOBS = Range(1, 256, integer=True)  # threads or processes
SAMPLES_PER_PIXEL = Range(1, 65536, integer=True)
VIEWS = Range(1, 64, integer=True)  # camera poses per scene or per pick
BATCH = Range(1, 1024, integer=True)
NETWORK_WIDTH = Range(1, 256, integer=True)  # channels of the cue network's first level
IMAGE_SIDE_PX = Range(32, 8192, "px", integer=True)
SOLVE_WIDTH_PX = Range(32, 4096, "px", integer=True)
PROBABILITY = Range(0, 1)
PORT = Range(1, 65535, integer=True)
WORKING_DISTANCE_M = Range(0.05, 5, "m", other_units=MILLIMETRES)
STANDOFF_M = Range(0.1, 2.0, "m", other_units=MILLIMETRES)  # camera to board at a capture station
TILT_DEG = Range(20, 60, "deg", other_units=RADIANS_FOR_DEG)
STATIONS = Range(3, 200, integer=True)
CLEARANCE_M = Range(0, 0.5, "m", other_units=MILLIMETRES)
ROBOT_SIGMA_MM = Range(0.001, 50, "mm", other_units=METRES_FOR_MM)
ROBOT_SIGMA_DEG = Range(0.0001, 5, "deg", other_units=RADIANS_FOR_DEG)
PIXEL_SIGMA_PX = Range(0.01, 20, "px")
MOVE_SPEED = Range(0.001, math.pi, "rad/s or m/s")  # UR5 joints 180 deg/s; the envelope caps each kind further
MOVE_ACCELERATION = Range(0.001, 150, "rad/s^2 or m/s^2")  # ur_rtde's TCP cap; the envelope caps further
GRIPPER_POSITION = Range(0, 1000, "per mille", integer=True)
GRIPPER_FORCE = Range(20, 100, "%", integer=True)
GRIPPER_SPEED = Range(1, 100, "%", integer=True)
JOINT_RAD = Range(-2 * math.pi, 2 * math.pi, "rad", other_units=DEGREES)
POSITION_M = Range(-2, 2, "m", other_units=MILLIMETRES)  # a pose's translation: the UR5 reaches 0.85 m
ROTATION_RAD = Range(-2 * math.pi, 2 * math.pi, "rad", other_units=DEGREES)  # a rotation vector's components

# ---- file fields ----
BOARD_FEATURE_M = Range(0.001, 0.5, "m", other_units=MILLIMETRES)  # a square, marker or tag side
BOARD_CORNERS = Range(1, 100, integer=True)  # inner corners, squares or tags along a side (each type its minimum)
RACK_PITCH_M = Range(0.005, 0.2, "m", other_units=MILLIMETRES)
RACK_HOLES = Range(1, 100, integer=True)  # rows or columns
TUBE_RADIUS_M = Range(0.0005, 0.1, "m", other_units=MILLIMETRES)  # a hole's or a tube's radius
RACK_SIZE_M = Range(0.001, 2, "m", other_units=MILLIMETRES)  # a rack's box sides and hole depth
TUBE_TILT_DEG = Range(0, 44, "deg", other_units=RADIANS_FOR_DEG)
SCENE_COORDINATE_M = Range(-5, 5, "m", other_units=MILLIMETRES)  # a scene's centres, base frame
SCENE_SIZE_M = Range(0.0001, 5, "m", other_units=MILLIMETRES)  # a scene's sizes, radii, lengths
