"""Cubic non-uniform B-spline through joint waypoints and its TOPP-RA timing (toppra), sampled for servoJ."""

from __future__ import annotations

import numpy as np
import pytest

from grasp.motion.spline import CENTRIPETAL, CHORD_LENGTH, JointSpline
from grasp.motion.timing import MotionLimits, stop_and_go_duration, time_optimal


def waypoints(seed, count=7):
    rng = np.random.default_rng(seed)
    return np.cumsum(np.vstack([rng.uniform(-1, 1, 6), rng.uniform(-0.7, 0.7, (count - 1, 6))]), axis=0)


@pytest.mark.parametrize("alpha", [CHORD_LENGTH, CENTRIPETAL])
def test_spline_interpolates_with_chord_or_centripetal_parameters(alpha):
    W = waypoints(1)
    spline = JointSpline(W, alpha)
    steps = np.linalg.norm(np.diff(W, axis=0), axis=1)
    assert np.allclose(np.diff(spline.parameters), steps ** alpha)
    assert np.abs(spline.position(spline.parameters) - W).max() < 1e-12
    assert np.abs(spline.acceleration([spline.start, spline.end])).max() < 1e-9  # natural ends


def test_span_speed_bounds_hold_everywhere():
    spline = JointSpline(waypoints(2))
    u = np.linspace(spline.start, spline.end, 20001)
    speed = np.abs(spline.velocity(u))
    bounds = np.array([spline.speed_bound(x)[0] for x in u])
    assert np.all(speed <= bounds + 1e-12)
    assert np.all(speed.max(axis=0) >= 0.95 * bounds.max(axis=0))  # and they are not loose


@pytest.mark.parametrize("robot, rate", [("ur5", 125.0), ("ur5e", 500.0)])
def test_topp_samples_respect_the_limits_and_the_servo_rate(robot, rate):
    limits = MotionLimits.for_robot(robot, velocity=np.pi, acceleration=[1.4, 1.4, 2.0, 3.0, 3.0, 3.0])
    assert limits.rate_hz == rate
    for seed in range(5):
        spline = JointSpline(waypoints(seed))
        trajectory = time_optimal(spline, limits)
        samples = trajectory.samples(rate)
        assert np.allclose(np.diff(samples[:, 0]), 1 / rate)
        assert samples[-1, 0] >= trajectory.duration > samples[-2, 0]
        assert np.abs(samples[0, 1:] - spline.waypoints[0]).max() < 1e-12
        assert np.abs(samples[-1, 1:] - spline.waypoints[-1]).max() < 1e-9
        q, qd, qdd = trajectory.state(samples[:, 0])
        assert np.abs(qd[[0, -1]]).max() < 1e-9  # rest to rest
        assert (np.abs(qd) / limits.velocity).max() <= 1.0 + 1e-6
        assert (np.abs(qdd) / limits.acceleration).max() <= 1.0 + 1e-3
        dt = 1 / rate
        fd_velocity = np.diff(samples[:, 1:], axis=0) / dt
        fd_acceleration = np.diff(samples[:, 1:], 2, axis=0) / dt ** 2
        assert (np.abs(fd_velocity) / limits.velocity).max() <= 1.02
        assert (np.abs(fd_acceleration) / limits.acceleration).max() <= 1.02
        # Time-optimal: some joint runs at its acceleration limit; faster than stopping at every waypoint.
        assert (np.abs(qdd) / limits.acceleration).max() > 0.98
        assert trajectory.duration < stop_and_go_duration(spline.waypoints, limits)


def test_dense_time_grid_stays_within_the_limits():
    limits = MotionLimits.for_robot("ur5")
    trajectory = time_optimal(JointSpline(waypoints(7, 10)), limits)
    _, qd, qdd = trajectory.state(np.linspace(0, trajectory.duration, 40000))
    assert (np.abs(qd) / limits.velocity).max() <= 1.0 + 1e-6
    assert (np.abs(qdd) / limits.acceleration).max() <= 1.002


def test_topp_is_never_faster_than_the_single_joint_bound():
    limits = MotionLimits.for_robot("ur5", velocity=1.0, acceleration=2.0)
    W = np.zeros((2, 6))
    W[1, 0] = 3.0  # one joint, 3 rad: bang-cruise-bang takes 3/1 + 1/2 = 3.5 s
    trajectory = time_optimal(JointSpline(W), limits)
    assert trajectory.duration == pytest.approx(3.5, rel=0.01)
    assert stop_and_go_duration(W, limits) == pytest.approx(3.5)


def test_slowing_down_scales_time():
    limits = MotionLimits.for_robot("ur5")
    trajectory = time_optimal(JointSpline(waypoints(3)), limits)
    slow = trajectory.slowed(2.0)
    assert slow.duration == pytest.approx(2 * trajectory.duration)
    t = np.linspace(0, trajectory.duration, 50)
    q, qd, qdd = trajectory.state(t)
    q2, qd2, qdd2 = slow.state(2 * t)
    assert np.allclose(q, q2) and np.allclose(qd, 2 * qd2) and np.allclose(qdd, 4 * qdd2)


@pytest.mark.parametrize("count", [3, 5, 9])
def test_evenly_spaced_waypoints_on_a_line_take_the_straight_line_time(count):
    # Their knots fall within rounding of uniform grid points; kept apart, such a pair once slowed a 1.4 s motion
    # to hours.
    limits = MotionLimits.for_robot("ur5e", velocity=0.6, acceleration=1.5)
    q0 = np.array([0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0])
    goal = q0 + [0.6, -0.2, 0.2, 0.0, 0.0, 0.0]
    straight = time_optimal(JointSpline(np.array([q0, goal])), limits).duration
    along = time_optimal(JointSpline(np.linspace(q0, goal, count)), limits).duration
    assert straight == pytest.approx(stop_and_go_duration([q0, goal], limits), rel=1e-3)  # 1.4 s trapezoid
    assert along == pytest.approx(straight, rel=1e-6)
