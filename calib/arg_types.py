"""Argument types for the command line: one per kind of number, each refusing bad values with one clear line.

Every numeric option of `calib` and `grasp` goes through one of these (argparse `type=`), so `--jobs -3`,
`--timeout nan` or `--min-confidence 2` exit 2 with `error: argument --jobs: ...` before any work starts. Vectors
(joint angles, poses) have one syntax everywhere: comma-separated numbers, e.g. `--joints 0,-1.57,1.57,-1.57,-1.57,0`.
"""

from __future__ import annotations

import argparse
import math
import re
import sys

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


def _refuse_unless(ok: bool, value, text: str, what: str):
    """`value` when `ok`, else the argparse error `must be {what}, got 'text'`."""
    if not ok:
        raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}")
    return value


def finite(text: str) -> float:
    """Any finite real number (no nan, no inf)."""
    return _number(text)


def positive(text: str) -> float:
    """A finite number > 0 (a length in m, a time in s, a sigma)."""
    value = _number(text)
    return _refuse_unless(value > 0, value, text, "positive")


def non_negative(text: str) -> float:
    """A finite number >= 0 (a clearance in m)."""
    value = _number(text)
    return _refuse_unless(value >= 0, value, text, "non-negative")


def positive_int(text: str) -> int:
    """An integer >= 1 (a count, a number of jobs, a width in px)."""
    value = _integer(text)
    return _refuse_unless(value >= 1, value, text, "a positive integer")


def non_negative_int(text: str) -> int:
    """An integer >= 0 (a random seed, a start index)."""
    value = _integer(text)
    return _refuse_unless(value >= 0, value, text, "a non-negative integer")


seed = non_negative_int


def view_count(text: str) -> str:
    """`auto` or a positive integer (how many views a pick may take), as text."""
    if text == "auto":
        return text
    value = _integer(text)
    return str(_refuse_unless(value >= 1, value, text, "auto or a positive integer"))


def in_range(low: float, high: float, integer: bool = False, unit: str = ""):
    """A type for a number (or integer) in [low, high]; `unit` is named in the error."""
    suffix = f" {unit}" if unit else ""

    def parse(text: str):
        value = _integer(text) if integer else _number(text)
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"must be in {low:g}..{high:g}{suffix}, got {text!r}")
        return value

    parse.__name__ = f"number in {low:g}..{high:g}"
    return parse


probability = in_range(0.0, 1.0)
port = in_range(1, 65535, integer=True)


def vector(count: int):
    """A type for `count` comma-separated finite numbers, e.g. 0,-1.57,1.57 (returned as a list of floats)."""

    def parse(text: str) -> list[float]:
        parts = [part for part in text.replace(" ", ",").split(",") if part]
        try:
            values = [float(part) for part in parts]
        except ValueError:
            values = []
        if len(values) != count or not all(math.isfinite(v) for v in values):
            raise argparse.ArgumentTypeError(f"needs {count} comma-separated finite numbers, got {text!r}")
        return values

    parse.__name__ = f"{count}-vector"
    return parse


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
