"""The pick's motions: the viewing pose above the source rack, the collision scene built from the detected tubes and
the racks, and the grasp-and-place plan for a chosen tube (tried with the fingers closing along either rack axis, then either diagonal).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.spatial.transform import Rotation

from calib.transforms import invert, make_transform
from grasp.kinematics.ur_kinematics import URKinematics
from grasp.kinematics.cartesian_line import LineFailed, line_waypoints
from grasp.motion.grasp_motion import (GraspOptions, GraspPlan, blocked_grasps, plan_grasp, plan_place, raised,
                                       tool_down)
from grasp.motion.planner import MotionPlan
from grasp.motion.pose_planning import free_goals, make_planner
from grasp.motion.scene import Scene, Tube
from grasp.motion.shapes import box_at, cylinder_at
from grasp.motion.timing import MotionLimits
from grasp.pick.layout import CellLayout, RackLayout
from grasp.pick.mapping import DetectedTube

PICK_CLEARANCE_M = 0.003
VIEW_HEIGHT_M = 0.34  # camera above the source rack's top face
VIEW_TILTS_RAD = (np.radians(15.0), 0.0)  # the swing about the rack's long axis of the first view, then of a re-look
UNSEEN_TUBES_HEIGHT_M = 0.16  # before the first look, the space above the source rack is kept clear up to this
RELEASE_GAP_M = 0.003  # the tube is let go this far above the floor of its slot
GRASP_TURNS_RAD = (0.0, np.pi / 2, np.pi / 4, -np.pi / 4)  # the fingers' closing direction from the rack's x axis
SHALLOW_GRIP_M = 0.010  # TCP below the top when the usual grip is blocked: fingertips 5 mm higher, over shorter neighbours
INFLATION_SIGMAS = 2.0  # detected tubes are widened by this many horizontal 1-sigmas
ENVELOPE_SHARE = 0.9
ESCAPE_STEP_M, ESCAPE_MAX_M = 0.05, 0.35


@dataclass(frozen=True)
class PlacedTube:
    """A tube this session put into a destination slot: where (x, y), radius and top height (m)."""

    name: str
    x: float
    y: float
    radius_m: float
    top_z: float


def table_shape():
    """The table top (z = 0) the robot stands on, as a box."""
    return box_at("table", (0.0, 0.0, -0.025), (2.0, 2.0, 0.05))


def _source_box(rack: RackLayout):
    """The source rack's box under the scene name `rack` (the grasp motion ignores the lifted tube against it)."""
    shape = rack.box()
    return box_at("rack", shape.T_frame_shape[:3, 3], shape.dims, shape.T_frame_shape[:3, :3])


def furniture_scene(layout: CellLayout, placed=(), unseen_tubes: bool = True) -> Scene:
    """Table, both racks and the tubes placed so far; with `unseen_tubes`, the source rack's box reaches
    UNSEEN_TUBES_HEIGHT_M higher so that nothing is planned through tubes not yet seen."""
    rack = _source_box(layout.source)
    if unseen_tubes:
        T = layout.source.T_base_rack
        size = np.array([*layout.source.size_m[:2], layout.source.size_m[2] + UNSEEN_TUBES_HEIGHT_M])
        rack = box_at("rack", (T @ [0.0, 0.0, (UNSEEN_TUBES_HEIGHT_M - layout.source.size_m[2]) / 2, 1.0])[:3],
                      size, T[:3, :3])
    return Scene(clearance_m=PICK_CLEARANCE_M, table=table_shape(), rack=rack,
                 obstacles=(layout.destination.box(), *_placed_shapes(layout, placed)))


def _placed_shapes(layout: CellLayout, placed) -> list:
    """Cylinders of the tubes standing in destination slots."""
    floor = layout.destination.top_z - layout.destination.depth_m
    return [cylinder_at(p.name, (p.x, p.y, (floor + p.top_z) / 2), p.radius_m, p.top_z - floor) for p in placed]


def pick_scene(layout: CellLayout, tubes: list[DetectedTube], placed=()) -> Scene:
    """Table, racks and every detected tube (standing on its hole's floor, widened by INFLATION_SIGMAS and, when
    its height is uncertain (found from a silhouette), made taller by as many sigmas of its height, but never
    above the UNSEEN_TUBES_HEIGHT_M bound that the rack's tubes are assumed to stay under)."""
    floor = layout.source.top_z - layout.source.depth_m
    tallest = layout.source.top_z + UNSEEN_TUBES_HEIGHT_M
    scene = furniture_scene(layout, placed, unseen_tubes=False)
    standing = tuple(Tube(t.name, float(t.top_base_m[0]), float(t.top_base_m[1]),
                          t.radius_m + INFLATION_SIGMAS * t.sigma_xy_m, floor,
                          max(float(t.top_base_m[2]), min(tallest, float(t.top_base_m[2])
                                                          + INFLATION_SIGMAS * (t.top.height_sigma_m or 0.0))))
                     for t in tubes)
    return Scene(scene.robot, scene.clearance_m, scene.gripper, scene.table, scene.rack, standing, scene.obstacles)


def viewing_pose(layout: CellLayout, T_ee_cam, tilt_rad: float = VIEW_TILTS_RAD[0]) -> np.ndarray:
    """T_base_ee that puts the calibrated camera VIEW_HEIGHT_M above the source rack's centre, looking down, the
    rack's long side along the image's wide side, then swung by tilt_rad about the rack's long (x) axis through
    its top centre, still aimed at it. Seen a little from the side every tube's axis shows in the image; straight
    down, the tubes under the camera show only their rings and their silhouettes give no height."""
    R_base_ee = tool_down(layout.source.yaw_rad + np.pi / 2)
    centre = layout.source.T_base_rack[:3, 3]
    T_above = make_transform(R_base_ee, centre + [0.0, 0.0, VIEW_HEIGHT_M] - R_base_ee @ T_ee_cam[:3, 3])
    R_swing = Rotation.from_rotvec(tilt_rad * layout.source.T_base_rack[:3, 0]).as_matrix()
    return make_transform(R_swing, centre - R_swing @ centre) @ T_above


def envelope_limits(envelope, robot: str) -> MotionLimits:
    """Joint limits for planning inside a driver's safety envelope: ENVELOPE_SHARE of its speed and acceleration
    caps (TOPP-RA holds its limits at grid points only and overshoots between them by a few per cent)."""
    return MotionLimits.for_robot(robot, ENVELOPE_SHARE * envelope.max_joint_speed_rad_s,
                                  ENVELOPE_SHARE * envelope.max_joint_acceleration_rad_s2)


def plan_to_flange(scene: Scene, kinematics: URKinematics, q_start, T_base_ee,
                   motion_limits: MotionLimits | None = None) -> MotionPlan:
    """A checked, timed joint motion from q_start to the flange pose T_base_ee (the nearest free IK solution
    that a plan reaches first)."""
    planner = make_planner(scene, kinematics, motion_limits=motion_limits)
    T_base_tcp = T_base_ee @ kinematics.T_flange_tcp
    goals = free_goals(kinematics, planner.checker, T_base_tcp, q_start)
    plan = MotionPlan(False, "no collision-free IK solution for the pose", np.asarray(q_start, dtype=float))
    for goal in goals[:3]:
        plan = planner.plan(q_start, goal)
        if plan.ok:
            break
    return plan


@dataclass
class PickPlan:
    """The grasp and place plans of one tube, the yaw and grip depth below its top they use (rad, m), the place
    target, and the planning time."""

    tube: DetectedTube
    yaw_rad: float
    grip_below_top_m: float
    grasp: GraspPlan
    place: GraspPlan
    slot: tuple
    release_tcp: np.ndarray
    planning_s: float = 0.0
    attempts: list = field(default_factory=list)

    @property
    def segments(self) -> list:
        """Every segment in execution order."""
        return self.grasp.segments + self.place.segments

    @property
    def duration_s(self) -> float:
        """Total planned time (s), dwells included."""
        return self.grasp.duration_s + self.place.duration_s


def release_pose(layout: CellLayout, slot, tube: DetectedTube, options: GraspOptions) -> np.ndarray:
    """T_base_tcp at which the tube (standing height from the source floor to its top) is let go in the slot."""
    length = float(tube.top_base_m[2]) - (layout.source.top_z - layout.source.depth_m)
    top = layout.destination.slot_top(*slot)
    floor_z = top[2] - layout.destination.depth_m
    return make_transform(tool_down(layout.destination.yaw_rad),
                          (top[0], top[1], floor_z + RELEASE_GAP_M + length - options.grip_below_top_m))


def plan_pick(scene: Scene, kinematics: URKinematics, layout: CellLayout, tube: DetectedTube, q_start, slot,
              options: GraspOptions = GraspOptions(), motion_limits: MotionLimits | None = None):
    """The grasp of `tube` from q_start and its place into `slot` (row, col of the destination rack), trying the
    fingers closing along each rack axis, then along each diagonal of the grid (in a full rack a diagonal often
    leaves the fingers the room an axis does not), first at the options' grip depth, then at SHALLOW_GRIP_M
    (when shallower). Returns (PickPlan or None, reasons tried)."""
    clock = time.perf_counter()
    shallower = (SHALLOW_GRIP_M,) if SHALLOW_GRIP_M < options.grip_below_top_m else ()
    attempts = [(depth, layout.source.yaw_rad + turn) for depth in (options.grip_below_top_m, *shallower)
                for turn in GRASP_TURNS_RAD]
    # The open gripper at every grasp pose first: in a full rack it rules out most tubes, each in a few tenths of
    # a millisecond, before any planner or IK.
    names = [f"grip {depth * 1000:.0f} mm, yaw {np.degrees(yaw):.0f} deg" for depth, yaw in attempts]
    reasons = blocked_grasps(scene, scene.tube(tube.name), attempts)
    reasons = [f"{name}: {reason}" if reason else None for name, reason in zip(names, reasons)]
    if all(reasons):
        return None, reasons
    free = make_planner(scene, kinematics)
    above_slot = {}
    for index, (depth, yaw) in enumerate(attempts):
        if reasons[index]:
            continue
        attempt = replace(options, grip_below_top_m=depth, yaw_rad=yaw)
        T_release = release_pose(layout, slot, tube, attempt)
        if depth not in above_slot:
            above_slot[depth] = free_goals(kinematics, free.checker, raised(T_release, options.lift_height_m), q_start)
        if len(above_slot[depth]) == 0:
            return None, [r for r in reasons[:index] if r] + [
                f"no collision-free IK solution above slot {slot[0]},{slot[1]}"]
        grasp = plan_grasp(scene, kinematics, tube.name, q_start, above_slot[depth][0], attempt, motion_limits)
        if not grasp.ok:
            reasons[index] = f"{names[index]}: {grasp.reason}"
            continue
        q_above = grasp.segments[-1][1].q_goal
        held = scene.tube(tube.name).shape().moved(invert(kinematics.forward(
            grasp.segments[1][1].q_goal) @ invert(kinematics.T_flange_tcp)))
        place = plan_place(scene, kinematics, held, tube.name, q_above, T_release, layout.destination.name,
                           attempt, motion_limits)
        if not place.ok:
            reasons[index] = f"{names[index]}: place: {place.reason}"
            continue
        tried = [r for r in reasons[:index] if r]
        return PickPlan(tube, yaw, depth, grasp, place, tuple(slot), T_release, time.perf_counter() - clock,
                        tried), tried
    return None, [r for r in reasons if r]


def placed_tube(plan: PickPlan) -> PlacedTube:
    """The tube a plan leaves in its slot (named placed_ROW_COL): released RELEASE_GAP_M above the floor."""
    T = plan.release_tcp
    return PlacedTube(f"placed_{plan.slot[0]}_{plan.slot[1]}", float(T[0, 3]), float(T[1, 3]), plan.tube.radius_m,
                      float(T[2, 3]) + plan.grip_below_top_m - RELEASE_GAP_M)


def escape_upwards(layout: CellLayout, kinematics: URKinematics, q_start, placed=(),
                   motion_limits: MotionLimits | None = None) -> MotionPlan | None:
    """A straight vertical TCP line up from q_start (rad) to the first height (in ESCAPE_STEP_M steps, at most
    ESCAPE_MAX_M) where the arm is clear of the furniture scene's keep-out, checked against the racks and the
    table only (the way up is the way a descent came down); None when q_start is already clear or no line is."""
    keep_out = make_planner(furniture_scene(layout, placed), kinematics, motion_limits=motion_limits)
    if keep_out.checker.is_free(q_start):
        return None
    racks = make_planner(furniture_scene(layout, placed, unseen_tubes=False), kinematics,
                         motion_limits=motion_limits)
    T_start = kinematics.forward(q_start)
    for height in np.arange(ESCAPE_STEP_M, ESCAPE_MAX_M + 1e-9, ESCAPE_STEP_M):
        try:
            path = line_waypoints(kinematics, T_start, raised(T_start, float(height)), q_start)
        except LineFailed:
            return None
        if keep_out.checker.is_free(path[-1]):
            plan = racks.time_path(path, q_start)
            return plan if plan.ok else None
    return None
