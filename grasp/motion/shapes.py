"""Primitive collision shapes (box, cylinder, capsule, sphere) placed in a frame, and their coal geometries."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import coal
import numpy as np

from calib.transforms import make_transform


@dataclass(frozen=True)
class Shape:
    """A named primitive posed by T_frame_shape (4x4, metres) in its parent frame.

    dims: box (x, y, z) full edge lengths; cylinder (radius, length) along local z; capsule (radius, length between
    the cap centres) along local z; sphere (radius,).
    """

    name: str
    kind: str
    dims: tuple
    T_frame_shape: np.ndarray = field(default_factory=lambda: np.eye(4))

    def coal_geometry(self):
        """The coal collision geometry of this shape (in its own frame)."""
        if self.kind == "box":
            return coal.Box(*self.dims)
        if self.kind == "cylinder":
            return coal.Cylinder(*self.dims)
        if self.kind == "capsule":
            return coal.Capsule(*self.dims)
        if self.kind == "sphere":
            return coal.Sphere(self.dims[0])
        raise ValueError(f"unknown shape kind {self.kind!r}")

    def bounding_radius(self) -> float:
        """Radius (metres) of a sphere about the shape's own origin that contains the shape."""
        if self.kind == "box":
            return 0.5 * float(np.linalg.norm(self.dims))
        if self.kind == "cylinder":
            return float(np.hypot(self.dims[0], self.dims[1] / 2))
        if self.kind == "capsule":
            return float(self.dims[0] + self.dims[1] / 2)
        return float(self.dims[0])

    @cached_property
    def box_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lowest, highest) corner (metres) of the axis-aligned box in the parent frame that contains the shape
        (computed once per shape: shapes are never changed in place)."""
        R, centre = self.T_frame_shape[:3, :3], self.T_frame_shape[:3, 3]
        if self.kind == "box":
            half = np.abs(R) @ (np.asarray(self.dims) / 2)
        elif self.kind in ("cylinder", "capsule"):
            radius, length = self.dims
            axis = np.abs(R[:, 2])
            half = axis * length / 2 + radius * (np.sqrt(np.clip(1.0 - axis ** 2, 0.0, 1.0))
                                                 if self.kind == "cylinder" else 1.0)
        else:
            half = np.full(3, float(self.dims[0]))
        return centre - half, centre + half

    def reach(self) -> float:
        """Largest distance (metres) from the parent frame's origin to any point of the shape (an upper bound)."""
        return float(np.linalg.norm(self.T_frame_shape[:3, 3])) + self.bounding_radius()

    def moved(self, T_new_frame) -> "Shape":
        """The same shape expressed in another frame: T_new_frame (4x4) is the old frame's pose in the new one."""
        return Shape(self.name, self.kind, self.dims, np.asarray(T_new_frame) @ self.T_frame_shape)


def capsule_between(name: str, start, end, radius: float) -> Shape:
    """A capsule whose cap centres are the points `start` and `end` (metres, parent frame)."""
    start, end = np.asarray(start, dtype=np.float64), np.asarray(end, dtype=np.float64)
    axis = end - start
    length = float(np.linalg.norm(axis))
    z = axis / length
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    R = np.column_stack([x, np.cross(z, x), z])
    return Shape(name, "capsule", (float(radius), length), make_transform(R, (start + end) / 2))


def box_at(name: str, center, size, R=None) -> Shape:
    """A box of full edge lengths `size` (metres) centred at `center`, turned by R (3x3, default identity)."""
    return Shape(name, "box", tuple(float(v) for v in size), make_transform(np.eye(3) if R is None else R, center))


def cylinder_at(name: str, center, radius: float, length: float, R=None) -> Shape:
    """A cylinder (radius, length in metres) centred at `center` with its axis along R's z (default: vertical)."""
    return Shape(name, "cylinder", (float(radius), float(length)),
                 make_transform(np.eye(3) if R is None else R, center))
