"""The grasp motion in the default cell: approach, vertical descent, close, lift with the tube, retreat."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from calib.transforms import invert, make_transform
from grasp.kinematics import URKinematics
from grasp.kinematics.cartesian_line import line_deviation_m
from grasp.motion.cell import cell_checker
from grasp.motion.collision import ADVANCE_SLACK_M
from grasp.motion.grasp_motion import (GraspOptions, blocked_grasps, grasp_pose, grippers_blocked, plan_grasp,
                                       raised, tool_down)
from grasp.motion.planner import MotionPlan, smooth_path
from grasp.motion.spline import CHORD_LENGTH, JointSpline
from grasp.motion.pose_planning import free_goals, make_planner
from grasp.motion.scene import default_scene

TOOL_DOWN = np.diag([1.0, -1.0, -1.0])


@pytest.fixture(scope="module")
def cell():
    scene = default_scene()
    kinematics = URKinematics(T_flange_tcp=scene.gripper.T_flange_tcp())
    checker = make_planner(scene, kinematics).checker
    q_start = free_goals(kinematics, checker, make_transform(TOOL_DOWN, [0.3, -0.35, 0.35]),
                         np.array([2.4, -1.4, 1.9, -2.1, -1.57, 0.0]))[0]
    return scene, kinematics, q_start


@pytest.fixture(scope="module")
def grasp(cell):
    scene, kinematics, q_start = cell
    return plan_grasp(scene, kinematics, "tube_7", q_start)


def test_grasp_has_the_five_phases(grasp):
    assert grasp.ok, grasp.reason
    assert [name for name, _ in grasp.segments] == ["approach", "descent", "close", "lift", "retreat"]
    assert grasp.min_clearance_m >= default_scene().clearance_m


def test_descent_and_lift_are_vertical_lines_over_the_tube(cell, grasp):
    scene, kinematics, _ = cell
    tube = scene.tube("tube_7")
    options = GraspOptions()
    T_grasp = grasp_pose(tube, options.grip_below_top_m)
    segments = dict(grasp.segments)
    for name, T_from, T_to in (("descent", raised(T_grasp, options.approach_height_m), T_grasp),
                               ("lift", T_grasp, raised(T_grasp, options.lift_height_m))):
        plan = segments[name]
        q = plan.trajectory.samples(125.0)[:, 1:]
        tcp = kinematics.forward(q)
        assert line_deviation_m(kinematics, q, T_from, T_to) < 5e-4
        assert np.abs(tcp[:, :2, 3] - [tube.x, tube.y]).max() < 5e-4
        assert np.abs(tcp[:, :3, :3] - TOOL_DOWN).max() < 1e-3
        heights = tcp[:, 2, 3]
        assert np.all(np.diff(heights) <= 1e-9) if name == "descent" else np.all(np.diff(heights) >= -1e-9)
        assert np.abs(tcp[-1] - T_to).max() < 1e-9


def test_neighbouring_tubes_keep_the_clearance_during_the_descent(cell, grasp):
    scene, _, _ = cell
    checker = cell_checker(scene)
    descent = dict(grasp.segments)["descent"]
    u = np.linspace(descent.spline.start, descent.spline.end, 300)
    closest = [checker.closest_pair(q) for q in descent.spline.position(u)]
    assert min(c[0] for c in closest) >= scene.clearance_m
    # At the bottom the open fingers straddle the target tube: it is the nearest object, not a neighbour.
    assert "tube_7" in closest[-1][1:]


def test_the_held_tube_moves_with_the_flange(cell, grasp):
    scene, kinematics, _ = cell
    tube = scene.tube("tube_7")
    q_grasp = dict(grasp.segments)["descent"].q_goal
    held = tube.shape().moved(invert(kinematics.forward(q_grasp) @ invert(kinematics.T_flange_tcp)))
    carrying = cell_checker(scene, held=held, held_tube=tube.name, gripper_gap_m=2 * tube.radius)
    empty = cell_checker(scene, held_tube=tube.name, gripper_gap_m=2 * tube.radius)
    # Lowered onto the table, the hanging tube hits it while the empty gripper still clears it.
    low = make_transform(TOOL_DOWN, [0.3, -0.35, 0.09])
    q_low = kinematics.ik_closest(low, q_grasp)
    assert empty.is_free(q_low) and not carrying.is_free(q_low)
    retreat = dict(grasp.segments)["retreat"]
    u = np.linspace(retreat.spline.start, retreat.spline.end, 200)
    assert min(carrying.pair_distances(q).min() for q in retreat.spline.position(u)) >= scene.clearance_m


def test_servo_stream_is_continuous_and_holds_during_the_close(grasp):
    samples, events = grasp.samples(125.0)
    assert len(events) == 1 and events[0][1] == "close"
    assert np.allclose(np.diff(samples[:, 0]), 1 / 125.0)
    assert samples[-1, 0] == pytest.approx(grasp.duration_s, abs=5 * (1 / 125.0))
    step = np.abs(np.diff(samples[:, 1:], axis=0)).max()
    assert step <= np.pi / 125.0 * 1.02
    during = samples[(samples[:, 0] >= events[0][0]) & (samples[:, 0] <= events[0][0] + 0.5)]
    assert np.ptp(during[:, 1:], axis=0).max() < 1e-12


def test_every_tube_of_the_rack_can_be_grasped(cell):
    scene, kinematics, q_start = cell
    for tube in scene.tubes:
        plan = plan_grasp(scene, kinematics, tube.name, q_start)
        assert plan.ok, (tube.name, plan.reason)
        assert all(isinstance(s, MotionPlan) for name, s in plan.segments if name != "close")


def test_the_lift_may_start_closer_to_a_standing_tube_than_the_clearance_but_not_touching(cell):
    scene, kinematics, q_start = cell
    target = scene.tube("tube_7")

    def with_neighbour_at(gap_m):
        """The cell with tube_8 moved to gap_m from tube_7, and tube_0 (across the rack) made 20 cm tall."""
        moved = {"tube_8": replace(scene.tube("tube_8"), x=target.x + target.radius + scene.tube("tube_8").radius
                                   + gap_m), "tube_0": replace(scene.tube("tube_0"), top_z=0.2)}
        return replace(scene, tubes=tuple(moved.get(t.name, t) for t in scene.tubes))

    near = plan_grasp(with_neighbour_at(0.5 * scene.clearance_m), kinematics, "tube_7", q_start)
    assert near.ok, near.reason
    # Just outside the clearance but inside the proof's slack: also a pair the lift moves along (it used to be
    # refused after ten spline refinements).
    just_outside = plan_grasp(with_neighbour_at(scene.clearance_m + 0.5 * ADVANCE_SLACK_M), kinematics, "tube_7",
                              q_start)
    assert just_outside.ok, just_outside.reason
    lift = dict(near.segments)["lift"]
    tcp = kinematics.forward(lift.trajectory.samples(125.0)[:, 1:])
    # The lift still rises straight up, and far enough for the tube's bottom to clear the tallest tube's top.
    assert np.abs(tcp[:, :2, 3] - [target.x, target.y]).max() < 5e-4
    assert tcp[-1, 2, 3] - tcp[0, 2, 3] >= 0.2 - target.bottom_z + scene.clearance_m
    touching = plan_grasp(with_neighbour_at(0.0005), kinematics, "tube_7", q_start)
    assert not touching.ok and touching.reason.startswith("lift:") and "tube_8" in touching.reason


def test_a_line_with_a_waypoint_inside_the_proofs_slack_is_refused_at_once(cell, grasp):
    """A polyline whose waypoint is nearer than the clearance plus the advancement's slack cannot be proven (the
    spline passes through it): smooth_path says so before any refinement, and the proof agrees."""
    scene, kinematics, _ = cell
    descent = dict(grasp.segments)["descent"]
    checker = make_planner(scene, kinematics).checker
    nearest = min(checker.group_distances(q).min() for q in descent.waypoints)
    tight = checker.with_clearance(nearest - 0.5 * ADVANCE_SLACK_M)
    result = smooth_path(descent.waypoints, tight, make_planner(scene, kinematics).joint_limits, CHORD_LENGTH, 10)
    assert isinstance(result, str) and result.startswith("waypoint "), result
    assert not tight.check_path(JointSpline(descent.waypoints, CHORD_LENGTH)).free
    loose = checker.with_clearance(nearest - 2 * ADVANCE_SLACK_M)
    assert not isinstance(smooth_path(descent.waypoints, loose, make_planner(scene, kinematics).joint_limits,
                                      CHORD_LENGTH, 10), str)


def test_the_open_gripper_screen_agrees_with_coal_on_every_pair(cell):
    """grippers_blocked (the upright boxes against the upright tubes from above, the rest through coal) against
    coal on every gripper part and scene shape: the same verdict at 400 random tool-down poses over the rack, and
    the reported pair's distance is coal's wherever that pair is apart."""
    import coal

    scene = cell[0]
    rng = np.random.default_rng(4)
    tubes = np.array([[t.x, t.y, t.top_z] for t in scene.tubes])
    margin = scene.clearance_m
    blocked_count = 0
    for _ in range(400):
        x, y, top = tubes[rng.integers(len(tubes))] + [*rng.normal(0.0, 0.012, 2), rng.uniform(-0.04, 0.03)]
        T_tcp = make_transform(tool_down(rng.uniform(-np.pi, np.pi)), (x, y, top))
        T_flange = T_tcp @ invert(scene.gripper.T_flange_tcp())
        parts = [part.shape.moved(T_flange) for part in scene.gripper.parts()]
        pairs = [(coal.distance(p.coal_geometry(), coal.Transform3s(p.T_frame_shape[:3, :3], p.T_frame_shape[:3, 3]),
                                s.coal_geometry(), coal.Transform3s(s.T_frame_shape[:3, :3], s.T_frame_shape[:3, 3]),
                                coal.DistanceRequest(), coal.DistanceResult()), p.name, s.name)
                 for p in parts for s in scene.environment()]
        nearest = min(pairs)
        found = grippers_blocked(scene, [T_tcp], margin)[0]
        assert (found is not None) == (nearest[0] < margin), (found, nearest)
        blocked_count += found is not None
        reported = {(a, b): d for d, a, b in pairs}[found[1:]] if found is not None else None
        if reported is not None and reported > 0.0:
            assert found[0] == pytest.approx(reported, abs=1e-6)
    assert 40 < blocked_count < 360  # both verdicts are exercised


def test_the_grasp_poses_of_a_tube_screened_at_once_get_the_reasons_of_one_by_one(cell):
    """blocked_grasps over a tube's grasp poses (two depths, four turns) against the same poses one at a time, for
    every tube of the rack (at the default 10 mm clearance the diagonal turns bring a finger to a neighbour)."""
    scene = cell[0]
    attempts = [(depth, yaw) for depth in (0.015, 0.010) for yaw in (0.0, np.pi / 2, np.pi / 4, -np.pi / 4)]
    blocked = 0
    for tube in scene.tubes:
        together = blocked_grasps(scene, tube, attempts)
        assert together == [blocked_grasps(scene, tube, [attempt])[0] for attempt in attempts]
        blocked += sum(reason is not None for reason in together)
    assert 0 < blocked < len(attempts) * len(scene.tubes)
