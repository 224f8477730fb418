"""Pick benchmarks, each printing a ratio against a reference run in the same process.

1. Frame -> trajectory ready: a frame rendered by the simulated cell's camera model from the viewing pose of a
   seeded world (offline, no processes), then depth completion, the tube-top finder (over the source rack placed
   by its layout pose), the base mapping and the full grasp-and-place plan of the chosen tube, as `grasp pick`
   does them. Median over the seeds, per method; goal <= 300 ms. Reference: the same with the planner proving
   every RRT and shortcut edge (the planner before its sampled-edge speed-up). One unmeasured frame (seed 0) is run
   first by both (the first run of a process loads the cue model's session); the measured frames are new to both.
3. More views (with --views K, a method with cues): after the viewing pose's frame, the target's top is fused
   over up to K views, each next one the candidate pose grasp.pick.more_views ranks first (no reachability
   check offline), each rendered by the cell's camera model: the per-view perception (completion and cues), the
   fusion and the choice of the next view, against the single-view perception of the same frame; goals: perception
   per view <= 250 ms, fusion <= 50 ms. Also the target's fused top error after each view.
2. Pick cycle (with --cell): whole picks in the simulated cell (ur_rtde, PGI over Modbus RTU, camera port),
   executed by `grasp pick`'s servoJ streams and by the naive executor that stops at every waypoint (moveJ to each,
   URScript's default speed and acceleration); the execution time of both, same worlds, same plans' waypoints.

Run: .venv/bin/python bench/pick.py [--seeds 5] [--method fdc] [--cell 127.0.0.157] [--views 4 --method oracle]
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

from bench.machine_load import load_average  # noqa: E402
from grasp.kinematics.ur_kinematics import URKinematics  # noqa: E402
from grasp.motion.cell import clear_checker_cache  # noqa: E402
from grasp.motion.grasp_motion import GraspOptions  # noqa: E402
from grasp.motion.planner import PlanOptions  # noqa: E402
from grasp.motion.pose_planning import free_goals, make_planner  # noqa: E402
from grasp.motion.robot_geometry import GripperModel  # noqa: E402
from grasp.motion.rrt_connect import RRTOptions  # noqa: E402
from grasp.pick.errors import PickFailed  # noqa: E402
from grasp.pick.layout import layout_from_world  # noqa: E402
from grasp.pick.perception import completion_method, nearest_first, perceive  # noqa: E402
from grasp.pick.planning import envelope_limits, pick_scene, plan_pick, viewing_pose  # noqa: E402
from grasp.robot.envelope import SafetyEnvelope  # noqa: E402
from sim.cell.render import render_frame  # noqa: E402
from sim.cell.world import draw_world  # noqa: E402
from sim.tube_scenes import camera_intrinsics  # noqa: E402

PROVEN = GraspOptions(plan=PlanOptions(sampled_edges=False, rrt=RRTOptions(shortcut_attempts=20)))
SIGMA_T, SIGMA_R = np.full(3, 3e-4), np.full(3, np.radians(0.05))


def view_frame(seed: int):
    """(world, layout, q_view, frame) of a seeded world seen from the viewing pose."""
    world = draw_world(seed)
    layout = layout_from_world({"racks": [rack.describe() for rack in world.racks]})
    arm = URKinematics(T_flange_tcp=GripperModel().T_flange_tcp())
    T_view = viewing_pose(layout, world.T_ee_cam) @ arm.T_flange_tcp
    checker = make_planner(pick_scene(layout, []), arm).checker
    q_view = free_goals(arm, checker, T_view, np.array([-1.2, -1.6, 1.6, -1.6, -1.57, 0.0]))[0]
    intrinsics = camera_intrinsics((640, 480))
    T_base_cam = arm.forward(q_view) @ np.linalg.inv(arm.T_flange_tcp) @ world.T_ee_cam
    frame = render_frame(world, [(t, world.start_pose(t)) for t in world.tubes], T_base_cam, intrinsics,
                         np.random.default_rng(seed))
    return world, layout, arm, q_view, intrinsics, frame


def frame_to_trajectory(method, world, layout, arm, q_view, intrinsics, frame, options) -> dict:
    """Stage times (s) of one frame -> trajectory, and whether a plan was found."""
    T_base_ee = arm.forward(q_view) @ np.linalg.inv(arm.T_flange_tcp)
    limits = envelope_limits(SafetyEnvelope(), "ur5")
    clear_checker_cache()  # each run plans its frame from a cold start, as a pick does
    start = time.perf_counter()
    try:
        perception = perceive(method, frame.rgb, frame.depth_m, intrinsics, T_base_ee, world.T_ee_cam, SIGMA_T,
                              SIGMA_R, frame.truth, rack=layout.source.description(),
                              T_base_rack=layout.source.T_base_rack)
    except PickFailed as exc:  # a frame without a trustworthy top counts as a miss
        return {"ok": False, "reason": str(exc), "total": time.perf_counter() - start}
    clock = time.perf_counter()
    scene = pick_scene(layout, perception.obstacles)
    plan = None
    for tube in nearest_first(perception.tubes, arm.forward(q_view)[:2, 3]):
        plan, _ = plan_pick(scene, arm, layout, tube, q_view, (0, 0), options, limits)
        if plan is not None:
            break
    planning = time.perf_counter() - clock
    return {"ok": plan is not None, "completion": perception.completion_s, "tops": perception.tops_s,
            "planning": planning, "total": time.perf_counter() - start}


def bench_frames(seeds, method_name) -> None:
    """Part 1: median stage times over the seeds, ours against the proven-edge planner."""
    method = completion_method(method_name)
    ours, reference = [], []
    warm_up = view_frame(0)  # untimed, on a frame not measured: the first run loads the cue model's session
    for options in (GraspOptions(), PROVEN):
        frame_to_trajectory(method, *warm_up, options)
    for seed in seeds:
        scene = view_frame(seed)
        ours.append(frame_to_trajectory(method, *scene, GraspOptions()))
        reference.append(frame_to_trajectory(method, *scene, PROVEN))
    for name, runs in (("ours", ours), ("reference (proven edges)", reference)):
        done = [r for r in runs if "planning" in r]
        planned = sum(r["ok"] for r in runs)
        stages = {k: float(np.median([r[k] for r in done]) * 1e3) if done else float("nan")
                  for k in ("completion", "tops", "planning", "total")}
        print(f"{method_name} frame -> trajectory, {name}: median {stages['total']:.0f} ms (completion "
              f"{stages['completion']:.0f}, tops {stages['tops']:.0f}, planning {stages['planning']:.0f}); "
              f"{planned}/{len(runs)} frames planned")
    if not any(r["ok"] for r in ours):
        print(f"frame -> trajectory goal <= 300 ms median: not measured ({method_name}: no frame was planned)")
        return
    total = np.median([r["total"] for r in ours]) * 1e3
    ratio = total / (np.median([r["total"] for r in reference]) * 1e3)
    print(f"frame -> trajectory goal <= 300 ms median: {'met' if total <= 300 else 'MISSED'} ({total:.0f} ms, "
          f"{ratio:.2f} x reference)")


def bench_cycle(host: str, seeds, method_name) -> None:
    """Part 2: execution time of whole picks, servoJ streams against stop-at-every-waypoint moveJs."""
    from dataclasses import replace

    from grasp.pick.executor import PickRequest, open_session, pick_once
    from grasp.pick.trial_calibration import calibrate_for_mount, sample_camera_file
    from sim.cell.launch import start_cell_process
    from sim.cell.world_client import WorldClient

    out = Path("/tmp") / f"bench-pick-{os.getpid()}"
    camera_yaml = sample_camera_file(out)
    cycles = {False: [], True: []}
    with start_cell_process(host, seed=seeds[0]) as cell, WorldClient(cell.host, timeout_s=30.0) as world:
        for seed in seeds:
            world.reset(seed)
            camera, handeye, _ = calibrate_for_mount(np.asarray(world.world()["T_ee_cam_true"]), camera_yaml,
                                                     out / f"seed_{seed}", seed)
            base = PickRequest(host, host, f"sim:{host}", camera, handeye, method=method_name, place=(0, 0),
                               log_path=out / "picks.jsonl", png_dir=None, connect_timeout_s=30.0)
            for naive in (False, True):
                world.reset(seed)
                session = open_session(replace(base, naive=naive))
                try:
                    record = pick_once(session)
                finally:
                    session.close()
                if record["ok"]:
                    times = record["attempts"][-1]["timings_s"]
                    cycles[naive].append(sum(v for k, v in times.items() if k not in (
                        "view_planning", "view", "steady_wait", "completion", "tops", "planning",
                        "frame_to_trajectory")))
                print(f"seed {seed} {'naive' if naive else 'servoJ'}: {record['message']}")
    if cycles[False] and cycles[True]:
        ours, naive = np.median(cycles[False]), np.median(cycles[True])
        print(f"pick cycle (grasp + place execution): servoJ streams {ours:.2f} s, naive stop-at-every-waypoint "
              f"{naive:.2f} s ({ours / naive:.2f} x naive)")


def bench_views(seeds, method_name: str, views: int) -> None:
    """Part 3 (see the module docstring)."""
    from grasp.pick import more_views
    from grasp.pick.perception import complete_frame
    from grasp.tubes.locate import ViewCues
    from grasp.tubes.multiview import View
    from sim.cell.world import CAP_TOP_M

    method = completion_method(method_name)
    stages = {"perception per view": [], "fusion": [], "next-view choice": [], "single-view perception": []}
    errors = {k: [] for k in range(1, views + 1)}
    for seed in seeds:
        world, layout, arm, q_view, intrinsics, frame = view_frame(seed)
        poses = [(t, world.start_pose(t)) for t in world.tubes]
        tops = np.array([T[:3, 3] + T[:3, 2] * (t.length_m + (CAP_TOP_M if t.capped else 0.0)) for t, T in poses])
        T_base_ee = arm.forward(q_view) @ np.linalg.inv(arm.T_flange_tcp)
        clock = time.perf_counter()
        try:
            perception = perceive(method, frame.rgb, frame.depth_m, intrinsics, T_base_ee, world.T_ee_cam, SIGMA_T,
                                  SIGMA_R, frame.truth, rack=layout.source.description(),
                                  T_base_rack=layout.source.T_base_rack)
        except PickFailed:
            continue
        stages["single-view perception"].append(time.perf_counter() - clock)
        target = nearest_first(perception.tubes, arm.forward(q_view)[:2, 3])[0]
        row, col = more_views.nearest_hole(layout.source, target.top_base_m)
        cues, T_next, name = [], T_base_ee, "first"
        candidates = more_views.candidate_poses(layout.source, world.T_ee_cam)
        for count in range(1, views + 1):
            view_frame_k = frame if count == 1 else render_frame(world, poses, T_next @ world.T_ee_cam, intrinsics,
                                                                 np.random.default_rng([seed, count]))
            clock = time.perf_counter()
            depth, frame_cues = complete_frame(method, view_frame_k.rgb, view_frame_k.depth_m, intrinsics,
                                               view_frame_k.truth)
            stages["perception per view"].append(time.perf_counter() - clock)
            view = View.calibrated(name, intrinsics, T_next, world.T_ee_cam, SIGMA_T, SIGMA_R)
            cues.append(ViewCues.of(view, frame_cues, depth))
            clock = time.perf_counter()
            result = more_views.fuse_target(cues, layout.source, row, col)
            stages["fusion"].append(time.perf_counter() - clock)
            if result.present:
                errors[count].append(np.linalg.norm(tops - result.estimate.top_m, axis=1).min())
            if count == views:
                break
            clock = time.perf_counter()
            name, T_next, _ = more_views.ranked_candidates(result, cues, candidates, intrinsics, world.T_ee_cam,
                                                           SIGMA_T, SIGMA_R)[0]
            stages["next-view choice"].append(time.perf_counter() - clock)
    medians = {k: 1e3 * float(np.median(v)) if v else float("nan") for k, v in stages.items()}
    print(f"{method_name} with up to {views} views, medians over {len(seeds)} worlds: " +
          ", ".join(f"{k} {v:.0f} ms" for k, v in medians.items()))
    reference = medians["single-view perception"]
    print(f"  perception per view goal <= 250 ms: {'met' if medians['perception per view'] <= 250 else 'MISSED'} "
          f"({medians['perception per view'] / reference:.2f} x the single-view perception); fusion goal <= 50 ms: "
          f"{'met' if medians['fusion'] <= 50 else 'MISSED'} ({medians['fusion'] / reference:.2f} x)")
    print("  target's fused top error (nearest true top), median: " +
          ", ".join(f"{k} views {1e3 * np.median(v):.2f} mm ({len(v)} present)" for k, v in errors.items() if v))


def main() -> int:
    """Run the benchmarks and print the load average before and after."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--method", default="fdc")
    parser.add_argument("--cell", help="loopback host for the pick-cycle part (omitted: part 1 only)")
    parser.add_argument("--views", type=int, help="the more-views part with up to this many views")
    args = parser.parse_args()
    print(f"load average before: {load_average()} on {os.cpu_count()} cores")
    seeds = list(range(1, args.seeds + 1))
    bench_frames(seeds, args.method)
    if args.cell:
        bench_cycle(args.cell, seeds[:3], args.method)
    if args.views:
        bench_views(seeds, args.method, args.views)
    print(f"load average after: {load_average()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
