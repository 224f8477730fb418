"""Motion benchmarks in the default 10-tube rack cell, each timing a median per call.

- IK: `URKinematics.ik_closest` (closed form, TCP offset, nearest solution within the joint limits); goal < 50 us.
  Reference: ur-analytic-ik's own `inverse_kinematics_closest` (no joint limits, no TCP handling). And
  `ik_continuing` (the library's closest solution, used along Cartesian lines) against `ik_closest` on 5 mm steps.
- Collision check: `CollisionChecker.is_free` for one configuration (random ones, most in collision, so the query
  stops at the first hit; and free ones only, where every pair is tested); goal < 100 us. Reference: the per-group
  distance query that the path proofs use.
- RRT-Connect between two poses on either side of the rack (the straight line collides), 20 seeds; goal < 200 ms.
  Shortcutting, the whole plan and the whole grasp plan of each of the 10 tubes are shown too. Reference: the same
  planner with every RRT and shortcut edge proven (`PlanOptions(sampled_edges=False)`, 20 shortcut attempts). Goal
  for the whole plan: <= 0.35 x the reference (429 -> 150 ms on a quiet machine).
- Spline + TOPP on each plan's shortcut waypoints; goal < 30 ms. The spline's collision proof is timed apart.
  Reference: stock toppra (its SplineInterpolator, default collocation TOPPRA) on the same waypoints.
- Durations: the TOPP trajectory against a naive move through the same waypoints, each segment a synchronised
  trapezoidal (constant-velocity cruise) move from rest to rest within the same limits.

Run: .venv/bin/python bench/motion.py [--trials 20]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

import toppra  # noqa: E402
import toppra.algorithm  # noqa: E402
import toppra.constraint  # noqa: E402
import ur_analytic_ik  # noqa: E402

from bench.machine_load import load_average  # noqa: E402
from calib.transforms import make_transform  # noqa: E402
from grasp.kinematics import URKinematics  # noqa: E402
from grasp.motion.cell import clear_checker_cache  # noqa: E402
from grasp.motion.grasp_motion import GraspOptions, plan_grasp  # noqa: E402
from grasp.motion.planner import PlanOptions  # noqa: E402
from grasp.motion.pose_planning import free_goals, make_planner  # noqa: E402
from grasp.motion.rrt_connect import RRTOptions  # noqa: E402
from grasp.motion.scene import default_scene  # noqa: E402
from grasp.motion.spline import JointSpline  # noqa: E402
from grasp.motion.timing import stop_and_go_duration, time_optimal  # noqa: E402

TOOL_DOWN = np.diag([1.0, -1.0, -1.0])
ELBOW_UP = np.array([2.4, -1.4, 1.9, -2.1, -1.57, 0.0])
# The reference planner: every RRT and shortcut edge proven by conservative advancement, 20 shortcut attempts (the
# planner as it was before sampled edges).
PROVEN_EDGES = PlanOptions(sampled_edges=False, rrt=RRTOptions(shortcut_attempts=20))


def per_call_us(function, items, repeats=5):
    """Median over `repeats` runs of the mean time per call (microseconds) of function(item) over items."""
    runs = []
    for _ in range(repeats):
        start = time.perf_counter()
        for item in items:
            function(item)
        runs.append((time.perf_counter() - start) / len(items) * 1e6)
    return float(np.median(runs))


def line(name, value, unit, goal=None, reference=None):
    """One result line: value, goal verdict, and the ratio to the reference."""
    text = f"{name:44s}{value:10.1f} {unit}"
    if goal is not None:
        text += f"   goal < {goal:g} {unit}: {'met' if value < goal else 'MISSED'}"
    if reference is not None:
        text += f"   ({value / reference:.2f} x reference {reference:.1f} {unit})"
    print(text)


def seeded_plans(planner, q_a, q_b, trials):
    """The successful plans q_a -> q_b for seeds 0..trials-1 and the median time (ms) of a whole plan."""
    plans, whole = [], []
    for seed in range(trials):
        start = time.perf_counter()
        plans.append(planner.plan(q_a, q_b, np.random.default_rng(seed)))
        whole.append(time.perf_counter() - start)
    return [p for p in plans if p.ok], float(np.median(whole) * 1e3)


def grasp_ms(scene, arm, tube_name, q_start, options) -> float:
    """Time (ms) of the whole grasp plan of one tube (planners built inside, as an executor does per scene), from
    a cold start: no checker cached by an earlier run."""
    clear_checker_cache()
    start = time.perf_counter()
    plan = plan_grasp(scene, arm, tube_name, q_start, options=options)
    elapsed = (time.perf_counter() - start) * 1e3
    if not plan.ok:
        raise SystemExit(f"grasp of {tube_name} failed: {plan.reason}")
    return elapsed


def stock_toppra_ms(waypoints, limits) -> float:
    """Time (ms) of stock toppra on the waypoints: its own cubic spline and default TOPPRA."""
    start = time.perf_counter()
    path = toppra.SplineInterpolator(np.linspace(0, 1, len(waypoints)), waypoints)
    constraints = [toppra.constraint.JointVelocityConstraint(np.column_stack([-limits.velocity, limits.velocity])),
                   toppra.constraint.JointAccelerationConstraint(
                       np.column_stack([-limits.acceleration, limits.acceleration]))]
    toppra.algorithm.TOPPRA(constraints, path).compute_trajectory()
    return (time.perf_counter() - start) * 1e3


def main() -> int:
    """Run every benchmark and print one line per result, with the load average before and after."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=20)
    args = parser.parse_args()
    print(f"load average before: {load_average()} on {os.cpu_count()} cores")

    scene = default_scene()
    arm = URKinematics(T_flange_tcp=scene.gripper.T_flange_tcp())
    planner = make_planner(scene, arm)
    checker = planner.checker

    rng = np.random.default_rng(0)
    Q = rng.uniform(-np.pi, np.pi, (2000, 6))
    targets = list(zip(arm.forward(Q), Q + rng.normal(0, 0.1, Q.shape)))
    flange = [(T @ np.linalg.inv(arm.T_flange_tcp), q) for T, q in targets]
    ik = per_call_us(lambda item: arm.ik_closest(*item), targets)
    library = per_call_us(lambda item: ur_analytic_ik.ur5.inverse_kinematics_closest(item[0], *item[1]), flange)
    line("IK, closest within limits (with TCP)", ik, "us", 50, library)
    steps = [(T @ make_transform(np.eye(3), [0.0, 0.0, 0.005]), q) for T, q in zip(arm.forward(Q), Q)]
    line("IK, continuing a line (ik_continuing)", per_call_us(lambda item: arm.ik_continuing(*item), steps), "us",
         None, per_call_us(lambda item: arm.ik_closest(*item), steps))

    configs = rng.uniform(-np.pi, np.pi, (2000, 6))
    free_share = np.mean([checker.is_free(q) for q in configs])
    check = per_call_us(checker.is_free, configs)
    distance = per_call_us(checker.group_distances, configs)
    line(f"collision check ({checker.pair_count} pairs, {free_share:.0%} free)", check, "us", 100, distance)
    free = [q for q in configs if checker.is_free(q)]
    line("collision check, free configurations only", per_call_us(checker.is_free, free), "us", 100,
         per_call_us(checker.group_distances, free))

    T_a = make_transform(TOOL_DOWN, [0.45, -0.25, scene.tubes[0].top_z - 0.02])
    T_b = make_transform(TOOL_DOWN, [0.45, 0.25, scene.tubes[0].top_z - 0.02])
    q_a = free_goals(arm, checker, T_a, ELBOW_UP)[0]
    q_b = free_goals(arm, checker, T_b, q_a)[0]
    proven = make_planner(scene, arm, PROVEN_EDGES)
    plans, whole = seeded_plans(planner, q_a, q_b, args.trials)
    reference_plans, reference_whole = seeded_plans(proven, q_a, q_b, args.trials)
    print(f"rack scene: {len(plans)} of {args.trials} seeded plans found; "
          f"{sum(p.stats.get('proven_edges', False) for p in plans)} needed the proven-edge search")
    median = lambda chosen, key: float(np.median([p.stats[key] for p in chosen]) * 1e3)  # noqa: E731
    line("RRT-Connect", median(plans, "rrt_s"), "ms", 200, median(reference_plans, "rrt_s"))
    line("shortcutting", median(plans, "shortcut_s"), "ms", None, median(reference_plans, "shortcut_s"))
    line("whole plan (RRT, shortcut, proof, TOPP)", whole, "ms", None, reference_whole)
    print(f"{'':44s}goal <= 0.35 x reference: {'met' if whole <= 0.35 * reference_whole else 'MISSED'}")
    q_view = free_goals(arm, checker, make_transform(TOOL_DOWN, [0.3, -0.35, 0.35]), ELBOW_UP)[0]
    grasp = [grasp_ms(scene, arm, tube.name, q_view, GraspOptions()) for tube in scene.tubes]
    reference_grasp = [grasp_ms(scene, arm, tube.name, q_view, GraspOptions(plan=PROVEN_EDGES))
                       for tube in scene.tubes]
    line("grasp plan (approach ... retreat), 10 tubes", float(np.median(grasp)), "ms", None,
         float(np.median(reference_grasp)))

    topp, proof, stock = [], [], []
    for plan in plans:
        waypoints = plan.waypoints
        start = time.perf_counter()
        trajectory = time_optimal(JointSpline(waypoints), planner.motion_limits)
        topp.append((time.perf_counter() - start) * 1e3)
        start = time.perf_counter()
        checker.check_path(trajectory.spline)
        proof.append((time.perf_counter() - start) * 1e3)
        stock.append(stock_toppra_ms(waypoints, planner.motion_limits))
    line("spline + TOPP", float(np.median(topp)), "ms", 30, float(np.median(stock)))
    line("spline collision proof", float(np.median(proof)), "ms")

    ours = np.array([p.duration_s for p in plans])
    naive = np.array([stop_and_go_duration(p.waypoints, planner.motion_limits) for p in plans])
    print(f"trajectory duration: median {np.median(ours):.3f} s, naive stop-and-go through the same waypoints "
          f"{np.median(naive):.3f} s (ratio {np.median(ours / naive):.2f}, range {np.min(ours / naive):.2f}"
          f"-{np.max(ours / naive):.2f}); limits {planner.motion_limits.velocity[0]:.3f} rad/s, "
          f"{planner.motion_limits.acceleration[0]:.2f} rad/s^2")
    print(f"load average after: {load_average()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
