"""Joint position limits and the choice of the 2*pi-equivalent joint angles closest to a reference."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

TWO_PI = 2.0 * np.pi


@dataclass(frozen=True)
class JointLimits:
    """Lower and upper joint angle limits (6,) in radians; `full_turn` tells that every joint spans 2*pi or more."""

    lower: np.ndarray
    upper: np.ndarray

    def __post_init__(self):
        lower = np.asarray(self.lower, dtype=np.float64)
        upper = np.asarray(self.upper, dtype=np.float64)
        if lower.shape != (6,) or upper.shape != (6,) or np.any(lower >= upper):
            raise ValueError("joint limits need 6 lower values below 6 upper values")
        object.__setattr__(self, "lower", lower)
        object.__setattr__(self, "upper", upper)
        object.__setattr__(self, "full_turn", bool(np.all(upper - lower >= TWO_PI)))

    def contains(self, q, tolerance=1e-12) -> np.ndarray:
        """True where q (..., 6) lies within the limits (a tolerance in radians absorbs rounding)."""
        q = np.asarray(q)
        return np.all((q >= self.lower - tolerance) & (q <= self.upper + tolerance), axis=-1)


# The controller allows +-360 deg on every joint; the elbow is capped at +-180 deg as planners usually do (it cannot
# turn further without the forearm hitting the upper arm).
UR_JOINT_LIMITS = JointLimits(lower=np.array([-TWO_PI, -TWO_PI, -np.pi, -TWO_PI, -TWO_PI, -TWO_PI]),
                              upper=np.array([TWO_PI, TWO_PI, np.pi, TWO_PI, TWO_PI, TWO_PI]))


def nearest_equivalents(solutions, q_ref, limits: JointLimits):
    """For each solution (n, 6), the 2*pi-equivalent angles closest to q_ref per joint that lie within the limits.

    Returns (candidates (n, 6), valid (n,) bool); a row is invalid when some joint has no equivalent in range.
    """
    solutions = np.atleast_2d(np.asarray(solutions, dtype=np.float64))
    shifted = np.asarray(q_ref, dtype=np.float64) - solutions
    shifted *= 1.0 / TWO_PI
    np.round(shifted, out=shifted)
    shifted *= TWO_PI
    shifted += solutions
    np.subtract(shifted, TWO_PI, out=shifted, where=shifted > limits.upper)
    np.add(shifted, TWO_PI, out=shifted, where=shifted < limits.lower)
    if limits.full_turn:  # every joint spans a full turn: the shifted angle is always inside
        return shifted, np.ones(len(shifted), dtype=bool)
    return shifted, ((shifted >= limits.lower) & (shifted <= limits.upper)).all(axis=1)
