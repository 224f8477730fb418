"""Time-optimal time parameterization (TOPP-RA, via toppra) of a joint spline, and its servoJ sample stream.

toppra maximises the path speed under the joint velocity and acceleration limits at its grid points (first-order
interpolation discretisation). Between grid points the acceleration can overshoot by a few per cent, so the result
is checked on a dense grid inside every interval and, if any ratio exceeds 1, uniformly slowed by the smallest
factor that brings both velocity and acceleration back within the limits. The returned trajectory therefore
respects the limits exactly at every checked instant; finite differences of the samples stay within 2 %.
"""

from __future__ import annotations

import functools
import logging
from dataclasses import dataclass

import numpy as np
import toppra
import toppra.algorithm
import toppra.constraint

from grasp.motion.spline import JointSpline

logging.getLogger("toppra").setLevel(logging.ERROR)

CHECK_POINTS_PER_INTERVAL = 11
# UR: 180 deg/s on every joint; no published joint acceleration limit, so URScript's movej default (1.4 rad/s^2).
UR_VELOCITY_RAD_S = np.pi
UR_ACCELERATION_RAD_S2 = 1.4
CONTROL_RATE_HZ = {"ur5": 125.0, "ur5e": 500.0}


class TimingFailed(RuntimeError):
    """toppra found no parameterization (for example a path that leaves the limits' reachable set)."""


@dataclass(frozen=True)
class MotionLimits:
    """Joint velocity (rad/s) and acceleration (rad/s^2) limits, 6 each, and the controller's servo rate (Hz)."""

    velocity: np.ndarray
    acceleration: np.ndarray
    rate_hz: float

    @classmethod
    def for_robot(cls, robot: str, velocity=UR_VELOCITY_RAD_S, acceleration=UR_ACCELERATION_RAD_S2):
        """The limits used for `robot` ("ur5": 125 Hz CB3, "ur5e": 500 Hz), same value on every joint by default."""
        return cls(np.broadcast_to(np.asarray(velocity, dtype=np.float64), (6,)).copy(),
                   np.broadcast_to(np.asarray(acceleration, dtype=np.float64), (6,)).copy(), CONTROL_RATE_HZ[robot])


class _TopprPath(toppra.interpolator.AbstractGeometricPath):
    """A JointSpline seen as a toppra geometric path."""

    def __init__(self, spline: JointSpline):
        self.spline = spline
        self._derivatives = (spline.curve, spline.velocity, spline.acceleration)

    def __call__(self, path_positions, order=0):
        """q, dq/du or d2q/du2 (order 0, 1, 2) at the path positions."""
        return self._derivatives[order](path_positions)

    @property
    def dof(self):
        """Six joints."""
        return 6

    @property
    def path_interval(self):
        """[start, end] of the spline parameter."""
        return np.array([self.spline.start, self.spline.end])


class Trajectory:
    """q(t) along a spline: path positions s_i with path speeds sd_i at the grid, constant path acceleration
    between them, then slowed uniformly by `time_scale` >= 1. Times in seconds, joints in radians."""

    def __init__(self, spline: JointSpline, grid, path_speed, time_scale: float = 1.0):
        self.spline = spline
        self.grid = np.asarray(grid, dtype=np.float64)
        self.path_speed = np.asarray(path_speed, dtype=np.float64)
        ds = np.diff(self.grid)
        self.path_accel = (self.path_speed[1:] ** 2 - self.path_speed[:-1] ** 2) / (2 * ds)
        self.nominal_times = np.concatenate([[0.0], np.cumsum(2 * ds / (self.path_speed[:-1] + self.path_speed[1:]))])
        self.time_scale = float(time_scale)
        self.duration = float(self.nominal_times[-1] * self.time_scale)

    def slowed(self, factor: float) -> "Trajectory":
        """The same trajectory run `factor` times slower."""
        return Trajectory(self.spline, self.grid, self.path_speed, self.time_scale * factor)

    def _path_state(self, nominal_t, interval=None):
        """(s, ds/dt, d2s/dt2) at nominal times (before slowing), optionally in given grid intervals."""
        nominal_t = np.clip(np.asarray(nominal_t, dtype=np.float64), 0.0, self.nominal_times[-1])
        if interval is None:
            interval = np.searchsorted(self.nominal_times, nominal_t, side="right") - 1
            interval = np.clip(interval, 0, len(self.path_accel) - 1)
        dt = nominal_t - self.nominal_times[interval]
        u = self.path_accel[interval]
        s = np.minimum(self.grid[interval] + self.path_speed[interval] * dt + 0.5 * u * dt ** 2, self.spline.end)
        return s, self.path_speed[interval] + u * dt, u

    def _joint_state(self, s, sd, sdd):
        """(q, qd, qdd) from the path state, in the slowed time."""
        scale = self.time_scale
        q = self.spline.position(s)
        d1 = self.spline.velocity(s)
        qd = d1 * (sd / scale)[:, None]
        qdd = (self.spline.acceleration(s) * (sd ** 2)[:, None] + d1 * sdd[:, None]) / scale ** 2
        return q, qd, qdd

    def state(self, t):
        """(q, qd, qdd) at times t (n,) seconds: each (n, 6); times past the end hold the final configuration."""
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        s, sd, sdd = self._path_state(t / self.time_scale)
        after = t >= self.duration
        sd, sdd = np.where(after, 0.0, sd), np.where(after, 0.0, sdd)
        return self._joint_state(s, sd, sdd)

    def check_state(self):
        """(qd, qdd) on `CHECK_POINTS_PER_INTERVAL` points inside every grid interval, both ends included."""
        fractions = np.linspace(0.0, 1.0, CHECK_POINTS_PER_INTERVAL)
        starts, ends = self.nominal_times[:-1], self.nominal_times[1:]
        times = (starts[:, None] + (ends - starts)[:, None] * fractions).ravel()
        interval = np.repeat(np.arange(len(starts)), CHECK_POINTS_PER_INTERVAL)
        _, qd, qdd = self._joint_state(*self._path_state(times, interval))
        return qd, qdd

    def peak_ratios(self, limits: MotionLimits) -> tuple[float, float]:
        """Largest |qd| / velocity limit and |qdd| / acceleration limit over the dense check grid."""
        qd, qdd = self.check_state()
        return float((np.abs(qd) / limits.velocity).max()), float((np.abs(qdd) / limits.acceleration).max())

    def samples(self, rate_hz: float) -> np.ndarray:
        """The servoJ stream: rows [t, q1..q6] every 1/rate_hz s from 0 until the first sample at or after the end."""
        count = int(np.ceil(self.duration * rate_hz - 1e-9)) + 1
        t = np.arange(count) / rate_hz
        return np.column_stack([t, self.state(t)[0]])


@functools.lru_cache(maxsize=8)
def _constraints(velocity: bytes, acceleration: bytes) -> tuple:
    """toppra's joint velocity and acceleration constraints for limits given as float64 bytes (rad/s, rad/s^2),
    made once per limits: toppra checks and formats its limits on every construction."""
    v, a = np.frombuffer(velocity), np.frombuffer(acceleration)
    return (toppra.constraint.JointVelocityConstraint(np.column_stack([-v, v])),
            toppra.constraint.JointAccelerationConstraint(
                np.column_stack([-a, a]), discretization_scheme=toppra.constraint.DiscretizationType.Interpolation))


KNOT_MERGE_FRACTION = 1e-9  # of the path's length: closer than this to a knot, a uniform grid point is the knot


def time_optimal(spline: JointSpline, limits: MotionLimits, grid_count: int = 100) -> Trajectory:
    """The fastest rest-to-rest trajectory along the spline within the joint limits (see the module doc), on
    `grid_count` uniform intervals plus the spline's knots."""
    # Grid points include the spline's knots, where its second derivative has a kink; a uniform point within
    # rounding of a knot is dropped (kept, the pair would be a near-empty interval whose path acceleration, and so
    # the slow-down of the whole trajectory, is unbounded: three evenly spaced waypoints took hours).
    uniform = np.linspace(spline.start, spline.end, grid_count + 1)
    tolerance = KNOT_MERGE_FRACTION * (spline.end - spline.start)
    near_knot = np.abs(uniform[:, None] - np.asarray(spline.parameters)[None, :]).min(axis=1) <= tolerance
    grid = np.union1d(uniform[~near_knot], spline.parameters)
    instance = toppra.algorithm.TOPPRA(list(_constraints(limits.velocity.tobytes(), limits.acceleration.tobytes())),
                                       _TopprPath(spline), gridpoints=grid, solver_wrapper="seidel")
    instance.compute_parameterization(0.0, 0.0)
    data = instance.problem_data
    if data.return_code != toppra.algorithm.ParameterizationReturnCode.Ok or data.sd_vec is None:
        raise TimingFailed(f"toppra could not parameterize the path ({data.return_code})")
    trajectory = Trajectory(spline, data.gridpoints, np.maximum(data.sd_vec, 0.0))
    velocity_ratio, acceleration_ratio = trajectory.peak_ratios(limits)
    factor = max(1.0, velocity_ratio, np.sqrt(acceleration_ratio))
    return trajectory.slowed(factor * (1 + 1e-9)) if factor > 1.0 else trajectory


def stop_and_go_duration(waypoints, limits: MotionLimits) -> float:
    """Duration (s) of the naive reference: straight joint segments between the waypoints, each a synchronised
    trapezoidal (constant-velocity cruise) move from rest to rest within the same velocity and acceleration limits."""
    total = 0.0
    for delta in np.abs(np.diff(np.asarray(waypoints, dtype=np.float64), axis=0)):
        v, a = limits.velocity, limits.acceleration
        cruise = delta >= v ** 2 / a
        per_joint = np.where(cruise, delta / v + v / a, 2.0 * np.sqrt(delta / a))
        total += float(per_joint.max())
    return total
