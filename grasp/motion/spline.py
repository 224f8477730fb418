"""Cubic non-uniform B-spline through joint-space waypoints (scipy), and its joint-speed bounds per knot span.

Waypoint parameters are cumulative |q_{i+1} - q_i| ** alpha: alpha = 1 is chord length, alpha = 0.5 centripetal
(which keeps the curve from looping at sharp corners). The spline interpolates every waypoint exactly with natural
end conditions (zero second derivative): its end tangents are non-zero, so the path is regular for TOPP, and the
trajectory still starts and ends at rest because TOPP starts and ends at zero path speed. `JointSpline` is also a
path for `CollisionChecker.check_path`: per span, the first derivative is a quadratic, so its largest magnitude (at
the span ends or at its vertex) bounds the joint speed.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import make_interp_spline

CHORD_LENGTH, CENTRIPETAL = 1.0, 0.5


def waypoint_parameters(waypoints, alpha: float) -> np.ndarray:
    """Cumulative parameters u_i (starting at 0) for the waypoints (n, 6) with exponent alpha."""
    steps = np.linalg.norm(np.diff(waypoints, axis=0), axis=1) ** alpha
    return np.concatenate([[0.0], np.cumsum(steps)])


class JointSpline:
    """q(u): a cubic B-spline through the waypoints (radians), u in [0, u_end]."""

    def __init__(self, waypoints, alpha: float = CHORD_LENGTH):
        waypoints = np.asarray(waypoints, dtype=np.float64)
        keep = np.concatenate([[True], np.linalg.norm(np.diff(waypoints, axis=0), axis=1) > 1e-12])
        self.waypoints = waypoints[keep]
        if len(self.waypoints) < 2:
            raise ValueError("a spline needs two distinct waypoints")
        self.alpha = float(alpha)
        self.parameters = waypoint_parameters(self.waypoints, self.alpha)
        self.curve = make_interp_spline(self.parameters, self.waypoints, k=3, bc_type="natural")
        self.velocity = self.curve.derivative(1)
        self.acceleration = self.curve.derivative(2)
        self.start, self.end = 0.0, float(self.parameters[-1])
        self._spans, self._span_speed = self._speed_bounds()

    def position(self, u) -> np.ndarray:
        """q(u) (..., 6), radians."""
        return self.curve(u)

    def _speed_bounds(self):
        """(span ends, max |dq/du| per span and joint) from each span's quadratic derivative."""
        knots = np.unique(self.curve.t[(self.curve.t >= self.start) & (self.curve.t <= self.end)])
        a, b = knots[:-1], knots[1:]
        qa, qb = np.abs(self.velocity(a)), np.abs(self.velocity(b))
        # The vertex of each joint's quadratic q'(u) is where q''(u) = 0; q'' is linear on the span.
        dda, ddb = self.acceleration(a), self.acceleration(b)
        with np.errstate(divide="ignore", invalid="ignore"):
            root = a[:, None] + (b - a)[:, None] * dda / (dda - ddb)
        inside = (dda * ddb < 0) & np.isfinite(root)
        vertex = np.zeros_like(qa)
        for joint in range(6):
            rows = np.nonzero(inside[:, joint])[0]
            vertex[rows, joint] = np.abs(self.velocity(root[rows, joint])[:, joint]) if len(rows) else 0.0
        return b, np.maximum(np.maximum(qa, qb), vertex)

    def speed_bound(self, u):
        """(max |dq/du| per joint on the knot span containing u, that span's end)."""
        span = min(int(np.searchsorted(self._spans, u, side="right")), len(self._spans) - 1)
        return self._span_speed[span], float(self._spans[span])
