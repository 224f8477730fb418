"""Planning in the 10-tube rack scene: RRT-Connect, shortcut, checked spline, TOPP (what it must show).

Start and goal hold the gripper 20 mm below the tube tops on either side of the rack, so the straight joint-space
line sweeps through the tubes.
"""

from __future__ import annotations

import numpy as np
import pytest

from calib.transforms import make_transform
from grasp.kinematics import URKinematics
from grasp.motion.collision import LinearPath
from grasp.motion.planner import PlanOptions
from grasp.motion.pose_planning import free_goals, make_planner, plan_to_pose
from grasp.motion.scene import default_scene
from grasp.motion.spline import CENTRIPETAL

TOOL_DOWN = np.diag([1.0, -1.0, -1.0])
ELBOW_UP = np.array([2.4, -1.4, 1.9, -2.1, -1.57, 0.0])
TRIALS = 20


@pytest.fixture(scope="module")
def cell():
    scene = default_scene()
    kinematics = URKinematics(T_flange_tcp=scene.gripper.T_flange_tcp())
    planner = make_planner(scene, kinematics)
    tube_top = scene.tubes[0].top_z
    T_a = make_transform(TOOL_DOWN, [0.45, -0.25, tube_top - 0.02])
    T_b = make_transform(TOOL_DOWN, [0.45, 0.25, tube_top - 0.02])
    q_a = free_goals(kinematics, planner.checker, T_a, ELBOW_UP)[0]
    q_b = free_goals(kinematics, planner.checker, T_b, q_a)[0]
    return scene, kinematics, planner, q_a, q_b, T_b


@pytest.fixture(scope="module")
def plans(cell):
    _, _, planner, q_a, q_b, _ = cell
    return [planner.plan(q_a, q_b, np.random.default_rng(seed)) for seed in range(TRIALS)]


def test_the_straight_line_collides(cell):
    _, _, planner, q_a, q_b, _ = cell
    assert not planner.checker.check_path(LinearPath(q_a, q_b)).free
    dense = [planner.checker.closest_pair(q_a + u * (q_b - q_a)) for u in np.linspace(0, 1, 200)]
    worst = min(dense)
    assert worst[0] < 0.0  # it really passes through something: the gripper or arm penetrates a tube or the rack
    assert any(name.startswith("tube") or name == "rack" for name in worst[1:])


def test_every_seeded_trial_finds_a_plan(cell, plans):
    _, _, _, q_a, q_b, _ = cell
    assert all(plan.ok for plan in plans), [plan.reason for plan in plans if not plan.ok]
    for plan in plans:
        assert np.abs(plan.spline.position(plan.spline.start) - q_a).max() < 1e-12
        assert np.abs(plan.spline.position(plan.spline.end) - q_b).max() < 1e-12
    durations = [plan.duration_s for plan in plans]
    assert 0.5 < min(durations) and max(durations) < 10.0


def test_the_spline_keeps_the_configured_clearance(cell, plans):
    _, _, planner, _, _, _ = cell
    clearance = planner.checker.clearance_m
    for plan in plans:
        assert plan.min_clearance_m >= clearance
        u = np.linspace(plan.spline.start, plan.spline.end, 400)
        along = [planner.checker.pair_distances(q).min() for q in plan.spline.position(u)]
        stream = plan.trajectory.samples(planner.motion_limits.rate_hz)[:, 1:]
        sampled = [planner.checker.pair_distances(q).min() for q in stream]
        assert min(along) >= clearance - 1e-9
        assert min(sampled) >= clearance - 1e-9


def test_sampled_velocity_and_acceleration_stay_within_two_percent(cell, plans):
    _, _, planner, _, _, _ = cell
    limits = planner.motion_limits
    dt = 1 / limits.rate_hz
    for plan in plans:
        samples = plan.trajectory.samples(limits.rate_hz)
        _, qd, qdd = plan.trajectory.state(samples[:, 0])
        assert (np.abs(qd) / limits.velocity).max() <= 1.02
        assert (np.abs(qdd) / limits.acceleration).max() <= 1.02
        assert (np.abs(np.diff(samples[:, 1:], axis=0) / dt) / limits.velocity).max() <= 1.02
        assert (np.abs(np.diff(samples[:, 1:], 2, axis=0) / dt ** 2) / limits.acceleration).max() <= 1.02
        assert planner.joint_limits.contains(samples[:, 1:]).all()


def test_plan_to_pose_reaches_the_pose(cell):
    _, kinematics, planner, q_a, _, T_b = cell
    plan = plan_to_pose(planner, kinematics, q_a, T_b)
    assert plan.ok
    assert np.abs(kinematics.forward(plan.q_goal) - T_b).max() < 1e-9
    final = plan.trajectory.samples(planner.motion_limits.rate_hz)[-1, 1:]
    assert np.abs(kinematics.forward(final) - T_b).max() < 1e-9


def test_centripetal_parameters_plan_too(cell):
    scene, kinematics, _, q_a, q_b, _ = cell
    planner = make_planner(scene, kinematics, PlanOptions(alpha=CENTRIPETAL, seed=3))
    plan = planner.plan(q_a, q_b)
    assert plan.ok and plan.min_clearance_m >= planner.checker.clearance_m
    assert np.allclose(np.diff(plan.spline.parameters), np.linalg.norm(np.diff(plan.waypoints, axis=0), axis=1) ** 0.5)


def test_unplannable_requests_say_why(cell):
    _, kinematics, planner, q_a, _, _ = cell
    far = plan_to_pose(planner, kinematics, q_a, make_transform(TOOL_DOWN, [1.4, 0.0, 0.3]))
    assert not far.ok and "out of reach" in far.reason
    inside_rack = plan_to_pose(planner, kinematics, q_a, make_transform(TOOL_DOWN, [0.45, 0.0, 0.03]))
    assert not inside_rack.ok and "clearance" in inside_rack.reason
    blocked_start = planner.plan(np.array([2.4, -1.4, 3.1, -2.1, -1.57, 0.0]), q_a)
    assert not blocked_start.ok and blocked_start.reason.startswith("start configuration")
