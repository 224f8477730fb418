"""Argument types for the command line: one per kind of number, each refusing bad values with one clear line.

Every numeric option of `calib` and `grasp` goes through one of these (argparse `type=`) with its range from
`calib.limits`, so `--jobs -3`, `--timeout 1e12` or `--square 20` (millimetres) exit 2 with `error: argument
--square: must be in 0.001..0.5 m, got '20' (looks like millimetres; the unit is m)` before any work starts. Vectors
(joint angles, poses) have one syntax everywhere: comma-separated numbers, e.g. `--joints 0,-1.57,1.57,-1.57,-1.57,0`,
each component with its own range.
"""

from __future__ import annotations

import argparse
import math
import re
import sys

from calib.limits import IMAGE_SIDE_PX, JOINT_RAD, PORT, POSITION_M, PROBABILITY, ROTATION_RAD, VIEWS, Range

# argparse takes "-1.57,0,..." for an option unless it looks like a negative number: also let comma vectors through
NEGATIVE_NUMBER = re.compile(r"^-\d+$|^-\d*\.\d+$|^-[\d.][-+\d.eE]*(,[-+\d.eE]*)*$")


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line on stderr (`error: argument --x: cause`) and exit 2."""

    def __init__(self, *args, **kwargs):
        """Same arguments as ArgumentParser; comma vectors with a leading minus are values, not options."""
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = NEGATIVE_NUMBER

    def error(self, message):
        """Print `prog: error: message` as one line (the usage is in --help) and exit 2."""
        print(f"error: {self.prog}: {' '.join(message.split())} (see {self.prog} --help)", file=sys.stderr)
        sys.exit(2)


def _number(text: str) -> float:
    try:
        value = float(text)
    except (TypeError, ValueError):
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    return value


def _integer(text: str) -> int:
    try:
        return int(text)
    except (TypeError, ValueError):
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None


def bounded(allowed: Range):
    """A type for a number (an integer when `allowed.integer`) in the closed range `allowed` (see calib.limits);
    the error names the range and, for a value that would fit in millimetres or degrees instead, that unit."""

    def parse(text: str):
        value = _integer(text) if allowed.integer else _number(text)
        cause = allowed.problem(value, repr(text))
        if cause:
            raise argparse.ArgumentTypeError(cause)
        return value

    parse.__name__ = f"number in {allowed.text()}"
    parse.allowed = allowed
    return parse


def view_count(text: str) -> str:
    """`auto` or an integer in limits.VIEWS (how many views a pick may take), as text."""
    if text == "auto":
        return text
    value = _integer(text)
    if VIEWS.problem(value):
        raise argparse.ArgumentTypeError(f"must be auto or an integer in {VIEWS.text()}, got {text!r}")
    return str(value)


view_count.allowed = VIEWS


def image_size(text: str) -> tuple[int, int]:
    """`WIDTHxHEIGHT` in px, each side in IMAGE_SIDE_PX and at most image_limits.MAX_PIXELS in all."""
    from calib.image_limits import MAX_PIXELS

    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be WIDTHxHEIGHT in px, e.g. 640x480, got {text!r}") from None
    if IMAGE_SIDE_PX.problem(width) or IMAGE_SIDE_PX.problem(height):
        raise argparse.ArgumentTypeError(f"each side must be in {IMAGE_SIDE_PX.text()}, got {text!r}")
    if width * height > MAX_PIXELS:
        raise argparse.ArgumentTypeError(f"must be at most {MAX_PIXELS / 1e6:g} megapixels, got {text!r}")
    return width, height


def vector(ranges: tuple[Range, ...], names: tuple[str, ...]):
    """A type for len(ranges) comma-separated finite numbers, e.g. 0,-1.57,1.57, the i-th in ranges[i] (returned as
    a list of floats); an out-of-range component is named by `names` in the error."""

    def parse(text: str) -> list[float]:
        parts = [part for part in text.replace(" ", ",").split(",") if part]
        try:
            values = [float(part) for part in parts]
        except ValueError:
            values = []
        if len(values) != len(ranges) or not all(math.isfinite(v) for v in values):
            raise argparse.ArgumentTypeError(f"needs {len(ranges)} comma-separated finite numbers, got {text!r}")
        for name, part, value, allowed in zip(names, parts, values, ranges):
            cause = allowed.problem(value, repr(part))
            if cause:
                raise argparse.ArgumentTypeError(f"{name} {cause}")
        return values

    parse.__name__ = f"{len(ranges)}-vector"
    parse.ranges = ranges
    return parse


joints = vector((JOINT_RAD,) * 6, tuple(f"joint {i}" for i in range(6)))  # joint angles (rad), 0-based as the envelope
pose = vector((POSITION_M,) * 3 + (ROTATION_RAD,) * 3, ("x", "y", "z", "rx", "ry", "rz"))  # m, rotation vector in rad
probability = bounded(PROBABILITY)
port = bounded(PORT)


def _path_type(check, text: str) -> str:
    from calib.errors import InputError

    try:
        return str(check(text, None))
    except InputError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def output_file(text: str) -> str:
    """A file we will write: not a directory, its folder writable (checked now, before any work)."""
    from calib.files import check_output_file

    return _path_type(check_output_file, text)


def output_folder(text: str) -> str:
    """A folder we will write into: not a file, writable (checked now, before any work)."""
    from calib.files import check_output_folder

    return _path_type(check_output_folder, text)
