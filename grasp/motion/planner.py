"""Joint-space motion planning: RRT-Connect, shortcutting, a collision-checked B-spline, and TOPP timing.

Pipeline for one motion: RRT-Connect with edges checked at clearance + `planning_margin_m` (room for the smoothed
curve), shortcutting, a cubic non-uniform B-spline through the waypoints, proven free at the configured clearance
by conservative advancement (where it is not, the midpoints of the nearby straight segments become waypoints and
the spline is refitted), joint limits checked along it, and time-optimal timing under velocity and acceleration
limits. The RRT and shortcut edges are sampled, not proven (a few cheap queries each, most rejected at the first):
the spline's proof is what guarantees the clearance, and only where it cannot be proven is the search repeated with
every edge proven.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from grasp.kinematics.limits import JointLimits
from grasp.motion.collision import CollisionChecker
from grasp.motion.rrt_connect import RRTOptions, rrt_connect, shortcut
from grasp.motion.spline import CHORD_LENGTH, JointSpline
from grasp.motion.timing import MotionLimits, TimingFailed, Trajectory, time_optimal

LIMIT_SAMPLES_PER_SPAN = 24


@dataclass(frozen=True)
class PlanOptions:
    """Planner settings: extra RRT clearance (m), spline parameter exponent (1 chord length, 0.5 centripetal),
    RNG seed, RRT options, spline refinement rounds, the TOPP grid size, and whether the RRT and shortcut edges are
    sampled (`CollisionChecker.segment_seems_free`, with a search on proven edges only when the spline cannot be
    proven) or all proven (`segment_is_free`)."""

    planning_margin_m: float = 0.005
    alpha: float = CHORD_LENGTH
    seed: int = 0
    rrt: RRTOptions = field(default_factory=RRTOptions)
    max_refinements: int = 10
    grid_count: int = 100
    sampled_edges: bool = True


@dataclass
class MotionPlan:
    """A planned motion. `ok` False comes with `reason`; otherwise the spline, its trajectory and its clearance.

    waypoints (n, 6) are the spline's knots (rad); min_clearance_m is the smallest robot-scene or robot-robot
    distance found while proving the spline free (the proof guarantees at least `clearance_m` everywhere), between
    the two parts named in `closest_pair`.
    """

    ok: bool
    reason: str
    q_start: np.ndarray
    q_goal: np.ndarray | None = None
    waypoints: np.ndarray | None = None
    spline: JointSpline | None = None
    trajectory: Trajectory | None = None
    clearance_m: float = 0.0
    min_clearance_m: float = float("nan")
    stats: dict = field(default_factory=dict)
    closest_pair: tuple = ()

    @property
    def duration_s(self) -> float:
        """Trajectory duration in seconds (0 when planning failed)."""
        return self.trajectory.duration if self.trajectory is not None else 0.0


class JointPlanner:
    """Plans collision-free, time-optimal joint motions for one collision world."""

    def __init__(self, checker: CollisionChecker, planning_checker: CollisionChecker, joint_limits: JointLimits,
                 motion_limits: MotionLimits, options: PlanOptions = PlanOptions()):
        self.checker = checker
        self.planning_checker = planning_checker
        self.joint_limits = joint_limits
        self.motion_limits = motion_limits
        self.options = options

    def plan(self, q_start, q_goal, rng=None) -> MotionPlan:
        """Plan from q_start to q_goal (6, rad); `rng` defaults to a Generator seeded with options.seed."""
        q_start, q_goal = np.asarray(q_start, dtype=np.float64), np.asarray(q_goal, dtype=np.float64)
        rng = rng or np.random.default_rng(self.options.seed)
        failure = self._endpoint_problem(q_start, "start") or self._endpoint_problem(q_goal, "goal")
        if failure:
            return MotionPlan(False, failure, q_start, q_goal, clearance_m=self.checker.clearance_m)
        checker = self.planning_checker
        if not (checker.is_free(q_start) and checker.is_free(q_goal)):
            checker = self.checker
        if self.options.sampled_edges:
            plan = self._search(q_start, q_goal, checker.segment_seems_free, rng, {})
            if plan.ok or plan.stats.get("rrt_failed"):
                return plan
        # Sampled edges gave no provable spline (or were not asked for): search again with every edge proven.
        return self._search(q_start, q_goal, checker.segment_is_free, rng,
                            {"proven_edges": True} if self.options.sampled_edges else {})

    def _search(self, q_start, q_goal, segment_is_free, rng, stats) -> MotionPlan:
        """RRT-Connect and shortcutting with the given edge test, then the proven spline and its timing."""
        clock = time.perf_counter()
        search = rrt_connect(q_start, q_goal, segment_is_free, self.joint_limits.lower, self.joint_limits.upper, rng,
                             self.options.rrt)
        stats.update(rrt_s=time.perf_counter() - clock, rrt_iterations=search.iterations, rrt_nodes=search.nodes)
        if search.path is None:
            return MotionPlan(False, f"RRT-Connect found no path in {search.iterations} iterations", q_start, q_goal,
                              clearance_m=self.checker.clearance_m, stats=dict(stats, rrt_failed=True))
        clock = time.perf_counter()
        path = shortcut(search.path, segment_is_free, rng, self.options.rrt.shortcut_attempts)
        stats.update(shortcut_s=time.perf_counter() - clock, rrt_waypoints=len(search.path),
                     shortcut_waypoints=len(path))
        return self.time_path(path, q_start, stats)

    def time_path(self, path, q_start, stats=None) -> MotionPlan:
        """Smooth a free polyline (n, 6) into a checked spline and time it (also used for Cartesian segments)."""
        stats = {} if stats is None else stats
        clock = time.perf_counter()
        smoothed = smooth_path(path, self.checker, self.joint_limits, self.options.alpha, self.options.max_refinements)
        stats["spline_check_s"] = time.perf_counter() - clock
        if isinstance(smoothed, str):
            return MotionPlan(False, smoothed, q_start, path[-1], path, clearance_m=self.checker.clearance_m,
                              stats=stats)
        spline, check = smoothed
        stats.update(spline_waypoints=len(spline.waypoints), spline_evaluations=check.evaluations)
        clock = time.perf_counter()
        try:
            trajectory = time_optimal(spline, self.motion_limits, self.options.grid_count)
        except TimingFailed as exc:
            return MotionPlan(False, str(exc), q_start, path[-1], spline.waypoints, spline,
                              clearance_m=self.checker.clearance_m, stats=stats)
        stats.update(topp_s=time.perf_counter() - clock, time_scale=trajectory.time_scale)
        closest = self.checker.closest_pair(spline.position(check.min_at))[1:]
        return MotionPlan(True, "", q_start, path[-1], spline.waypoints, spline, trajectory, self.checker.clearance_m,
                          check.min_distance_m, stats, closest)

    def _endpoint_problem(self, q, which) -> str:
        """Why q cannot start or end a plan (outside the limits or the clearance); "" when it can."""
        if not self.joint_limits.contains(q):
            return f"{which} configuration outside the joint limits"
        if not self.checker.is_free(q):
            distance, a, b = self.checker.closest_pair(q)
            return f"{which} configuration within the clearance: {a} to {b} is {distance * 1000:.1f} mm"
        return ""


def smooth_path(path, checker: CollisionChecker, joint_limits: JointLimits, alpha: float, max_refinements: int):
    """(spline, PathCheck) for a spline through the polyline that is free and within the joint limits, or a reason.

    Where the spline fails, the midpoints of the straight segments around the failure are added as waypoints (they
    lie on the free polyline), which pulls the spline towards it. When a waypoint of the failed segment is itself
    closer than the clearance and the advancement's slack, the polyline is refused at once: the spline passes
    through its waypoints, and no refinement moves them.
    """
    waypoints = np.asarray(path, dtype=np.float64)
    for _ in range(max_refinements + 1):
        spline = JointSpline(waypoints, alpha)
        waypoints = spline.waypoints
        check = checker.check_path(spline)
        failed_at = check.failed_at if not check.free else _limit_violation(spline, joint_limits)
        if failed_at is None:
            return spline, check
        segment = int(np.clip(np.searchsorted(spline.parameters, failed_at, side="right") - 1, 0, len(waypoints) - 2))
        tight = _tight_waypoint(waypoints, (segment, segment + 1), checker)
        if tight is not None:
            index, distance, a, b = tight
            return (f"waypoint {index + 1} of {len(waypoints)} is within the clearance and the proof's slack: {a} to "
                    f"{b} is {distance * 1000:.2f} mm")
        waypoints = _insert_midpoints(waypoints, range(max(segment - 1, 0), min(segment + 2, len(waypoints) - 1)))
    return f"no collision-free spline after {max_refinements} refinements"


def _tight_waypoint(waypoints, indices, checker: CollisionChecker):
    """(index, distance m, part, part) of the first of the listed waypoints (rad) closer than the checker's
    clearance plus its advancement slack, or None."""
    for index in indices:
        if checker.group_distances(waypoints[index]).min() < checker.clearance_m + checker.advance_slack_m:
            return (index, *checker.closest_pair(waypoints[index]))
    return None


def _limit_violation(spline: JointSpline, joint_limits: JointLimits):
    """The first sampled spline parameter outside the joint limits, or None."""
    knots = spline.parameters
    u = np.concatenate([np.linspace(a, b, LIMIT_SAMPLES_PER_SPAN, endpoint=False) for a, b in zip(knots, knots[1:])])
    outside = ~joint_limits.contains(spline.position(u))
    return float(u[np.argmax(outside)]) if outside.any() else None


def _insert_midpoints(waypoints, segments) -> np.ndarray:
    """Waypoints with the midpoint of each listed straight segment inserted."""
    out = []
    segments = set(segments)
    for i in range(len(waypoints) - 1):
        out.append(waypoints[i])
        if i in segments:
            out.append((waypoints[i] + waypoints[i + 1]) / 2)
    out.append(waypoints[-1])
    return np.array(out)
