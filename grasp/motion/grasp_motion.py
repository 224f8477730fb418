"""The grasp motion for one tube: approach above it, straight vertical descent, close, straight lift, retreat; and
the place motion that follows it: straight down into a slot, open, straight up.

Each arm segment is a checked spline with time-optimal timing. The approach and the retreat are RRT-Connect
plans; the descent and the lift are Cartesian lines (IK every 5 mm, spline through them, TCP line deviation
checked). After the close, the tube moves with the flange: it is checked against everything, except during the
lift against the rack it slides out of and the table below it; and during the lift nothing on the flange (the
gripper, the tube) is checked against the standing tubes: a vertical line moves every part on the flange along an
upright tube or away from it, never closer (the line is held to line_tolerance_m; the lift is refused when a part
starts within MIN_LIFT_GAP_M of one). The lift goes high enough for the tube's bottom to clear every
standing tube.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import coal
import numpy as np

from calib.transforms import invert, make_transform
from grasp.kinematics.ur_kinematics import URKinematics
from grasp.kinematics.cartesian_line import LineFailed, line_deviation_m, line_waypoints
from grasp.motion.collision import ADVANCE_SLACK_M
from grasp.motion.planner import MotionPlan, PlanOptions
from grasp.motion.pose_planning import free_goals, make_planner
from grasp.motion.scene import Scene, Tube
from grasp.motion.shapes import Shape
from grasp.motion.timing import MotionLimits

# Tool z pointing down, tool y (the closing direction) along -y of the base: the fingers close across the rows.
R_BASE_TOOL_DOWN = np.diag([1.0, -1.0, -1.0])
LINE_SAMPLES = 200
MIN_LIFT_GAP_M = 0.001  # a part this close to a standing tube would rub it on the lift (the line deviates 0.5 mm)
LIFT_MARGIN_M = 0.005


@dataclass(frozen=True)
class GraspOptions:
    """Grasp geometry and timing: TCP depth below the tube top, approach and lift heights (m), dwell for the close
    (s), largest allowed TCP deviation from the vertical lines (m), the joint planner's options, and the tool's turn
    about the vertical (rad; 0 closes the fingers along the base y axis)."""

    grip_below_top_m: float = 0.015
    approach_height_m: float = 0.10
    lift_height_m: float = 0.12
    close_dwell_s: float = 0.5
    line_tolerance_m: float = 0.0005
    plan: PlanOptions = field(default_factory=PlanOptions)
    yaw_rad: float = 0.0


@dataclass
class GraspPlan:
    """Segments in order, as (name, MotionPlan) for arm motions or (name, dwell seconds) for the close."""

    ok: bool
    reason: str
    segments: list = field(default_factory=list)

    @property
    def duration_s(self) -> float:
        """Total time (s) of all segments."""
        return float(sum(s.duration_s if isinstance(s, MotionPlan) else s for _, s in self.segments))

    @property
    def min_clearance_m(self) -> float:
        """Smallest clearance (m) found along the arm segments."""
        return min(s.min_clearance_m for _, s in self.segments if isinstance(s, MotionPlan))

    def samples(self, rate_hz: float) -> tuple[np.ndarray, list]:
        """The whole grasp as one servoJ stream [t, q1..q6] at rate_hz, and its events [(t, "close")]."""
        rows, events, offset = [], [], 0.0
        for name, segment in self.segments:
            if isinstance(segment, MotionPlan):
                part = segment.trajectory.samples(rate_hz)
            else:
                events.append((float(offset), name))
                hold = int(np.ceil(segment * rate_hz))
                part = np.column_stack([np.arange(hold + 1) / rate_hz, np.repeat(rows[-1][-1:, 1:], hold + 1, 0)])
            part = part.copy()
            part[:, 0] += offset
            rows.append(part if not rows else part[1:])
            offset = part[-1, 0]
        return np.vstack(rows), events


def tool_down(yaw_rad: float = 0.0) -> np.ndarray:
    """R_base_tool with the tool z axis pointing down, turned by yaw_rad about the base z axis."""
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ R_BASE_TOOL_DOWN


def grippers_blocked(scene: Scene, poses, margin_m: float | None = None) -> list:
    """Per TCP pose (4x4, base frame) of the open gripper, (distance m, gripper part, scene shape) of a pair nearer
    than margin_m (default: the scene's clearance), else None: the nearest such pair of an upright part and a tube
    at its height when there is one (decided from above, `_upright_near_tubes`, for all the poses in one
    computation), else the nearest pair through coal."""
    margin_m = scene.clearance_m if margin_m is None else margin_m
    T_tcp_flange = invert(scene.gripper.T_flange_tcp())
    gripper = scene.gripper.parts()
    posed = [[part.shape.moved(np.asarray(T) @ T_tcp_flange) for part in gripper] for T in poses]
    near = _upright_near_tubes([part for parts in posed for part in parts], scene, margin_m)
    found = []
    for index, parts in enumerate(posed):
        hits = [hit for hit in near[index * len(gripper):(index + 1) * len(gripper)] if hit is not None]
        found.append(min(hits) if hits else _coal_blocked(parts, scene, margin_m))
    return found


def _coal_blocked(parts, scene: Scene, margin_m: float) -> tuple[float, str, str] | None:
    """(distance m, part, shape) of the nearest pair of the posed gripper parts and the scene's shapes nearer than
    margin_m, through coal, else None. Pairs whose axis-aligned bounding boxes are that far apart are not queried
    (they cannot be closer)."""
    shapes = scene.environment()
    part_low, part_high = map(np.array, zip(*(part.box_bounds for part in parts)))
    shape_low, shape_high = map(np.array, zip(*(shape.box_bounds for shape in shapes)))
    separation = np.maximum(np.maximum(shape_low[None] - part_high[:, None], part_low[:, None] - shape_high[None]), 0.0)
    request, closest = coal.DistanceRequest(), None
    for i, j in zip(*np.nonzero(np.linalg.norm(separation, axis=2) < margin_m)):
        part, shape = parts[i], shapes[j]
        result = coal.DistanceResult()
        distance = coal.distance(part.coal_geometry(), _coal_pose(part), shape.coal_geometry(), _coal_pose(shape),
                                 request, result)
        if distance < margin_m and (closest is None or distance < closest[0]):
            closest = (float(distance), part.name, shape.name)
    return closest


def _upright_near_tubes(boxes, scene: Scene, margin_m: float) -> list:
    """Per box, (distance m, box, tube) of its nearest upright tube at a shared height when that is nearer than
    margin_m, else None; boxes that do not stand upright (z axis vertical) get None. Two upright prisms at a shared
    height are as far apart as their outlines seen from above (negative: the outlines overlap), so this is exact
    for those pairs, and all of them together cost about as much as one coal query."""
    found = [None] * len(boxes)
    upright = [index for index, box in enumerate(boxes) if abs(box.T_frame_shape[2, 2]) > 1.0 - 1e-9]
    if not upright or not scene.tubes:
        return found
    centres, radii, spans = scene.tube_columns
    T = np.array([boxes[index].T_frame_shape for index in upright])
    half = np.array([boxes[index].dims for index in upright]) / 2
    shared = ((spans[None, :, 0] < (T[:, 2, 3] + half[:, 2])[:, None])
              & (spans[None, :, 1] > (T[:, 2, 3] - half[:, 2])[:, None]))
    local = np.abs(np.einsum("bnk,bkj->bnj", centres[None] - T[:, None, :2, 3], T[:, :2, :2]))
    outside = np.linalg.norm(np.maximum(local - half[:, None, :2], 0.0), axis=2)
    inside = np.min(half[:, None, :2] - local, axis=2)
    distance = np.where(shared, np.where(outside > 0.0, outside, -inside) - radii[None], np.inf)
    nearest = np.argmin(distance, axis=1)
    for row, index in enumerate(upright):
        d = distance[row, nearest[row]]
        if d < margin_m:
            found[index] = (float(d), boxes[index].name, scene.tubes[nearest[row]].name)
    return found


def blocked_grasps(scene: Scene, tube: Tube, attempts) -> list:
    """For each (grip_below_top_m, yaw_rad) of `attempts`, why the open gripper cannot stand at that grasp pose of
    `tube` (TCP that far below its top, turned by yaw_rad), or None: a part nearer the scene than the clearance
    plus the advancement's slack (the descent's proof needs that slack). The gripper's pose there is the same
    whatever the arm's joint solution, so this rules a grasp out before any IK."""
    found = grippers_blocked(scene, [grasp_pose(tube, depth, yaw) for depth, yaw in attempts],
                             scene.clearance_m + ADVANCE_SLACK_M)
    return [None if hit is None else f"grasp configuration within the clearance: {hit[1]} to {hit[2]} is "
            f"{hit[0] * 1000:.1f} mm" for hit in found]


def _coal_pose(shape) -> "coal.Transform3s":
    """A shape's pose in its parent frame as coal's transform."""
    return coal.Transform3s(shape.T_frame_shape[:3, :3], shape.T_frame_shape[:3, 3])


def _flange_to_standing_tubes(checker, q, flange: set, standing: set) -> dict[tuple[str, str], float]:
    """{(part, standing tube): distance (m)} at q of the checked pairs of a part on the flange and a standing
    tube: what a vertical lift from q moves along or away from."""
    distances = checker.pair_distances(q)
    return {pair: float(d) for pair, d in zip(checker.pair_names, distances)
            if (pair[0] in flange and pair[1] in standing) or (pair[1] in flange and pair[0] in standing)}


def _lift_height(scene: Scene, tube: Tube, options: GraspOptions) -> float:
    """How far (m) the lift raises the tube: lift_height_m, or more until its bottom clears the top of every
    standing tube by the clearance (the retreat starts clear of them)."""
    tops = [t.top_z for t in scene.tubes if t.name != tube.name]
    needed = (max(tops) - tube.bottom_z + scene.clearance_m + LIFT_MARGIN_M) if tops else 0.0
    return max(options.lift_height_m, needed)


def grasp_pose(tube: Tube, grip_below_top_m: float, yaw_rad: float = 0.0) -> np.ndarray:
    """T_base_tcp for grasping the tube: TCP on its axis `grip_below_top_m` below its top, tool pointing down and
    turned by yaw_rad about the vertical."""
    return make_transform(tool_down(yaw_rad), (tube.x, tube.y, tube.top_z - grip_below_top_m))


def raised(T, height_m: float) -> np.ndarray:
    """T moved up by height_m along the base z axis."""
    out = T.copy()
    out[2, 3] += height_m
    return out


def plan_grasp(scene: Scene, kinematics: URKinematics, tube_name: str, q_start, q_retreat=None,
               options: GraspOptions = GraspOptions(), motion_limits: MotionLimits | None = None) -> GraspPlan:
    """Plan the full grasp of `tube_name` from q_start (rad), retreating to q_retreat (default q_start).

    `kinematics` must carry the gripper's TCP (scene.gripper.T_flange_tcp()).
    """
    q_start = np.asarray(q_start, dtype=np.float64)
    q_retreat = q_start if q_retreat is None else np.asarray(q_retreat, dtype=np.float64)
    tube = scene.tube(tube_name)
    T_grasp = grasp_pose(tube, options.grip_below_top_m, options.yaw_rad)
    T_approach = raised(T_grasp, options.approach_height_m)
    blocked = blocked_grasps(scene, tube, [(options.grip_below_top_m, options.yaw_rad)])[0]
    if blocked is not None:
        return GraspPlan(False, blocked)
    free = make_planner(scene, kinematics, options.plan, motion_limits=motion_limits)
    goals = free_goals(kinematics, free.checker, T_approach, q_start)
    if len(goals) == 0:
        return GraspPlan(False, "no collision-free IK solution above the tube")
    descent, q_approach, reason = None, None, "no approach configuration with a continuous descent"
    for q_approach in goals:
        try:
            descent = line_waypoints(kinematics, T_approach, T_grasp, q_approach)
        except LineFailed as exc:
            reason = f"descent: {exc}"
            continue
        if free.checker.is_free(descent[-1]):
            break
        distance, a, b = free.checker.closest_pair(descent[-1])
        descent, reason = None, f"grasp configuration within the clearance: {a} to {b} is {distance * 1000:.1f} mm"
    if descent is None:
        return GraspPlan(False, reason)
    q_grasp = descent[-1]
    held = tube.shape().moved(invert(kinematics.forward(q_grasp) @ invert(kinematics.T_flange_tcp)))
    world = dict(held=held, held_tube=tube.name, gripper_gap_m=2 * tube.radius)
    carrying = make_planner(scene, kinematics, options.plan, motion_limits=motion_limits, **world)
    flange = {part.shape.name for part in scene.gripper.parts()} | {tube.name}
    along = _flange_to_standing_tubes(carrying.checker, q_grasp, flange, {t.name for t in scene.tubes} - {tube.name})
    if along:
        nearest = min(along, key=along.get)
        if along[nearest] < MIN_LIFT_GAP_M:
            return GraspPlan(False, f"lift: {nearest[0]} is {1000 * along[nearest]:.1f} mm from {nearest[1]}")
    lifting = make_planner(scene, kinematics, options.plan, motion_limits=motion_limits,
                           ignored_pairs=[(tube.name, "rack"), (tube.name, "table"), *along], **world)
    T_lifted = raised(T_grasp, _lift_height(scene, tube, options))
    try:
        lift = line_waypoints(kinematics, T_grasp, T_lifted, q_grasp)
    except LineFailed as exc:
        return GraspPlan(False, f"lift: {exc}")
    # The straight segments first: each is cheaper to refuse than the joint-space plans around them.
    down = free.time_path(descent, q_approach)
    if not down.ok or not _straight(kinematics, down, T_approach, T_grasp, options):
        return GraspPlan(False, f"descent: {down.reason or 'TCP leaves the vertical line'}")
    up = lifting.time_path(lift, q_grasp)
    if not up.ok or not _straight(kinematics, up, T_grasp, T_lifted, options):
        return GraspPlan(False, f"lift: {up.reason or 'TCP leaves the vertical line'}")
    approach = free.plan(q_start, q_approach)
    if not approach.ok:
        return GraspPlan(False, f"approach: {approach.reason}")
    retreat = carrying.plan(up.q_goal, q_retreat)
    if not retreat.ok:
        return GraspPlan(False, f"retreat: {retreat.reason}")
    return GraspPlan(True, "", [("approach", approach), ("descent", down), ("close", options.close_dwell_s),
                                ("lift", up), ("retreat", retreat)])


def _add(segments, name, plan: MotionPlan) -> bool:
    """Append (name, plan) when the plan succeeded; tell whether it did."""
    if plan.ok:
        segments.append((name, plan))
    return plan.ok


def _straight(kinematics, plan: MotionPlan, T_from, T_to, options: GraspOptions) -> bool:
    """True when the TCP along the planned spline stays within the line tolerance (m)."""
    u = np.linspace(plan.spline.start, plan.spline.end, LINE_SAMPLES)
    return line_deviation_m(kinematics, plan.spline.position(u), T_from, T_to) <= options.line_tolerance_m


def plan_place(scene: Scene, kinematics: URKinematics, held: Shape, held_name: str, q_above, T_release,
               slot_rack: str, options: GraspOptions = GraspOptions(),
               motion_limits: MotionLimits | None = None) -> GraspPlan:
    """Lower the held tube straight down from q_above (rad) to the TCP pose T_release, open, and raise the empty
    gripper back by the same line: segments lower, open, raise.

    `held` is the tube on the flange (flange frame), `held_name` its name in the scene (left out of it); while it
    goes down into its slot, it is not checked against the rack `slot_rack` (an obstacle or the scene's rack, by
    name) it enters, nor against the table.
    """
    q_above = np.asarray(q_above, dtype=np.float64)
    T_above = kinematics.forward(q_above)
    lowering = make_planner(scene, kinematics, options.plan, motion_limits=motion_limits, held=held,
                            held_tube=held_name, gripper_gap_m=held.dims[0] * 2,
                            ignored_pairs=[(held.name, slot_rack), (held.name, "table")])
    try:
        down = lowering.time_path(line_waypoints(kinematics, T_above, T_release, q_above), q_above)
    except LineFailed as exc:
        return GraspPlan(False, f"lower: {exc}")
    segments = []
    if not _add(segments, "lower", down) or not _straight(kinematics, down, T_above, T_release, options):
        return GraspPlan(False, f"lower: {down.reason or 'TCP leaves the vertical line'}", segments)
    segments.append(("open", options.close_dwell_s))
    empty = make_planner(scene, kinematics, options.plan, motion_limits=motion_limits, held_tube=held_name)
    try:
        up = empty.time_path(line_waypoints(kinematics, T_release, T_above, down.q_goal), down.q_goal)
    except LineFailed as exc:
        return GraspPlan(False, f"raise: {exc}", segments)
    if not _add(segments, "raise", up):
        return GraspPlan(False, f"raise: {up.reason}", segments)
    return GraspPlan(True, "", segments)
