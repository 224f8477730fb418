"""`grasp pick` as a library: from the gate to a tube in its destination slot (see docs/pick.md for the steps).

One `PickSession` holds the connections (robot over ur_rtde, gripper over Modbus RTU, camera) and the verified
calibration; `pick_once` runs one pick and returns its record (also appended to the log). Every way a pick can
stop is a PickFailed with a cause; the record carries it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from calib.errors import InputError
from calib.files import sha256_file, utc_now_iso
from calib.frame_sources import open_frame_source, parse_spec
from calib.transforms import transform_distance
from calib.validation.gate import GateRefused, require_verified
from grasp.depth.camera import read_intrinsics
from grasp.gripper.pgi import GripperError, PgiGripper
from grasp.kinematics.ur_kinematics import URKinematics
from grasp.motion.robot_geometry import GripperModel
from grasp.pick import execute
from grasp.pick.capture import GRAB_TIMEOUT_S, capture_at_rest
from grasp.pick.errors import PickFailed
from grasp.pick.layout import CellLayout, layout_from_world, read_layout
from grasp.pick import more_views
from grasp.pick.perception import complete_frame, completion_method, nearest_first, perceive
from grasp.pick.planning import (envelope_limits, escape_upwards, furniture_scene, pick_scene, placed_tube, plan_pick,
                                 plan_to_flange, viewing_pose, VIEW_TILTS_RAD)
from grasp.pick.record import append_record, write_pick_png
from grasp.pick.view_merge import merge_views
from grasp.robot.errors import RobotError
from grasp.tubes.locate import ViewCues
from grasp.tubes.multiview import View
from grasp.robot.link import RobotLink

SOFTWARE = "grasp-pick 1"
PHOTOREAL_GRAB_TIMEOUT_S = 90.0  # a path-traced 640x480 frame takes 4 s on a quiet machine, far longer under load


@dataclass(frozen=True)
class PickRequest:
    """What to pick and how: hosts, camera spec, calibration files, tube choice ("nearest", "all" or a detection
    index), destination slot (row, col; None: the first free one), completion method, dry run, output paths, and
    the layout file (None: from the simulated cell's world port), the verification record (None: beside the
    hand-eye file), the naive stop-at-every-waypoint executor instead of servoJ streams, the robot's connect
    timeout (s), the samples per pixel of path-traced colour frames from the simulated cell's camera (0: its
    fast shading; the learned cues are measured on path-traced frames), and how many views the target's top is
    fused from ("auto": up to more_views.MAX_VIEWS, stopping when it is sure enough; "N": at most N)."""

    robot_host: str
    gripper_host: str
    camera: str
    intrinsics: Path
    handeye: Path
    tube: str = "nearest"
    place: tuple | None = None
    method: str = "auto"
    dry_run: bool = False
    log_path: Path = Path("out/pick/picks.jsonl")
    png_dir: Path | None = Path("out/pick")
    layout: Path | None = None
    verification_record: Path | None = None
    naive: bool = False
    connect_timeout_s: float = 20.0
    photoreal_spp: int = 0
    views: str = "1"


@dataclass
class PickSession:
    """Open connections and the verified calibration for a series of picks."""

    request: PickRequest
    link: object
    gripper: object
    camera: object
    layout: CellLayout
    kinematics: URKinematics
    T_ee_cam: np.ndarray
    sigma_t: np.ndarray
    sigma_r: np.ndarray
    intrinsics: object
    inputs: dict
    method: object = None
    world: object = None
    motion_limits: object = None
    placed: list = field(default_factory=list)

    def close(self) -> None:
        """Close the camera, the gripper and the robot link (each even when another fails)."""
        for part in (self.camera, self.gripper, self.link):
            try:
                part.close()
            except Exception:  # noqa: BLE001 - closing is best effort, the pick's outcome is already known
                pass


def check_gate(request: PickRequest):
    """The verified calibration chain, or PickFailed(gate) with the gate's reason."""
    try:
        chain = require_verified(request.intrinsics, request.handeye, request.verification_record)
    except GateRefused as exc:
        raise PickFailed("gate", f"calibration not verified: {exc}") from None
    if chain.handeye.setup != "eye-in-hand":
        raise InputError(f"the pick needs an eye-in-hand calibration, this one is {chain.handeye.setup}",
                         request.handeye)
    return chain


def open_session(request: PickRequest) -> PickSession:
    """Read the layout file (when given) and check the slot asked for against it, check the gate, then connect the
    robot, the gripper and the camera (PickFailed(device) when one is absent). Bad input is refused before the
    gate and before connecting to anything."""
    kind, host = parse_spec(request.camera)
    if request.method == "oracle" and kind != "sim":
        raise InputError("--method oracle exists only in the simulated cell (--camera sim:HOST)")
    if request.layout is None and kind != "sim":
        raise InputError("--layout is needed outside the simulated cell (it names the racks and slots)")
    layout = read_layout(request.layout) if request.layout else None
    if layout is not None and request.place is not None:
        layout.destination.check_slot(*request.place)
    method = completion_method(request.method)
    chain = check_gate(request)
    intrinsics = read_intrinsics(chain.camera.source_path)  # the chain's own camera model (refined with it)
    opened = []
    try:
        link = RobotLink(request.robot_host, timeout_s=request.connect_timeout_s).connect()
        opened.append(link)
        gripper = PgiGripper.over_tcp(request.gripper_host)
        opened.append(gripper)
        if not gripper.status().initialised:
            gripper.initialize()
        camera = open_frame_source(request.camera, **({"photoreal_spp": request.photoreal_spp}
                                                      if request.photoreal_spp else {}))
        opened.append(camera)
        world = None
        if kind == "sim":
            from sim.cell.world_client import WorldClient

            world = WorldClient(host)
        if layout is None:
            layout = layout_from_world(world.world())
    except (RobotError, GripperError, OSError, ValueError) as exc:
        for part in opened:
            part.close()
        raise PickFailed("device", f"cell not reachable: {exc}") from None
    gripper_model = GripperModel()
    kinematics = URKinematics(link.arm, T_flange_tcp=gripper_model.T_flange_tcp())
    inputs = {"intrinsics_sha256": sha256_file(request.intrinsics), "handeye_sha256": sha256_file(request.handeye),
              "verification": chain.record.get("record_sha256"), "method": method.name}
    return PickSession(request, link, gripper, camera, layout, kinematics, chain.handeye.X,
                       chain.handeye.sigma_translation_m, chain.handeye.sigma_rotation_rad, intrinsics, inputs,
                       method, world, envelope_limits(link.envelope, link.arm.name))


def _move(session: PickSession, plan, what: str, timings: dict) -> None:
    """Stream one planned arm motion (nothing in a dry run)."""
    if session.request.dry_run:
        return
    execute.execute_segments(session.link, session.gripper, [(what, plan)], timings)


def _observe(session: PickSession, timings: dict, tilt_rad: float = VIEW_TILTS_RAD[0]):
    """Go to the viewing pose swung by tilt_rad (when that one cannot be reached, by the next of VIEW_TILTS_RAD
    that can) and capture at rest: (capture, the true tubes at the capture and the ground truth of the frame for
    the oracle cues, in simulation; else None)."""
    q_now = np.asarray(session.link.state().q_rad)
    clock = time.perf_counter()
    escape = escape_upwards(session.layout, session.kinematics, q_now, session.placed, session.motion_limits)
    if escape is not None and not session.request.dry_run:  # left among the tubes (e.g. by a fault): go up first
        _move(session, escape, "escape", timings)
        q_now = escape.q_goal
    scene = furniture_scene(session.layout, session.placed)
    for tilt in [tilt_rad, *[t for t in VIEW_TILTS_RAD if t != tilt_rad]]:
        T_view = viewing_pose(session.layout, session.T_ee_cam, tilt)
        if _at_pose(session.kinematics, q_now, T_view):  # already there (an earlier pick's view): nothing to plan
            timings["view_planning"] = time.perf_counter() - clock
            return _capture(session, timings)
        view = plan_to_flange(scene, session.kinematics, q_now, T_view, session.motion_limits)
        if view.ok:
            break
    timings["view_planning"] = time.perf_counter() - clock
    if not session.request.dry_run:
        if not view.ok:
            raise PickFailed("unreachable", f"no viewing pose above the source rack is reachable: {view.reason}")
        _move(session, view, "view", timings)
    return _capture(session, timings)


def _capture(session: PickSession, timings: dict):
    """Capture at rest: (capture, the true tubes and the frame's ground truth in simulation, else None)."""
    grab_timeout_s = PHOTOREAL_GRAB_TIMEOUT_S if session.request.photoreal_spp else GRAB_TIMEOUT_S
    capture = execute.robot_step(lambda: capture_at_rest(session.link, session.camera, grab_timeout_s),
                                 "the capture")
    timings["steady_wait"] = capture.steady_wait_s
    truth, true_tubes = None, _from_world(session.world.tubes, "tubes") if session.world is not None else None
    if session.request.method == "oracle":
        frame_number, truth = _from_world(session.world.truth, "ground truth")
        if frame_number != capture.frame.frame_number:
            raise PickFailed("device", f"the cell's ground truth is for frame {frame_number}, not for the captured "
                                       f"frame {capture.frame.frame_number}")
    return capture, true_tubes, truth


def _from_world(query, what: str):
    """A query of the simulated cell's world port; PickFailed(device) when the port fails."""
    try:
        return query()
    except (ConnectionError, OSError, TimeoutError, ValueError) as exc:
        raise PickFailed("device", f"the simulated cell's world port failed to give the {what}: {exc}") from None


def _at_pose(kinematics: URKinematics, q, T_base_ee, tolerance_m: float = 0.001, tolerance_rad: float = 0.005) -> bool:
    """Whether the flange at q (rad) is within the tolerances of T_base_ee (m, rad)."""
    distance_m, angle_rad = transform_distance(_flange_pose(kinematics, q), T_base_ee)
    return distance_m <= tolerance_m and angle_rad <= tolerance_rad


def observe_tubes(session: PickSession) -> tuple:
    """Go to the viewing pose, capture and perceive, as a pick does before it plans: (capture, the true tubes in
    simulation or None, Perception, the stage times in s). PickFailed as a pick would fail."""
    timings: dict = {}
    capture, true_tubes, truth = _observe(session, timings)
    return capture, true_tubes, _perceive(session, capture, truth, timings), timings


def _flange_pose(kinematics: URKinematics, q) -> np.ndarray:
    """T_base_ee, the flange pose (4x4, m) at joint angles q (rad)."""
    return kinematics.forward(q) @ np.linalg.inv(kinematics.T_flange_tcp)


def _perceive(session: PickSession, capture, truth, timings: dict):
    """Complete the captured depth and find the tubes in the base frame."""
    T_base_ee = _flange_pose(session.kinematics, capture.q_rad)
    perception = perceive(session.method, capture.frame.rgb, capture.frame.depth_m, session.intrinsics, T_base_ee,
                          session.T_ee_cam, session.sigma_t, session.sigma_r, truth,
                          rack=session.layout.source.description(), T_base_rack=session.layout.source.T_base_rack)
    timings["completion"], timings["tops"] = perception.completion_s, perception.tops_s
    return perception


def _views_budget(views: str) -> int:
    """The most views a pick takes: --views auto or N."""
    return more_views.MAX_VIEWS if views == "auto" else int(views)


def _view_entry(name: str, view, q_rad) -> dict:
    """The log's line of one view: its name, joint angles (rad) and camera position in the base frame (m)."""
    return {"name": name, "q_rad": [round(float(v), 6) for v in q_rad],
            "camera_base_m": [round(float(v), 5) for v in view.T_base_cam[:3, 3]]}


def _look_again(session: PickSession, perception, capture, timings: dict):
    """Fuse the first target's top over more views (see grasp.pick.more_views): each next view is the reachable
    candidate pose that shrinks the target's top sigma most, until the goal or the budget. Returns the perception
    with the target's top replaced by the fused one (or, when the fusion does not confirm it, the target
    left as the first view saw it), the joint angles after the last view (rad), and the log of the looking."""
    clock = time.perf_counter()
    rack = session.layout.source
    target = _candidates(session, perception.tubes, capture.q_rad)[0]
    row, col = more_views.nearest_hole(rack, target.top_base_m)

    def view_of(name: str, q_rad, frame):
        return View.calibrated(name, session.intrinsics, _flange_pose(session.kinematics, q_rad), session.T_ee_cam,
                               session.sigma_t, session.sigma_r, frame)

    cues = [ViewCues.of(view_of("first", capture.q_rad, capture.frame), perception.cues, perception.depth_m)]
    log = more_views.LookLog(views=[_view_entry("first", cues[0].view, capture.q_rad)])
    result = more_views.fuse_target(cues, rack, row, col)
    log.fused.append(more_views.fused_entry(result, 1))
    candidates = more_views.candidate_poses(rack, session.T_ee_cam)
    q_now, budget = np.asarray(capture.q_rad), _views_budget(session.request.views)
    scene = furniture_scene(session.layout, session.placed)
    while len(cues) < budget and not more_views.goal_met(result):
        ranked = more_views.ranked_candidates(result, cues, candidates, session.intrinsics, session.T_ee_cam,
                                              session.sigma_t, session.sigma_r)
        for name, T_base_ee, _ in ranked:
            motion = plan_to_flange(scene, session.kinematics, q_now, T_base_ee, session.motion_limits)
            if motion.ok:
                break
            log.skipped.append({"name": name, "reason": motion.reason})
            candidates = [c for c in candidates if c[0] != name]
        else:
            break
        _move(session, motion, "view", timings)
        extra, _, truth = _capture(session, timings)
        depth, extra_cues = complete_frame(session.method, extra.frame.rgb, extra.frame.depth_m, session.intrinsics,
                                           truth)
        q_now = np.asarray(extra.q_rad)
        cues.append(ViewCues.of(view_of(name, extra.q_rad, extra.frame), extra_cues, depth))
        log.views.append(_view_entry(name, cues[-1].view, extra.q_rad))
        result = more_views.fuse_target(cues, rack, row, col)
        log.fused.append(more_views.fused_entry(result, len(cues)))
    timings["more_views"] = time.perf_counter() - clock
    looks = {**log.as_dict(), "target_index": target.index,
             "first_view_top_base_m": [round(float(v), 5) for v in target.top_base_m]}
    looks["used"] = more_views.confirms(result, target)
    if not looks["used"]:  # the views do not confirm the first view's tube: it stays as the first view saw it
        return perception, q_now, looks
    e = result.estimate
    fused = replace(target, top_base_m=e.top_m.copy(), sigma_base_m=np.sqrt(np.diag(e.covariance)[:3]),
                    sigma_xy_m=e.sigma_horizontal_m, top=replace(target.top, height_sigma_m=e.sigma_vertical_m))
    return replace(perception, tubes=[fused, *[t for t in perception.tubes if t is not target]]), q_now, looks


def _candidates(session: PickSession, tubes, q_capture) -> list:
    """The tubes to try, in order: the one asked for, or all by distance from the TCP at capture."""
    choice = session.request.tube
    if choice in ("nearest", "all"):
        return nearest_first(tubes, session.kinematics.forward(q_capture)[:2, 3])
    index = int(choice)
    chosen = [t for t in tubes if t.index == index]
    if not chosen:
        raise PickFailed("not_detected", f"tube {index} was not detected (detected: "
                                         f"{', '.join(str(t.index) for t in tubes) or 'none'})")
    return chosen


def _free_slot(session: PickSession) -> tuple:
    """The slot asked for, or the first destination slot (row by row) this session has not filled."""
    if session.request.place is not None:
        return tuple(session.request.place)
    used = {p.name for p in session.placed}
    rack = session.layout.destination
    for row in range(rack.rows):
        for col in range(rack.cols):
            if f"placed_{row}_{col}" not in used:
                return row, col
    raise PickFailed("unreachable", "every destination slot is already filled")


def _plan(session: PickSession, perception, q_start, timings: dict, q_capture=None, first=None):
    """The first candidate tube (`first` when given, then the others ordered from the TCP at q_capture, default
    q_start) with a full grasp-and-place plan from q_start; PickFailed(unreachable) naming why none has."""
    clock = time.perf_counter()
    scene = pick_scene(session.layout, perception.obstacles, session.placed)
    slot = _free_slot(session)
    reasons = []
    candidates = _candidates(session, perception.tubes, q_start if q_capture is None else q_capture)
    if first is not None:
        candidates = [first, *[t for t in candidates if t is not first]]
    for tube in candidates:
        plan, tried = plan_pick(scene, session.kinematics, session.layout, tube, q_start, slot,
                                motion_limits=session.motion_limits)
        if plan is not None:
            timings["planning"] = time.perf_counter() - clock
            return plan
        reasons.append(f"tube {tube.index}: {tried[-1] if tried else 'no plan'}")
    timings["planning"] = time.perf_counter() - clock
    raise PickFailed("unreachable", "no detected tube can be grasped and placed: " + "; ".join(reasons[:3])
                     + (f" (and {len(reasons) - 3} more)" if len(reasons) > 3 else ""))


def _true_tube(true_tubes, top_base_m) -> dict | None:
    """In simulation, the true tube whose visible top (the cap's when capped) is nearest the estimate and the
    distance (for the log), else None."""
    if not true_tubes:
        return None
    def error_m(tube) -> float:
        """Distance (m) of the estimate from the tube's visible top."""
        return float(np.linalg.norm(np.asarray(tube["visible_top_centre_m"]) - top_base_m))

    truth = min(true_tubes, key=error_m)
    return {"id": truth["id"], "top_centre_m": truth["visible_top_centre_m"], "top_error_m": round(error_m(truth), 5)}


def _run_plan(session: PickSession, plan, timings: dict) -> None:
    """Open the gripper and execute the plan (the naive stop-and-go executor when asked)."""
    execute.open_gripper(session.gripper)
    run = execute.execute_stop_and_go if session.request.naive else execute.execute_segments
    run(session.link, session.gripper, plan.segments, timings)


def _retreat_empty(session: PickSession, plan, timings: dict) -> None:
    """After 'no object': open, and go straight back up the planned lift line with the empty gripper."""
    execute.open_gripper(session.gripper)
    lift = dict(plan.grasp.segments)["lift"]
    execute.execute_segments(session.link, session.gripper, [("lift", lift)], timings)


def pick_once(session: PickSession) -> dict:
    """One pick; returns its record, also appended to the log. When the first view leaves no tube that can be
    grasped, or the gripper reports 'no object', it looks once more from straight above (VIEW_TILTS_RAD) and
    tries again; after a view without a plan (nothing moved) the re-look's scene holds what both views saw."""
    started = time.perf_counter()
    record = {"time": utc_now_iso(), "software": SOFTWARE, "inputs": session.inputs, "dry_run": session.request.dry_run,
              "robot": session.request.robot_host, "camera": session.request.camera, "attempts": []}
    timings: dict = {}
    outcome = {"ok": False, "cause": None, "message": ""}
    capture = perception = plan = true_tubes = unplanned = None
    more_looks = _views_budget(session.request.views) > 1
    if more_looks and (session.method.cues is None or session.request.dry_run):  # nothing to fuse, or to move
        record["views_note"] = ("a dry run moves to no further view" if session.request.dry_run else
                                f"{session.method.name} has no cues to fuse: one view")
        more_looks = False
    try:
        for attempt, tilt_rad in enumerate(VIEW_TILTS_RAD):
            last_view = attempt == len(VIEW_TILTS_RAD) - 1
            timings = {}
            capture, true_tubes, truth = _observe(session, timings, tilt_rad)
            perception = plan = None
            perception = _perceive(session, capture, truth, timings)
            if unplanned is not None:  # nothing has moved since the view that left no plan: use both
                perception = merge_views(unplanned, perception)
            q_start, target = capture.q_rad, None
            if more_looks:
                perception, q_start, looks = _look_again(session, perception, capture, timings)
                record.setdefault("looks", []).append(looks)
                target = perception.tubes[0] if looks["used"] else None
            try:
                plan = _plan(session, perception, q_start, timings, capture.q_rad, target)
            except PickFailed as exc:
                if exc.cause != "unreachable" or last_view:
                    raise
                record.setdefault("views_without_plan", []).append(str(exc))
                unplanned = perception
                continue
            timings["frame_to_trajectory"] = timings["completion"] + timings["tops"] + timings["planning"]
            entry = {"tube": plan.tube.as_dict(), "slot": list(plan.slot), "yaw_rad": round(plan.yaw_rad, 4),
                     "grip_below_top_m": plan.grip_below_top_m,
                     "planned_duration_s": round(plan.duration_s, 3), "timings_s": timings,
                     "detected": len(perception.tubes), "true_tube": _true_tube(true_tubes, plan.tube.top_base_m)}
            record["attempts"].append(entry)
            if session.request.dry_run:
                outcome = {"ok": True, "cause": None, "message": "dry run: planned, nothing moved"}
                break
            try:
                _run_plan(session, plan, timings)
            except PickFailed as exc:
                if exc.cause != "no_object":
                    raise
                entry["outcome"] = {"cause": "no_object", "message": str(exc)}
                _retreat_empty(session, plan, timings)
                if last_view:
                    raise
                continue
            session.placed.append(placed_tube(plan))
            outcome = {"ok": True, "cause": None, "message": f"tube {plan.tube.index} placed in slot "
                                                             f"{plan.slot[0]},{plan.slot[1]}"}
            break
    except PickFailed as exc:
        outcome = {"ok": False, "cause": exc.cause, "message": str(exc)}
    record.update(outcome)
    record["total_s"] = round(time.perf_counter() - started, 3)
    record["timings_s"] = timings  # the last attempt's stages, also when it ended before a plan
    if session.request.png_dir is not None and capture is not None:
        png = Path(session.request.png_dir) / f"pick-{record['time'].replace(':', '')}-{len(session.placed)}.png"
        write_pick_png(png, capture.frame.rgb, capture.frame.K,
                       perception.depth_m if perception is not None else capture.frame.depth_m, session.layout,
                       perception.tubes if perception is not None else [], plan.segments if plan is not None else [],
                       session.kinematics, plan.tube.index if plan is not None else None,
                       record["looks"][-1] if record.get("looks") else None)
        record["png"] = str(png)
    append_record(session.request.log_path, record)
    return record
