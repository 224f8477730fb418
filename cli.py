"""Command-line front end: `calib ...` and `grasp ...`. Parses arguments and prints; the work lives in the packages."""

from __future__ import annotations

import argparse
import json
import sys

from calib import arg_types as num, limits
from calib.errors import CheckFailed, InputError


def _progress(total: int, enabled: bool, out):
    """A per-image callback: a tqdm bar on a terminal, and one line per image."""
    bar = None
    if enabled and sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=total, unit="img", file=sys.stderr, leave=False)

    def done(outcome):
        if outcome.refused is not None:
            line = f"  {outcome.name}: grid refused, skipped: {outcome.refused}"
        elif outcome.view is None:
            line = f"  {outcome.name}: board not found, skipped"
        else:
            line = f"  {outcome.name}: {outcome.view.point_count} corners ({outcome.view.method})"
        if bar is not None:
            bar.write(line, file=out)
            bar.update(1)
        else:
            print(line, file=out)

    return done


def _add_board_options(parser):
    parser.add_argument("--board", help="board YAML file (default: data/sample_boards/checkerboard_9x7_20mm.yaml)")
    parser.add_argument("--pattern", help="inner corners COLSxROWS, e.g. 9x6 (with --square)")
    parser.add_argument("--square", type=num.bounded(limits.BOARD_FEATURE_M),
                        help="square size in metres (with --pattern)")


def _add_camera_options(parser, required=True):
    parser.add_argument("--camera", required=required,
                        help="frame source: realsense[:SERIAL], bag:FILE.db3 (a RealSense recording) or sim:HOST")
    parser.add_argument("--record", type=num.output_file,
                        help="also record the grabbed frames to this RealSense recording (.db3)")


def _model_options(args):
    """The model the user chose, or None (no model option given: chosen automatically when the data are weak)."""
    from calib.intrinsics.zhang import ModelOptions

    if args.distortion is None and not (args.fix_aspect or args.zero_tangential or args.fix_k3):
        return None
    return ModelOptions(args.distortion or "plumb_bob", args.fix_aspect, args.zero_tangential, args.fix_k3)


def _print_image_map(label, summary, unit_note=""):
    print(f"{label}{unit_note}: centre {summary['centre']:.3f}, corners "
          + " ".join(f"{summary[k]:.3f}" for k in ("top_left", "top_right", "bottom_left", "bottom_right"))
          + f", max {summary['max']:.3f} px")


def _count_images(spec, out) -> int:
    """How many images --images names (a bad folder or glob is refused here, before the heavy imports); prints
    "skipped NAME: reason" for each file left out (hidden files, dangling symlinks, FIFOs...)."""
    from calib.errors import printable
    from calib.intrinsics.image_set import find_images

    images, skipped = find_images(spec)
    for path, reason in skipped:
        print(f"skipped {printable(path.name)}: {reason}", file=out)
    return len(images)


def _image_files(spec):
    """The image files --images names (None without --images), for the check that no output is one of them."""
    from calib.intrinsics.image_set import list_images

    return list_images(spec) if spec else None


def _recording(spec):
    """The recording a `bag:FILE` frame source plays (None for another source or none), an input of the command."""
    from calib.frame_sources import parse_spec

    if not spec:
        return None
    kind, argument = parse_spec(spec)
    return argument if kind == "bag" else None


def cmd_intrinsics(args) -> int:
    if bool(args.images) == bool(args.detections):
        raise InputError("give exactly one of --images DIR|GLOB or --detections FILE")
    out = sys.stderr if args.json else sys.stdout
    total = _count_images(args.images, out) if args.images else 0

    from calib.boards import resolve_board
    from calib.files import check_outputs
    from calib.intrinsics.pipeline import calibrate_from_detections, calibrate_from_images
    from calib.intrinsics.records import report_path_for, summary, write_intrinsics_outputs
    from calib.intrinsics.worst_view import explain_worst_view

    check_outputs({"--out": args.out, "the report beside --out": report_path_for(args.out)},
                  {"--images": _image_files(args.images), "--detections": args.detections, "--board": args.board})
    options = _model_options(args)
    if args.images:
        board = resolve_board(args.board, args.pattern, args.square)
        print(f"detecting {board.label()} in {total} images", file=out)
        run = calibrate_from_images(
            args.images, board, options, args.detector, args.jobs, _progress(total, not args.json, out),
            args.working_distance,
        )
    else:
        run = calibrate_from_detections(args.detections, options, args.working_distance)
    camera_path, report_path = write_intrinsics_outputs(run, args.out, args.camera_name, not args.no_report)
    if args.json:
        print(json.dumps(summary(run), indent=2))
        if not run.verdict.passed:
            raise CheckFailed(f"{'; '.join(run.verdict.failures)}; camera file not written (report: {report_path})")
        return 0
    result = run.result
    K = result.camera_matrix
    sd = result.std_devs
    refused = len(run.detection.refused) if run.detection else 0
    print(f"views used: {len(result.used)}, rejected: {len(result.rejected)}, grids refused: {refused}, "
          f"board not found: {len(run.not_found)}")
    for fit in result.rejected:
        print(f"  rejected {fit.view.name}: {fit.rms_px:.3f} px")
    print(f"RMS reprojection error: {result.rms_px:.4f} px")
    print(f"fx {K[0, 0]:.3f} (+-{sd['fx']:.3f})  fy {K[1, 1]:.3f} (+-{sd['fy']:.3f}) px")
    print(f"cx {K[0, 2]:.3f} (+-{sd['cx']:.3f})  cy {K[1, 2]:.3f} (+-{sd['cy']:.3f}) px")
    print(f"distortion ({result.options.ros_model}): " + " ".join(f"{v:+.5f}" for v in result.dist_coeffs))
    worst = explain_worst_view(result)
    if worst:
        print(worst["explanation"])
    for finding in run.findings:
        print(f"weak data: {finding.message}. Advice: {finding.advice}")
    if run.model_choice is not None:
        print(run.model_choice.sentence())
    _print_image_map("projection uncertainty", run.uncertainty.summary(),
                     f" (1-sigma at {run.working_distance_m:.2f} m)")
    if run.cross_validation is not None:
        _print_image_map("cross-validation difference", run.cross_validation.summary(), " (two halves of the views)")
    if not run.verdict.passed:
        raise CheckFailed(f"{'; '.join(run.verdict.failures)}; camera file not written (report: {report_path})")
    print(f"wrote {camera_path}" + (f" and {report_path}" if report_path else ""))
    return 0


def _print_handeye(run) -> None:
    import numpy as np
    from scipy.spatial.transform import Rotation

    from calib.transforms import transform_distance

    print(f"views used: {len(run.used)}, excluded: {len(run.excluded)}, board not found: {len(run.not_found)}, "
          f"half-turned board orders resolved: {len(run.turned)}")
    for entry in run.excluded:
        print(f"  excluded {entry['image']}: {entry['reason']}")
    for name in run.not_found:
        print(f"  {name}: board not found")
    for name in run.flipped:
        print(f"  {name}: tag pose from IPPE's other solution, the one that agrees with the robot motion")
    def pose_cells(X) -> str:
        rotvec = np.degrees(Rotation.from_matrix(X[:3, :3]).as_rotvec())
        return "".join(f"{v:9.3f}" for v in (*(X[:3, 3] * 1000), *rotvec))

    print(f"{run.names.x} by method (translation mm, rotation vector deg):")
    print(f"{'method':12}" + "".join(f"{h:>9}" for h in ("x", "y", "z", "rx", "ry", "rz"))
          + "".join(f"{h:>12}" for h in ("spread mm", "spread deg", "vs ref mm", "vs ref deg")))
    for name, entry in run.methods.items():
        if entry is None:
            print(f"{name:12}{'failed':>9}")
            continue
        X, c = entry["X"], entry["consistency"]
        dt, dr = transform_distance(X, run.X)
        print(f"{name:12}{pose_cells(X)}{c['translation_rms_mm']:12.3f}{c['rotation_rms_deg']:12.4f}"
              f"{dt * 1000:12.3f}{np.degrees(dr):12.4f}")
    print(f"{'refined':12}{pose_cells(run.X)}")
    print(f"  spread: RMS scatter of the {run.names.y} the views imply through that method's {run.names.x} (small: "
          f"the views agree)\n  vs ref: distance to the refined {run.names.x}; half-turned board orders: views whose "
          f"symmetric board was\n  detected from the opposite corner, reordered to agree with the robot's motion")
    sigma_t = " ".join(f"{v * 1000:.3f}" for v in run.sigma_translation_m)
    sigma_r = " ".join(f"{np.degrees(v):.4f}" for v in run.sigma_rotation_rad)
    print(f"1-sigma: translation {sigma_t} mm, rotation {sigma_r} deg")
    if run.per_view_rms_px:
        for label, table in (("measured", run.per_view_rms_px), ("corrected", run.per_view_corrected_rms_px)):
            values = np.array(list(table.values()))
            print(f"per-view reprojection through the {label} robot poses: median {np.median(values):.3f} px, "
                  f"max {values.max():.3f} px")
    _print_noise(run)
    if run.intrinsics_decision is not None:
        print(run.intrinsics_decision.sentence())
    _print_leave_one_out(run.leave_one_out)
    for verdict in run.input_checks:
        print(verdict.summary())
    for warning in run.warnings:
        print(f"warning: {warning}")


def _print_noise(run) -> None:
    sigmas, estimated = run.refinement.noise["sigmas"], run.refinement.noise["estimated"]
    if "pixel" in sigmas:
        print(f"pixel noise: {sigmas['pixel']:.3f} px per coordinate ({'estimated' if 'pixel' in estimated else 'given'})")
    if run.robot_noise is not None:
        n = run.robot_noise
        what = "robot and detector pose error at the board" if n["includes_detector_error"] else "robot pose error"
        print(f"{what}: {n['translation_rms_mm']:.3f} mm / {n['rotation_rms_deg']:.4f} deg RMS "
              f"({'estimated from the data' if n['estimated'] else 'given'})")
        if n["includes_detector_error"]:
            from calib.handeye.pipeline import pose_error_sources

            print(f"  of which {pose_error_sources(n)}")


def _print_leave_one_out(table) -> None:
    if not table:
        return
    print("leave-one-out (each view predicted from the others through its measured robot pose):")
    print(f"  {'method':12}{'px':>9}{'mm':>9}{'deg':>9}")
    for name, row in table.items():
        px = "-" if row["reprojection_rms_px"] is None else f"{row['reprojection_rms_px']:.3f}"
        print(f"  {name:12}{px:>9}{row['translation_rms_mm']:9.3f}{row['rotation_rms_deg']:9.4f}")


def cmd_handeye(args) -> int:
    import numpy as np
    from calib.boards import resolve_board
    from calib.files import check_outputs
    from calib.handeye.joint_intrinsics import refined_camera_path
    from calib.handeye.pipeline import calibrate_handeye
    from calib.handeye.records import handeye_mapping, report_path_for, write_handeye_outputs
    from calib.handeye.refine import RefinementOptions
    from calib.handeye.ros_publish import DEFAULT_PARENT_FRAMES, check_frames, launch_snippet, static_publisher_command

    frames = (DEFAULT_PARENT_FRAMES[args.setup] if args.parent_frame is None else args.parent_frame, args.child_frame)
    check_frames(*frames)
    if args.images:
        _count_images(args.images, sys.stderr if args.json else sys.stdout)
    refined_camera = refined_camera_path(args.out, args.intrinsics) if args.images and args.intrinsics else None
    check_outputs({"--out": args.out, "the report beside --out": None if args.no_report else report_path_for(args.out),
                   "the refined camera file beside --out": refined_camera},
                  {"--poses": args.poses, "--intrinsics": args.intrinsics, "--camera-poses": args.camera_poses,
                   "--images": _image_files(args.images), "--board": args.board})
    board = resolve_board(args.board, args.pattern, args.square, args.tag) if args.images else None
    options = RefinementOptions(
        robot_pose_corrections=not args.no_robot_corrections,
        robot_sigma_m=None if args.robot_sigma_mm is None else args.robot_sigma_mm / 1000,
        robot_sigma_rad=None if args.robot_sigma_deg is None else np.radians(args.robot_sigma_deg),
        refine_intrinsics=args.refine_intrinsics,
        pixel_sigma_px=args.pixel_sigma_px,
    )
    run = calibrate_handeye(args.poses, args.intrinsics, board, args.images, args.camera_poses, args.setup, options,
                            args.detector, with_leave_one_out=not args.no_leave_one_out, force=args.force)
    out, report = write_handeye_outputs(run, args.out, args.intrinsics, args.images is None, frames,
                                        not args.no_report)
    if args.json:
        mapping = handeye_mapping(run, args.intrinsics, args.images is None, frames)
        print(json.dumps(mapping, indent=2))
        return 0
    _print_handeye(run)
    print(f"wrote {out}" + (f" and {report}" if report else ""))
    if run.intrinsics_decision is not None and run.intrinsics_decision.refined:
        print(f"wrote {refined_camera}: the camera model refined with this hand-eye (use it with {out}; "
              f"{args.intrinsics} is unchanged)")
    if args.print == "ros2":
        print(f"\n# publish {run.names.x} ({frames[0]} -> {frames[1]}) on /tf_static:")
        print(static_publisher_command(run.X, *frames))
        print("\n# or in a launch file:")
        print(launch_snippet(run.X, *frames))
    return 0


def _print_verification(run, kind) -> None:
    import numpy as np

    result = run.result
    print(f"{'image':16}{'RMS px':>9}{'max px':>9}{'RMS mm':>9}{'max mm':>9}{'excess mm':>11}")
    for view in result.views:
        print(f"{view.name:16}{view.rms_px:9.3f}{view.max_px:9.3f}{view.rms_m * 1000:9.3f}{view.max_m * 1000:9.3f}"
              f"{view.excess_m * 1000:11.3f}")
    for name in run.not_found:
        print(f"{name:16} board not found, skipped")
    print(f"{'all':16}{result.rms_px:9.3f}{result.max_px:9.3f}{result.rms_m * 1000:9.3f}{result.max_m * 1000:9.3f}"
          f"{result.excess_rms_m * 1000:11.3f}")
    print("  corners predicted through the whole chain vs detected; mm: at the corner's depth; excess: "
          "sqrt(chain RMS^2 - PnP RMS^2), the part a free board pose would not leave (the calibration's share)")
    camera, board = result.camera_change, result.board_change
    print(f"camera on the flange: moved {camera.translation_m * 1000:.2f} mm (+-{camera.translation_se_m * 1000:.2f})"
          f" / {np.degrees(camera.rotation_rad):.3f} deg (+-{np.degrees(camera.rotation_se_rad):.3f})")
    print(f"board on the table:   moved {board.translation_m * 1000:.2f} mm (+-{board.translation_se_m * 1000:.2f})"
          f" / {np.degrees(board.rotation_rad):.3f} deg (+-{np.degrees(board.rotation_se_rad):.3f})")
    if result.focal_change_relative is not None:
        print(f"focal length: {result.focal_change_relative * 100:+.3f} % (+-{result.focal_change_se * 100:.3f})")
    for failure in result.failures:
        print(f"  fail: {failure}")
    for warning in run.warnings:
        print(f"warning: {warning}")
    print(f"{kind} {'PASS' if result.passed else 'FAIL'}: {result.diagnosis}")
    print(f"wrote {run.record_path} (log: {run.log_path})")


def _capture_live(args):
    """Drive the robot through the check poses and grab the frames; returns (images folder, poses file)."""
    from calib.capture.session import flange_pose
    from calib.frame_sources.recording import open_camera
    from calib.validation.capture import capture_check_views, read_check_poses
    from grasp.robot.link import RobotLink
    from sim.cell_camera import CellFrameSource

    if not (args.robot_host and args.check_poses):
        raise InputError("--live needs --robot-host and --check-poses")
    if args.images or args.poses:
        raise InputError("--live captures its own views: give no --images or --poses")
    check_poses = read_check_poses(args.check_poses)
    capture_dir = _drift_capture_dir(args)
    print(f"capturing {len(check_poses)} check views on {args.robot_host} into {capture_dir}")
    with RobotLink(args.robot_host, timeout_s=args.timeout) as link:
        # without --camera: the simulated cell's camera rendered in this process from the flange pose
        camera = open_camera(args.camera, args.record) if args.camera else CellFrameSource(lambda: flange_pose(
            link.state()))
        try:
            return capture_check_views(link, camera, check_poses, capture_dir)
        finally:
            camera.close()


def _drift_capture_dir(args):
    """Where `calib drift --live` writes its check views: --capture-dir, or drift_capture/ beside --handeye."""
    from pathlib import Path

    return Path(args.capture_dir or Path(args.handeye).with_name("drift_capture"))


def cmd_verify(args) -> int:
    from calib.boards import resolve_board
    from calib.files import check_outputs
    from calib.validation.pipeline import run_verification
    from calib.validation.record import default_record_path, log_path_for

    live = getattr(args, "live", False)
    record = args.out or default_record_path(args.handeye)
    outputs = {"--out" if args.out else "the record beside --handeye": record,
               "the log beside the record": log_path_for(record)}
    if live:
        outputs.update({"poses.yaml in the capture folder": _drift_capture_dir(args) / "poses.yaml",
                        "--record": args.record})
    check_outputs(outputs, {"--intrinsics": args.intrinsics, "--handeye": args.handeye, "--poses": args.poses,
                            "--images": _image_files(args.images), "--board": args.board,
                            "--check-poses": getattr(args, "check_poses", None),
                            "--camera": _recording(getattr(args, "camera", None))})
    if live:
        RobotError = _robot_errors()
        try:
            args.images, args.poses = _capture_live(args)
        except (RobotError, TimeoutError) as exc:
            print(f"error: --robot-host {args.robot_host}: {' '.join(str(exc).split())}", file=sys.stderr)
            return 1
    elif not (args.images and args.poses):
        raise InputError("give --poses and --images (or, for calib drift, --live)")
    _count_images(args.images, sys.stderr if args.json else sys.stdout)
    board = resolve_board(args.board, args.pattern, args.square) if (args.board or args.pattern) else None
    run = run_verification(args.command, args.intrinsics, args.handeye, args.poses, args.images, board, args.out,
                           detector=args.detector, allow_training_views=args.allow_training_views)
    if args.json:
        print(json.dumps(run.record, indent=2))
    else:
        _print_verification(run, args.command)
    return 0 if run.result.passed else 1


def cmd_status(args) -> int:
    from calib.camera_file import read_camera_file
    from calib.handeye.handeye_file import read_handeye_file
    from calib.validation.gate import GateRefused, require_verified
    from calib.validation.record import default_record_path

    camera = read_camera_file(args.intrinsics)
    handeye = read_handeye_file(args.handeye)
    record_path = args.record or default_record_path(args.handeye)
    rms = f"RMS {camera.rms_px:.3f} px" if camera.rms_px is not None else "no RMS recorded"
    print(f"intrinsics: {args.intrinsics} (sha256 {camera.source_sha256[:12]}, {camera.spelling}, {rms})")
    print(f"hand-eye:   {args.handeye} (sha256 {handeye.sha256[:12]}, {handeye.setup})")
    print(f"record:     {record_path}")
    try:
        chain = require_verified(args.intrinsics, args.handeye, record_path, args.max_age_h * 3600)
    except GateRefused as refusal:
        if refusal.code in ("malformed", "edited"):
            raise InputError(str(refusal)) from None
        print(f"state:      NOT VERIFIED ({refusal.code}): {refusal}")
        return 1
    print(f"state:      verified at {chain.verified_at.isoformat()} by calib {chain.record['kind']} on "
          f"{chain.record['host']}; expires {chain.expires_at.isoformat()}")
    return 0


def cmd_sample_boards(args) -> int:
    from pathlib import Path

    from calib.files import refuse_existing_data
    from sim.handeye_cell import generate_charuco_cell_samples, generate_handeye_samples, generate_noisy_handeye_samples
    from sim.sample_intrinsics import ID_BOARD_SETS, generate_id_board_samples, generate_intrinsics_samples
    from sim.tag_cell import generate_tag_cell_samples
    from sim.validation_sets import generate_validation_sets

    if not args.force:
        refuse_existing_data(args.out, ("intrinsics", "handeye", "handeye_noisy", "handeye_charuco", "handeye_tag",
                                        "validation", *(folder for folder, *_ in ID_BOARD_SETS)))
    for truth in (generate_intrinsics_samples(Path(args.out) / "intrinsics", seed=args.seed),
                  generate_handeye_samples(Path(args.out) / "handeye", seed=args.seed + 1),
                  generate_noisy_handeye_samples(Path(args.out) / "handeye_noisy", seed=args.seed + 3),
                  *generate_id_board_samples(args.out, seed=args.seed + 3),
                  generate_charuco_cell_samples(Path(args.out) / "handeye_charuco", seed=args.seed + 5),
                  generate_tag_cell_samples(Path(args.out) / "handeye_tag", seed=args.seed + 8)):
        print(f"wrote {truth.parent} (ground truth: {truth.name})")
    print(f"wrote {generate_validation_sets(Path(args.out) / 'validation', seed=args.seed + 2)}")
    return 0


def cmd_frames_export(args) -> int:
    from calib.files import check_outputs
    from calib.frame_sources.export import export_frames, named_outputs
    from calib.frame_sources.recording import open_camera

    check_outputs({"--record": args.record, **named_outputs(args.out)}, {"--camera": _recording(args.camera)})
    source = open_camera(args.camera, record=args.record)
    try:
        frames = export_frames(source, args.out, args.every, args.limit,
                               lambda name, frame: print(f"  {name}: t {frame.timestamp_s:.6f} s"))
    finally:
        source.close()
    print(f"wrote {frames} and the images beside it")
    return 0


def _capture_station_line(outcome) -> str:
    head = f"[{outcome.index:2d}/{outcome.total}] {outcome.station.name}: {outcome.station.describe()}; moved " \
           f"{outcome.move_s:.1f} s; "
    if outcome.view is None:
        return head + f"SKIPPED: {outcome.problem}"
    view = outcome.view
    retried = f" ({outcome.problem})" if view.retried else ""
    return head + f"{view.view.point_count} corners, frame t {view.timestamp_s:.3f} s{retried}"


def cmd_capture(args) -> int:
    from pathlib import Path

    import numpy as np
    from calib.boards import resolve_board
    from calib.capture.prepare import NOMINAL_T_EE_CAM_POSE
    from calib.files import check_outputs
    from calib.frame_sources.recording import open_camera
    from grasp.motion.scene import default_scene, load_scene
    from grasp.robot.link import RobotLink

    if args.setup == "eye-to-hand" and args.mount_guess is None:
        raise InputError("--setup eye-to-hand needs --mount-guess (T_base_cam: x,y,z,rx,ry,rz)")
    mount = np.array(args.mount_guess) if args.mount_guess else NOMINAL_T_EE_CAM_POSE
    board_pose = np.array(args.board_pose) if args.board_pose else None
    board = resolve_board(args.board, args.pattern, args.square)
    scene = load_scene(args.scene) if args.scene else default_scene()
    check_outputs({"--record": args.record, "poses.yaml in --out": Path(args.out) / "poses.yaml"},
                  {"--camera": _recording(args.camera), "--board": args.board, "--scene": args.scene})
    RobotError = _robot_errors()
    camera = open_camera(args.camera, record=args.record)
    try:
        try:
            link = RobotLink(args.robot, timeout_s=args.timeout).connect()
        except RobotError as exc:
            raise InputError(f"--robot {args.robot}: {exc}") from None
        try:
            return _capture_run(args, link, camera, board, scene, mount, board_pose)
        except (RobotError, TimeoutError) as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 1
        finally:
            link.close()
    finally:
        camera.close()


def _capture_run(args, link, camera, board, scene, mount, board_pose) -> int:
    from pathlib import Path

    from calib.capture.prepare import prepare_capture
    from calib.capture.session import CaptureSession

    out, RobotError = Path(args.out), _robot_errors()
    plan = prepare_capture(link, camera, board, scene, args.stations, args.distance, args.tilt, args.setup, mount,
                           board_pose, args.clearance, args.seed, args.detector)
    where = "given" if board_pose is not None else "from the first view"
    Y = plan.rig.Y[:3, 3]
    print(f"robot {args.robot}: {link.arm.name.upper()} (controller {'.'.join(map(str, link.version[:2]))}); "
          f"camera {camera.spec}: fx {plan.camera_model.camera_matrix[0, 0]:.1f} px")
    print(f"board {board.label()} at [{Y[0]:+.3f} {Y[1]:+.3f} {Y[2]:+.3f}] m ({where}, {args.setup})")
    duration = sum(move.duration_s for move in plan.moves)
    print(f"{len(plan.stations)} stations reachable, {len(plan.unreachable)} unreachable; planned path "
          f"{plan.joint_path_rad:.2f} rad of joint motion, {plan.flange_path_m:.2f} m of flange travel, "
          f"{duration:.1f} s of motion (collision-free at {plan.planner.checker.clearance_m * 1000:.0f} mm)")
    for number, (planned, move) in enumerate(zip(plan.stations, plan.moves), 1):
        print(f"  {number:2d} {planned.station.name}: {planned.station.describe()}; reachable, move "
              f"{move.duration_s:.1f} s, clearance {move.min_clearance_m * 1000:.0f} mm")
    for planned in plan.unreachable:
        print(f"  -- {planned.station.name}: {planned.station.describe()}; UNREACHABLE: {planned.reason}")
    if args.dry_run:
        print("dry run: nothing moved")
        return 0
    session = CaptureSession(link, camera, board, plan, out, args.detector,
                             {"robot": args.robot, "camera": camera.spec, "setup": args.setup,
                              "board": board.describe()})
    bar = _capture_bar(len(plan.stations))
    last_advice = []

    def on_station(outcome):
        nonlocal last_advice
        lines = [_capture_station_line(outcome)]
        if outcome.advice != last_advice:
            lines += [f"    advice: {line}" for line in outcome.advice] or ["    advice: none - the set is "
                                                                           "sufficient for intrinsics and hand-eye"]
            last_advice = outcome.advice
        for line in lines:
            (bar.write(line) if bar else print(line, flush=True))
        if bar:
            bar.update(1)

    try:
        views = session.run(on_station)
    except KeyboardInterrupt:
        print(f"interrupted: {len(session.views)} views kept in {session.poses_path} and {out / 'images'} "
              "(calib handeye reads them)")
        return 130
    except (RobotError, TimeoutError) as exc:
        print(f"error: {exc}; {len(session.views)} views kept in {session.poses_path}", file=sys.stderr)
        return 1
    finally:
        if bar:
            bar.close()
    print(f"captured {len(views)} of {len(plan.stations)} stations: wrote {out / 'images'} and {session.poses_path}")
    if args.no_solve:
        return 0
    common = ["--board", args.board] if args.board else []
    return _run_steps(build_calib_parser, "calib", [
        ("intrinsics", ["intrinsics", "--images", f"{out}/images", "--out", f"{out}/camera.yaml", *common]),
        ("hand-eye", ["handeye", "--poses", f"{out}/poses.yaml", "--images", f"{out}/images", "--intrinsics",
                      f"{out}/camera.yaml", "--setup", args.setup, "--out", f"{out}/handeye.yaml", *common]),
    ])


def _capture_bar(total):
    """A tqdm progress bar on a terminal (None otherwise)."""
    if not sys.stderr.isatty():
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="station", file=sys.stderr, leave=False)


def cmd_export(args) -> int:
    from calib.camera_export import export_text
    from calib.camera_file import read_camera_file
    from calib.files import atomic_write_text, refuse_overwriting_inputs

    refuse_overwriting_inputs({"--out": args.out}, {"--intrinsics": args.intrinsics})
    text, note = export_text(read_camera_file(args.intrinsics), args.format, args.force)
    if args.out:
        atomic_write_text(args.out, text)
        print(f"wrote {args.out} ({args.format}" + (f"; {note})" if note else ")"))
    else:
        print(text, end="" if text.endswith("\n") else "\n")
    return 0


def _run_steps(parser_factory, prog, steps) -> int:
    """Run (title, argv) steps of a console script in order; stop at the first non-zero exit code."""
    for title, argv in steps:
        print(f"\n== {title}: {prog} {' '.join(argv)}")
        step = parser_factory().parse_args(argv)
        code = step.func(step)
        if code != 0:
            return code
    return 0


def cmd_demo(args) -> int:
    from calib.boards import DEFAULT_BOARD_FILE

    samples = DEFAULT_BOARD_FILE.parent
    out = args.out
    steps = [
        ("calib intrinsics on the sample boards",
         ["intrinsics", "--images", f"{samples}/intrinsics", "--out", f"{out}/camera.yaml"]),
        ("calib handeye on the simulated cell",
         ["handeye", "--poses", f"{samples}/handeye/poses.yaml", "--images", f"{samples}/handeye/images",
          "--intrinsics", f"{out}/camera.yaml", "--out", f"{out}/handeye.yaml"]),
        ("calib validate on fresh check views",
         ["validate", "--intrinsics", f"{out}/camera.yaml", "--handeye", f"{out}/handeye.yaml",
          "--poses", f"{samples}/validation/ok/poses.yaml", "--images", f"{samples}/validation/ok/images"]),
        ("calib status", ["status", "--intrinsics", f"{out}/camera.yaml", "--handeye", f"{out}/handeye.yaml"]),
    ]
    code = _run_steps(build_calib_parser, "calib", steps)
    if code != 0:
        return code
    if args.robot_host:
        status = ["robot", "status", "--host", args.robot_host]
        return _run_steps(build_grasp_parser, "grasp", [("robot status", status)])
    import math

    from sim.cell.launch import start_cell_process
    from sim.cell.world_client import WorldClient

    host = args.cell_host
    print(f"\n== no robot named: the simulated cell (UR5 emulator, PGI emulator, physics, camera) on {host}")
    with start_cell_process(host, seed=DEMO_CELL_SEED) as cell:
        code = _run_steps(build_grasp_parser, "grasp", [
            ("robot status", ["robot", "status", "--host", host, "--timeout", "30"]),
            ("gripper init", ["gripper", "init", "--host", host]),
            ("pick a tube into the destination rack",
             ["pick", "--robot", host, "--gripper", host, "--camera", f"sim:{host}", "--intrinsics",
              f"{out}/camera.yaml", "--handeye", f"{out}/handeye.yaml", "--method", DEMO_METHOD, "--place", "0,0",
              "--log", f"{out}/picks.jsonl", "--png-dir", f"{out}", "--timeout", "30"]),
        ])
        if code != 0:
            return code
        with WorldClient(cell.host) as world:
            placed = [t for t in world.tubes() if t["slot"] and t["slot"]["rack"] == "destination"]
    print("\n== read back from the simulated world")
    for tube in placed:
        print(f"tube {tube['id']} stands in destination slot {tube['slot']['row']},{tube['slot']['col']} "
              f"(tilt {math.degrees(tube['tilt_rad']):.1f} deg)")
    if not placed:
        print("FAIL: no tube stands in the destination rack", file=sys.stderr)
        return 1
    return 0


DEMO_CELL_SEED, DEMO_METHOD = 0, "geometric"  # FDC + geometric cues: 83 % in the trials, FDC alone 54 %


def build_calib_parser() -> argparse.ArgumentParser:
    from calib.detector_names import DETECTORS, DISTORTION_MODEL_NAMES

    parser = num.OneLineParser(prog="calib", description="Camera and hand-eye calibration for the UR5 cell")
    commands = parser.add_subparsers(dest="command", required=True)

    intr = commands.add_parser("intrinsics", help="Zhang intrinsics from checkerboard images")
    intr.add_argument("--images", help="folder of images or a glob such as 'shots/left*.jpg'")
    intr.add_argument("--detections", help="YAML/JSON corner detections from another detector")
    _add_board_options(intr)
    intr.add_argument("--out", default="camera.yaml", type=num.output_file,
                      help="camera file to write (default camera.yaml)")
    intr.add_argument("--camera-name", default="camera", help="camera_name in the ROS file")
    intr.add_argument("--distortion", choices=DISTORTION_MODEL_NAMES,
                      help="distortion model (default plumb_bob; without any model option, k3 and the tangential "
                      "terms are fixed automatically when the data are too weak for them)")
    intr.add_argument("--fix-aspect", action="store_true", help="estimate fx = fy")
    intr.add_argument("--zero-tangential", action="store_true", help="fix p1 = p2 = 0")
    intr.add_argument("--fix-k3", action="store_true", help="fix k3 = 0")
    intr.add_argument("--detector", choices=DETECTORS, default="classic",
                      help="first corner detector tried (the other is the fallback; default classic)")
    intr.add_argument("--jobs", type=num.bounded(limits.JOBS), help="detection threads (default: all cores)")
    intr.add_argument("--working-distance", type=num.bounded(limits.WORKING_DISTANCE_M),
                      help="distance (m) for the projection uncertainty map (default: the median board distance)")
    intr.add_argument("--no-report", action="store_true", help="skip the PNG report (a failed fit still gets it)")
    intr.add_argument("--json", action="store_true", help="print a machine-readable summary on stdout")
    intr.set_defaults(func=cmd_intrinsics)

    he = commands.add_parser("handeye", help="hand-eye calibration: T_ee_cam (eye-in-hand) or T_base_cam")
    he.add_argument("--poses", required=True, help="robot flange poses (YAML), paired with images by name")
    he.add_argument("--images", help="folder or glob of board images")
    he.add_argument("--camera-poses", help="board poses T_cam_board from another detector, instead of --images")
    he.add_argument("--intrinsics", help="camera.yaml (required with --images)")
    _add_board_options(he)
    he.add_argument("--tag", help="a single AprilTag as the target instead of a board: FAMILY:ID:SIZE_M, e.g. "
                    "36h11:3:0.048 (size: the black square's edge in metres)")
    he.add_argument("--setup", choices=["eye-in-hand", "eye-to-hand"], default="eye-in-hand")
    he.add_argument("--out", default="handeye.yaml", type=num.output_file)
    he.add_argument("--no-robot-corrections", action="store_true",
                    help="treat the robot poses as exact (no per-view pose corrections)")
    he.add_argument("--robot-sigma-mm", type=num.bounded(limits.ROBOT_SIGMA_MM),
                    help="robot pose error per axis, translation (mm; default: "
                    "estimated from the data)")
    he.add_argument("--robot-sigma-deg", type=num.bounded(limits.ROBOT_SIGMA_DEG),
                    help="robot pose error per axis, rotation (deg; default: "
                    "estimated from the data)")
    intrinsics_mode = he.add_mutually_exclusive_group()
    intrinsics_mode.add_argument("--refine-intrinsics", dest="refine_intrinsics", action="store_true", default=None,
                                 help="always refine K and distortion with the chain (default: when held-out views "
                                 "say it predicts better)")
    intrinsics_mode.add_argument("--no-refine-intrinsics", dest="refine_intrinsics", action="store_false",
                                 help="hold K and distortion as the camera file gives them")
    he.add_argument("--pixel-sigma-px", type=num.bounded(limits.PIXEL_SIGMA_PX),
                    help="corner noise per coordinate (default: estimated)")
    he.add_argument("--no-leave-one-out", action="store_true", help="skip the leave-one-out table (one refit per "
                    "view)")
    he.add_argument("--no-report", action="store_true", help="skip the PNG report beside --out")
    he.add_argument("--detector", choices=DETECTORS, default="classic")
    he.add_argument("--parent-frame", help="ROS name of X's parent frame (default tool0; eye-to-hand: base)")
    he.add_argument("--child-frame", default="camera_color_optical_frame",
                    help="ROS name of the camera frame (default camera_color_optical_frame)")
    he.add_argument("--print", choices=["ros2"], help="also print the ROS 2 static_transform_publisher command and a "
                    "launch snippet")
    he.add_argument("--force", action="store_true", help="write the result even when the input checks fail "
                    "(intrinsics that do not fit the images, poses that fit another convention), with a warning")
    he.add_argument("--json", action="store_true")
    he.set_defaults(func=cmd_handeye)

    for name, text in (("validate", "verify a calibration against fresh views through the whole chain"),
                       ("drift", "the pre-shift drift check on a short set of check views, with a diagnosis")):
        check = commands.add_parser(name, help=text)
        check.add_argument("--intrinsics", required=True, help="camera.yaml")
        check.add_argument("--handeye", required=True, help="handeye.yaml")
        check.add_argument("--poses", help="flange poses of the fresh views (same schema as handeye)")
        check.add_argument("--images", help="folder or glob of the fresh views")
        _add_board_options(check)
        check.add_argument("--out", type=num.output_file,
                           help="verification record (default: verification.yaml beside handeye.yaml)")
        check.add_argument("--detector", choices=DETECTORS, default="classic")
        check.add_argument("--allow-training-views", action="store_true", help="check views that the calibration "
                           "was solved from, with a warning (refused by default: they cannot show its error)")
        check.add_argument("--json", action="store_true", help="print the record as JSON")
        check.set_defaults(func=cmd_verify)
    drift = commands.choices["drift"]
    drift.add_argument("--live", action="store_true", help="capture the check views now: move the robot through "
                       "--check-poses and grab a frame at each from --camera (default: the simulated cell's camera, "
                       "in process)")
    drift.add_argument("--robot-host", help="the robot to drive for --live (always given explicitly)")
    drift.add_argument("--timeout", type=num.bounded(limits.TIMEOUT_S), default=10.0,
                       help="robot connect and move timeout in s "
                       "(default 10)")
    drift.add_argument("--check-poses", help="stored check poses (YAML: check_poses: [{name, q}])")
    drift.add_argument("--capture-dir", type=num.output_folder,
                       help="where --live writes its views (default: drift_capture/ beside handeye)")
    _add_camera_options(drift, required=False)

    capture = commands.add_parser("capture", help="drive the robot through calibration stations and grab a view "
                                  "at each; then intrinsics and hand-eye")
    capture.add_argument("--robot", required=True, help="robot controller address (always given explicitly)")
    _add_camera_options(capture)
    _add_board_options(capture)
    capture.add_argument("--out", required=True, type=num.output_folder,
                         help="folder for images/, poses.yaml, camera.yaml, handeye.yaml")
    capture.add_argument("--stations", type=num.bounded(limits.STATIONS), default=18,
                         help="number of stations (default 18)")
    capture.add_argument("--distance", type=num.bounded(limits.STANDOFF_M), default=0.45,
                         help="camera-board distance in m (default 0.45; "
                         "stations spread +-15 %%)")
    capture.add_argument("--tilt", type=num.bounded(limits.TILT_DEG), default=40.0,
                         help="largest tilt in deg (stations 20..TILT, "
                         "default 40)")
    capture.add_argument("--setup", choices=["eye-in-hand", "eye-to-hand"], default="eye-in-hand")
    capture.add_argument("--mount-guess", type=num.pose,
                         help="rough X of the chain, x,y,z,rx,ry,rz (m, rad): T_ee_cam "
                         "(default: the cell's bracket drawing) or, eye-to-hand, T_base_cam")
    capture.add_argument("--board-pose", type=num.pose,
                         help="board pose x,y,z,rx,ry,rz instead of measuring it in a first view: "
                         "T_base_board (eye-in-hand) or T_ee_board (eye-to-hand)")
    capture.add_argument("--scene", help="collision scene YAML (default: the cell's table, rack and tubes)")
    capture.add_argument("--clearance", type=num.bounded(limits.CLEARANCE_M),
                         help="minimum clearance in m (default: the scene's)")
    capture.add_argument("--dry-run", action="store_true", help="list the stations, their reachability and the "
                         "planned path, without moving")
    capture.add_argument("--no-solve", action="store_true", help="only capture; do not run intrinsics and hand-eye")
    capture.add_argument("--timeout", type=num.bounded(limits.TIMEOUT_S), default=10.0,
                         help="robot connect timeout in s (default 10)")
    capture.add_argument("--detector", choices=DETECTORS, default="classic")
    capture.add_argument("--seed", type=num.bounded(limits.SEED), default=0, help="station shuffle seed (default 0)")
    capture.set_defaults(func=cmd_capture)

    frames = commands.add_parser("frames", help="camera frames as files").add_subparsers(dest="frames_command",
                                                                                      required=True)
    export = frames.add_parser("export", help="write a camera's frames as PNG images (+ 16-bit depth in mm, "
                               "timestamps, factory intrinsics) for calib intrinsics, OpenCV or mrcal")
    _add_camera_options(export)
    export.add_argument("--out", required=True, type=num.output_folder,
                        help="folder to write (images/, depth/, frames.yaml)")
    export.add_argument("--every", type=num.bounded(limits.COUNT), default=1, help="keep every N-th frame (default 1)")
    export.add_argument("--limit", type=num.bounded(limits.COUNT),
                        help="stop after N frames (needed for a live camera)")
    export.set_defaults(func=cmd_frames_export)

    status = commands.add_parser("status", help="calibration files, their verification state and its expiry")
    status.add_argument("--intrinsics", required=True)
    status.add_argument("--handeye", required=True)
    status.add_argument("--record", help="verification record (default: beside handeye.yaml)")
    status.add_argument("--max-age-h", type=num.bounded(limits.SHIFT_H), default=12.0,
                        help="shift length in hours (default 12)")
    status.set_defaults(func=cmd_status)

    export = commands.add_parser("export", help="write a camera file in another tool's format (OpenCV FileStorage, "
                                 "Kalibr camchain, ROS camera_info)")
    export.add_argument("--intrinsics", required=True, help="camera file (ours, ROS, OpenCV or Kalibr)")
    export.add_argument("--format", required=True, choices=["opencv", "kalibr", "ros"])
    export.add_argument("--out", type=num.output_file, help="file to write (default: print on stdout)")
    export.add_argument("--force", action="store_true", help="kalibr: export even when refitting radtan to a model "
                        "with k3 moves pixels by more than 0.1 px (the shift is stated in the file)")
    export.set_defaults(func=cmd_export)

    samples = commands.add_parser("sample-boards", help="regenerate the simulated sample board images")
    samples.add_argument("--out", default="out/sample_boards", type=num.output_folder,
                         help="root of the sample sets (default out/sample_boards; the shipped sets are in "
                         "data/sample_boards)")
    samples.add_argument("--force", action="store_true", help="overwrite sample sets already in --out")
    samples.add_argument("--seed", type=num.bounded(limits.SEED), default=20261213)
    samples.set_defaults(func=cmd_sample_boards)

    demo = commands.add_parser("demo", help="run the main job on the embedded sample data")
    demo.add_argument("--out", default="out/demo", type=num.output_folder,
                      help="folder for the demo's calibration files")
    demo.add_argument("--robot-host", help="a real robot to read the status of (default: start the emulators)")
    demo.add_argument("--cell-host", default="127.0.0.2", help="loopback address for the simulated cell "
                      "(default 127.0.0.2)")
    demo.set_defaults(func=cmd_demo)
    return parser


def _quiet_opencv() -> None:
    """Keep OpenCV's own log lines off stderr (pymodbus's are silenced in grasp.gripper.pgi): our one-line errors
    say what went wrong."""
    import os

    os.environ.setdefault("OPENCV_LOG_LEVEL", "SILENT")
    if "cv2" in sys.modules:
        sys.modules["cv2"].utils.logging.setLogLevel(0)  # LOG_LEVEL_SILENT


def _run(parser_factory, argv) -> int:
    """Build the parser, parse argv (None: the process's command line), run the command; bad input exits 2 with one
    line, a failed check 1, Ctrl-C 130 with the line "interrupted" (calib.interrupts: handled from here on, and for
    the rest of the process when argv is None)."""
    from calib import interrupts

    with interrupts.handled(until_exit=argv is None):
        _quiet_opencv()
        args = parser_factory().parse_args(argv)
        try:
            with interrupts.raising():
                return args.func(args)
        except InputError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        except CheckFailed as exc:
            print(f"FAIL: {exc}", file=sys.stderr)
            return 1
        except OSError as exc:
            import errno

            from calib.file_names import name_too_long

            if exc.errno != errno.ENAMETOOLONG:  # a name too long for the file system, wherever it was first used
                raise
            print(f"error: {InputError(name_too_long(exc.filename) or 'path too long', exc.filename)}",
                  file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            print("interrupted", file=sys.stderr)
            return interrupts.interrupted_exit_code(until_exit=argv is None)


def main(argv=None) -> int:
    """Entry point of the `calib` console script."""
    return _run(build_calib_parser, argv)


# ---- grasp: one registration function per area, each adding its own subcommands ----


def cmd_complete(args) -> int:
    from dataclasses import replace

    from calib.files import refuse_overwriting_inputs
    from grasp.depth.files import complete_files
    from grasp.depth.pipeline import CompletionOptions

    refuse_overwriting_inputs({"--out": args.out}, {"--rgb": args.rgb, "--depth": args.depth,
                                                    "--intrinsics": args.intrinsics})
    options = replace(CompletionOptions(), solve_width_px=args.solve_width)
    summary = complete_files(args.rgb, args.depth, args.intrinsics, args.out, options, args.cues)
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    print(f"completed {summary['width_px']}x{summary['height_px']} px in {summary['seconds']:.3f} s: "
          f"{summary['missing_before_px']} px missing before, {summary['missing_after_px']} after; "
          f"transparent mask {summary['mask_px']} px ({summary['cues']} cues)")
    print(f"wrote {summary['out']}")
    return 0


def cmd_eval_depth(args) -> int:
    from dataclasses import replace

    from grasp.depth.evaluate import evaluate, format_table
    from grasp.depth.method_names import METHOD_NAMES
    from grasp.depth.pipeline import CompletionOptions

    names = METHOD_NAMES if args.method == "all" else (args.method,)
    out = sys.stderr if args.json else sys.stdout
    results = evaluate(args.dataset, names, replace(CompletionOptions(), solve_width_px=args.solve_width),
                       progress=lambda name: print(f"  {name}", file=out))
    if args.json:
        print(json.dumps(results, indent=2))
        return 0
    print(format_table(results))
    return 0


def cmd_tube_scenes(args) -> int:
    from calib.files import refuse_existing_data
    from grasp.depth.dataset import INTRINSICS_FILE
    from sim.tube_scenes import generate_tube_scenes

    width, height = args.size
    if not args.force:
        refuse_existing_data(args.out, (INTRINSICS_FILE,))
    prefixes = generate_tube_scenes(args.out, args.count, args.seed, (width, height), resume=not args.force)
    kept = args.count - len(prefixes)
    print(f"wrote {len(prefixes)} scenes ({width}x{height} px, seed {args.seed}) to {args.out}"
          + (f"; {kept} were already there (an interrupted run)" if kept else ""))
    return 0


def cmd_render_scenes(args) -> int:
    from sim.photoreal.dataset import render_scenes

    width, height = args.size
    done = [0]

    def progress(prefix):
        done[0] += 1
        print(f"  {prefix} ({done[0]} written)", flush=True)

    try:
        mix = tuple(float(v) for v in args.mix.split(","))
    except ValueError:
        mix = ()
    if len(mix) != 3 or not all(0 <= v <= 1 for v in mix) or abs(sum(mix) - 1) > 1e-6:
        raise InputError(f"--mix must be three odds that add up to 1, e.g. 0.5,0.15,0.35 (got {args.mix!r})")
    written = render_scenes(args.out, args.count, args.seed, args.jobs, (width, height), args.spp, args.start,
                            progress, mix, args.views, args.denoise)
    what = "photoreal frames" if args.views == 1 else f"rack scenes of {args.views} views"
    print(f"wrote {len(written)} {what} ({width}x{height} px, {args.spp} spp{', denoised' if args.denoise else ''}, "
          f"seed {args.seed}) to {args.out}; {args.count - len(written)} were already there")
    return 0


def cmd_train_cues(args) -> int:
    try:
        from grasp.learning.card import card_path, write_model_card
        from grasp.learning.train import TrainingOptions, train, written_files
    except ImportError as error:
        raise InputError(f"training needs PyTorch: pip install '.[train]' ({error})") from None
    from pathlib import Path

    from calib.files import check_outputs
    from grasp.learning.data import describe_folder

    if args.init and not Path(args.init).is_file():
        raise InputError("no such weights file (--init)", args.init)
    check_outputs({"--out": args.out, "the model card beside --out": card_path(args.out), **written_files(args.out)},
                  {"--init": args.init})
    options = TrainingOptions(epochs=args.epochs, steps_per_epoch=args.steps, batch=args.batch, width=args.width)
    bar = None
    if sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=args.epochs * args.steps, unit="step", file=sys.stderr)

    def progress(epoch, step, loss):
        if bar is not None:
            bar.update(1)
            bar.set_postfix(epoch=epoch, loss=f"{loss:.3f}")
        elif step == args.steps - 1:
            print(f"  epoch {epoch}: last loss {loss:.3f}", flush=True)

    try:
        record = train(args.data, args.out, options, args.resume, progress, args.init)
    except ValueError as error:
        raise InputError(str(error)) from None
    data = [describe_folder(folder) for folder in args.data]
    card = write_model_card(args.out, record, "grasp train-cues " + " ".join(sys.argv[2:]), data)
    best = record["best"]["validation"]
    print(f"wrote {args.out} ({record['parameters']} parameters) and {card}; best validation epoch "
          f"{record['best']['epoch']}: mask IoU {best['mask_iou']:.3f}, loss {best['total']:.3f}")
    return 0


def cmd_tube_top(args) -> int:
    from grasp.tubes import TubeTopOptions, grasp_target
    from grasp.tubes.files import tube_tops_from_files

    tops = tube_tops_from_files(args.depth, args.intrinsics, TubeTopOptions(min_confidence=args.min_confidence),
                                args.rack)
    target = grasp_target(tops, args.min_confidence)
    if args.json:
        print(json.dumps({"grasp_target": target.as_dict(), "tubes": [t.as_dict() for t in tops]}, indent=2))
        return 0
    print(f"{len(tops)} tube tops (camera frame, OpenCV axes):")
    print(f"{'#':>3}{'x mm':>9}{'y mm':>9}{'z mm':>9}{'radius mm':>11}{'height mm':>11}{'confidence':>12}")
    for i, top in enumerate(tops):
        x, y, z = top.centre_cam_m * 1000
        print(f"{i:3d}{x:9.1f}{y:9.1f}{z:9.1f}{top.radius_m * 1000:11.1f}{top.height_m * 1000:11.1f}"
              f"{top.confidence:12.2f}")
    x, y, z = target.centre_cam_m * 1000
    print(f"grasp point (highest confident top): [{x:.1f}, {y:.1f}, {z:.1f}] mm, confidence {target.confidence:.2f}")
    return 0


def cmd_locate_tubes(args) -> int:
    import numpy as np

    from grasp.tubes.recorded_views import locate_in_recorded_views

    located = locate_in_recorded_views(args.frames, args.intrinsics, args.handeye, args.layout, args.method)
    if args.json:
        print(json.dumps(located.as_dict(), indent=2))
        return 0
    present = [h for h in located.holes if h.present]
    unsure = sum(h.estimate is not None and not h.present for h in located.holes)
    print(f"views {', '.join(located.views)} ({located.method} cues): {len(present)} of {len(located.holes)} holes "
          f"hold a tube (top centre in the base frame):")
    print(f"{'row':>4}{'col':>4}{'x mm':>9}{'y mm':>9}{'z mm':>9}{'sigma h mm':>12}{'sigma v mm':>12}"
          f"{'tilt deg':>10}  views (weight)")
    for hole in present:
        e = hole.estimate
        x, y, z = e.top_m * 1000
        weights = ", ".join(f"{name} {weight:.2f}" for name, weight in e.view_weights.items())
        print(f"{hole.row:4d}{hole.col:4d}{x:9.1f}{y:9.1f}{z:9.1f}{e.sigma_horizontal_m * 1000:12.2f}"
              f"{e.sigma_vertical_m * 1000:12.2f}{np.degrees(e.tilt_rad):10.1f}  {weights}")
    print(f"{len(located.holes) - len(present)} empty holes ({unsure} of them with an outline too few views agree on)")
    return 0


def add_perception_commands(commands) -> None:
    """`grasp complete`, `grasp eval-depth`, `grasp tube-scenes`, `grasp tube-top`, `grasp locate-tubes`
    (transparent-tube perception)."""
    from grasp.depth.method_names import METHOD_NAMES

    complete = commands.add_parser("complete", help="complete raw depth over transparent objects (learned cues when "
                                   "the shipped model is present, else geometric)")
    complete.add_argument("--rgb", required=True, help="colour image registered to the depth (PNG/JPEG)")
    complete.add_argument("--depth", required=True, help="raw depth: .exr/.npy in metres or 16-bit .png in mm")
    complete.add_argument("--intrinsics", required=True, help="camera.yaml (or ClearGrasp camera_intrinsics.yaml)")
    complete.add_argument("--out", required=True, type=num.output_file,
                          help="completed depth to write (.exr/.npy metres, .png mm)")
    complete.add_argument("--solve-width", type=num.bounded(limits.SOLVE_WIDTH_PX), default=320,
                          help="width of the global solve (px)")
    complete.add_argument("--cues", choices=("auto", "learned", "geometric"), default="auto",
                          help="cue provider (auto: learned when data/models/cues.onnx is present)")
    complete.add_argument("--json", action="store_true")
    complete.set_defaults(func=cmd_complete)

    evaluate = commands.add_parser("eval-depth", help="Table 1/2-style evaluation on a ClearGrasp-layout folder")
    evaluate.add_argument("--dataset", required=True, help="folder in ClearGrasp's real-image layout")
    evaluate.add_argument("--method", choices=[*METHOD_NAMES, "all"], default="all")
    evaluate.add_argument("--solve-width", type=num.bounded(limits.SOLVE_WIDTH_PX), default=320,
                          help="width of the global solve (px)")
    evaluate.add_argument("--json", action="store_true",
                          help="print {method: {rmse, rel, mae, delta105, delta110, delta125, images}}")
    evaluate.set_defaults(func=cmd_eval_depth)

    scenes = commands.add_parser("tube-scenes", help="generate synthetic glass-tube rack scenes (ClearGrasp layout)")
    scenes.add_argument("--out", required=True, type=num.output_folder, help="folder to write")
    scenes.add_argument("--count", type=num.bounded(limits.COUNT), default=50)
    scenes.add_argument("--seed", type=num.bounded(limits.SEED), default=20261215)
    scenes.add_argument("--force", action="store_true", help="overwrite a data set already in --out (without it, "
                        "an interrupted run of the same seed and size goes on where it stopped)")
    scenes.add_argument("--size", default="640x480", type=num.image_size,
                        help="image size WIDTHxHEIGHT (D435i intrinsics scaled)")
    scenes.set_defaults(func=cmd_tube_scenes)

    photoreal = commands.add_parser("render-scenes", help="path-trace photoreal glassware frames (ClearGrasp layout; "
                                    "needs the render extra)")
    photoreal.add_argument("--out", required=True, type=num.output_folder,
                           help="folder to write (frames already there are kept)")
    photoreal.add_argument("--count", type=num.bounded(limits.COUNT), default=100)
    photoreal.add_argument("--seed", type=num.bounded(limits.SEED), default=20261216)
    photoreal.add_argument("--start", type=num.bounded(limits.INDEX), default=0, help="index of the first frame")
    photoreal.add_argument("--jobs", type=num.bounded(limits.JOBS), default=1, help="worker processes")
    photoreal.add_argument("--spp", type=num.bounded(limits.SAMPLES_PER_PIXEL), default=48,
                           help="path-tracing samples per pixel")
    photoreal.add_argument("--size", default="320x240", type=num.image_size,
                           help="image size WIDTHxHEIGHT (D435i intrinsics scaled)")
    photoreal.add_argument("--mix", default="0.75,0.25,0", help="odds of rack, upright-glassware and tabletop scenes")
    photoreal.add_argument("--views", type=num.bounded(limits.VIEWS), default=1,
                           help="camera poses per scene; above 1 rack scenes only, each view a frame P-vK and "
                                "the world-frame truth in P-scene.yaml")
    photoreal.add_argument("--denoise", action="store_true",
                           help="denoise the path-traced image (Open Image Denoise, pyoidn; the render extra)")
    photoreal.set_defaults(func=cmd_render_scenes)

    training = commands.add_parser("train-cues", help="train the cue network on rendered frames (needs the train "
                                   "extra) and export it to ONNX")
    training.add_argument("--data", required=True, action="append", help="folder of frames (repeatable)")
    training.add_argument("--out", required=True, type=num.output_file,
                          help="model to write (.onnx); checkpoints go beside it")
    training.add_argument("--epochs", type=num.bounded(limits.COUNT), default=20)
    training.add_argument("--steps", type=num.bounded(limits.COUNT), default=100, help="optimiser steps per epoch")
    training.add_argument("--batch", type=num.bounded(limits.BATCH), default=8)
    training.add_argument("--width", type=num.bounded(limits.NETWORK_WIDTH), default=12,
                          help="network width (channels of the first level)")
    training.add_argument("--resume", action="store_true", help="continue from the last checkpoint")
    training.add_argument("--init", help="start from the weights of an earlier run (its best.pt) or of an exported "
                          "model (.onnx, such as data/models/cues.onnx)")
    training.set_defaults(func=cmd_train_cues)

    tube_top = commands.add_parser("tube-top", help="list the tube tops in a (completed) depth image")
    tube_top.add_argument("--depth", required=True, help="depth image (.exr/.npy metres, 16-bit .png mm)")
    tube_top.add_argument("--intrinsics", required=True, help="camera.yaml (or ClearGrasp camera_intrinsics.yaml)")
    tube_top.add_argument("--min-confidence", type=num.probability, default=0.5, help="for the grasp point (0..1)")
    tube_top.add_argument("--rack", help="rack description YAML (pitch_m, rows, cols, hole_radius_m[, "
                          "tube_radius_range_m]): search the tops over its holes")
    tube_top.add_argument("--json", action="store_true")
    tube_top.set_defaults(func=cmd_tube_top)

    locate = commands.add_parser("locate-tubes", help="every hole of the source rack from recorded views with their "
                                 "poses: which hold a tube, and its fused top")
    locate.add_argument("--frames", required=True, help="folder of recorded views (images/, depth/, frames.yaml "
                        "with each view's q_rad, T_base_ee or flange_pose)")
    locate.add_argument("--intrinsics", required=True, help="camera.yaml (or ClearGrasp camera_intrinsics.yaml)")
    locate.add_argument("--handeye", required=True, help="handeye.yaml (eye-in-hand)")
    locate.add_argument("--layout", help="cell layout YAML whose source rack is searched (default: layout.yaml in "
                        "--frames)")
    locate.add_argument("--method", choices=("learned", "geometric"),
                        help="the cues' method (default: learned when data/models/cues.onnx is present, else "
                        "geometric)")
    locate.add_argument("--json", action="store_true", help="print {method, views, holes}")
    locate.set_defaults(func=cmd_locate_tubes)


def _robot_envelope(args):
    from grasp.robot.envelope import SafetyEnvelope, load_envelope

    return load_envelope(args.envelope) if getattr(args, "envelope", None) else SafetyEnvelope()


def _robot_link(args, envelope=None):
    from grasp.robot.link import RobotLink

    return RobotLink(args.host, envelope=envelope, timeout_s=args.timeout)


def _robot_errors():
    from grasp.robot.errors import RobotError

    return RobotError


def cmd_emulate_ur(args) -> int:
    from sim.ur_emulator.app import run

    return run(args.host, args.version)


def cmd_emulate_pgi(args) -> int:
    from sim.pgi_emulator import run

    return run(args.host, args.port)


def cmd_sim_cell(args) -> int:
    from sim.cell.app import run

    try:
        return run(args.host, args.seed, args.version)
    except (OSError, RuntimeError) as exc:
        raise InputError(f"--host {args.host}: cannot start the simulated cell ({exc})") from None


def cmd_robot_status(args) -> int:
    try:
        with _robot_link(args) as link:
            state, round_trip_s = link.state(), link.round_trip_s
    except _robot_errors() as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps({"host": args.host, "round_trip_s": round_trip_s, **state.__dict__}, indent=2))
        return 0
    print(f"connected to {args.host} (round trip {round_trip_s * 1e3:.2f} ms)")
    for line in state.describe():
        print(line)
    return 0


def cmd_robot_move(args) -> int:
    if (args.joints is None) == (args.pose is None):
        raise InputError("give exactly one of --joints J1..J6 (rad) or --pose X Y Z RX RY RZ (m, rad)")
    from grasp.robot.dry_run import describe_move

    linear = args.pose is not None
    target = args.pose if linear else args.joints
    speed = args.speed if args.speed is not None else (0.1 if linear else 0.5)
    acceleration = args.acceleration if args.acceleration is not None else 0.5
    envelope = _robot_envelope(args)
    envelope.check_move(target, speed, acceleration, linear)
    if args.dry_run:
        for line in describe_move(envelope, target, speed, acceleration, linear):
            print(line)
        return 0
    RobotError = _robot_errors()
    try:
        with _robot_link(args, envelope) as link:
            state = link.state()
            start = state.tcp_pose if linear else state.q_rad
            print(f"{'moveL' if linear else 'moveJ'} on {args.host}: from {' '.join(f'{v:+.4f}' for v in start)}"
                  f" to {' '.join(f'{v:+.4f}' for v in target)}")
            if not args.yes:
                try:
                    answer = input("move the robot? [y/N] ")
                except EOFError:
                    answer = ""
                if answer.strip().lower() not in ("y", "yes"):
                    raise InputError("move not confirmed (nothing was sent; give --yes to move without asking)")
            result = link.move_l(target, speed, acceleration) if linear else link.move_j(target, speed, acceleration)
            final = link.state()
    except RobotError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    print(f"done in {result['duration_s']:.3f} s; q (rad): {' '.join(f'{v:+.5f}' for v in final.q_rad)}")
    print(f"TCP pose: {' '.join(f'{v:+.5f}' for v in final.tcp_pose)}")
    return 0


def _gripper(args):
    from grasp.gripper.pgi import PgiGripper

    if args.serial:
        return PgiGripper.over_serial(args.serial, timeout_s=args.timeout)
    if not args.host:
        raise InputError("give --host H (tool forwarder, port --port) or --serial DEVICE")
    return PgiGripper.over_tcp(args.host, args.port, timeout_s=args.timeout)


def _default(value, default):
    """`value` unless it is None (0 is a value, not a missing option)."""
    return default if value is None else value


def cmd_gripper(args) -> int:
    from grasp.gripper.pgi import GripperError

    if args.action == "move" and args.position is None:
        raise InputError("gripper move needs --position 0..1000 (per mille, 1000 = open)")
    try:
        with _gripper(args) as gripper:
            if args.action == "init":
                status = gripper.initialize(full_calibration=args.full)
            elif args.action == "move":
                status = gripper.move(args.position, args.force, args.speed)
            elif args.action == "grip":
                status = gripper.grip(_default(args.force, 50), _default(args.speed, 50), _default(args.position, 0))
            else:
                status = gripper.status()
    except GripperError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    print(status.describe())
    return 0


def _add_robot_connection(parser):
    parser.add_argument("--host", required=True, help="robot controller address (no default)")
    parser.add_argument("--timeout", type=num.bounded(limits.TIMEOUT_S), default=10.0,
                        help="connect timeout in s (default 10)")


def add_robot_commands(commands) -> None:
    """`grasp emulate-ur`, `grasp emulate-pgi`, `grasp robot ...`, `grasp gripper ...` (robot layer)."""
    emulate = commands.add_parser("emulate-ur", help="run a UR controller emulator in the foreground")
    emulate.add_argument("--host", required=True, help="loopback address to bind, e.g. 127.0.0.2")
    emulate.add_argument("--version", choices=["5.11", "3.15"], default="5.11",
                         help="e-Series 5.11 (500 Hz, UR5e) or CB3 3.15 (125 Hz, UR5)")
    emulate.set_defaults(func=cmd_emulate_ur)

    pgi = commands.add_parser("emulate-pgi", help="run a PGI gripper emulator (Modbus RTU over TCP)")
    pgi.add_argument("--host", required=True)
    pgi.add_argument("--port", type=num.port, default=54321)
    pgi.set_defaults(func=cmd_emulate_pgi)

    cell = commands.add_parser("sim-cell", help="run the closed-loop simulated cell (robot, gripper, camera, world)")
    cell.add_argument("--host", required=True, help="loopback address to bind, e.g. 127.0.0.2")
    cell.add_argument("--seed", type=num.bounded(limits.SEED), default=0, help="world seed (default 0)")
    cell.add_argument("--version", choices=["3.15", "5.11"], default="3.15",
                      help="controller: CB3 3.15 with a UR5 (default) or e-Series 5.11 with a UR5e")
    cell.set_defaults(func=cmd_sim_cell)

    robot = commands.add_parser("robot", help="UR5 state and motion").add_subparsers(dest="robot_command",
                                                                                    required=True)
    status = robot.add_parser("status", help="connection, modes, q and TCP pose")
    _add_robot_connection(status)
    status.add_argument("--json", action="store_true")
    status.set_defaults(func=cmd_robot_status)

    move = robot.add_parser("move", help="moveJ (--joints) or moveL (--pose) inside the safety envelope")
    _add_robot_connection(move)
    move.add_argument("--joints", type=num.joints, metavar="Q1,...,Q6", help="target joint angles (rad)")
    move.add_argument("--pose", type=num.pose, metavar="X,Y,Z,RX,RY,RZ",
                      help="target TCP pose x,y,z (m), rx,ry,rz (rad)")
    move.add_argument("--speed", type=num.bounded(limits.MOVE_SPEED),
                      help="rad/s for --joints (default 0.5), m/s for --pose (default 0.1)")
    move.add_argument("--acceleration", type=num.bounded(limits.MOVE_ACCELERATION),
                      help="rad/s^2 or m/s^2 (default 0.5)")
    move.add_argument("--envelope", help="safety envelope YAML/JSON (default: the built-in cell envelope)")
    move.add_argument("--yes", action="store_true", help="move without asking for confirmation")
    move.add_argument("--dry-run", action="store_true", help="check the envelope and print what would be sent")
    move.set_defaults(func=cmd_robot_move)

    gripper = commands.add_parser("gripper", help="PGI gripper over Modbus RTU")
    gripper.add_argument("action", choices=["status", "init", "move", "grip"])
    gripper.add_argument("--host", help="tool forwarder address (RTU over TCP)")
    gripper.add_argument("--port", type=num.port, default=54321)
    gripper.add_argument("--serial", help="serial device instead of TCP, e.g. /dev/ttyUSB0")
    gripper.add_argument("--timeout", type=num.bounded(limits.TIMEOUT_S), default=1.0,
                         help="Modbus answer timeout in s")
    gripper.add_argument("--position", type=num.bounded(limits.GRIPPER_POSITION),
                         help="opening 0..1000 per mille (1000 = open)")
    gripper.add_argument("--force", type=num.bounded(limits.GRIPPER_FORCE), help="force 20..100 %%")
    gripper.add_argument("--speed", type=num.bounded(limits.GRIPPER_SPEED), help="speed 1..100 %%")
    gripper.add_argument("--full", action="store_true", help="init: full calibration")
    gripper.set_defaults(func=cmd_gripper)


def cmd_plan(args) -> int:
    import numpy as np
    from calib.files import refuse_overwriting_inputs
    from calib.transforms import from_ur_pose
    from grasp.kinematics import NOMINAL_MODELS, URKinematics
    from grasp.motion.planner import PlanOptions
    from grasp.motion.pose_planning import make_planner, plan_to_pose
    from grasp.motion.report import plan_lines, plan_mapping, write_profile_plot
    from grasp.motion.scene import default_scene, load_scene
    from grasp.motion.spline import CENTRIPETAL, CHORD_LENGTH

    refuse_overwriting_inputs({"--plot": args.plot}, {"--scene": args.scene})
    q_start = np.array(args.from_q)
    T_target = from_ur_pose(np.array(args.to_pose))
    T_flange_tcp = from_ur_pose(np.array(args.tcp)) if args.tcp else np.eye(4)
    scene = load_scene(args.scene) if args.scene else default_scene()
    kinematics = URKinematics(NOMINAL_MODELS[scene.robot], T_flange_tcp)
    options = PlanOptions(alpha=CENTRIPETAL if args.centripetal else CHORD_LENGTH, seed=args.seed)
    planner = make_planner(scene, kinematics, options, clearance_m=args.clearance)
    plan = plan_to_pose(planner, kinematics, q_start, T_target)
    if plan.ok and args.plot:
        write_profile_plot(plan, planner.motion_limits, args.plot, kinematics, planner.checker)
    if args.json:
        print(json.dumps(plan_mapping(plan, planner.motion_limits)))
    else:
        print("\n".join(plan_lines(plan, planner.motion_limits)))
        if plan.ok and args.plot:
            print(f"wrote {args.plot}")
    return 0 if plan.ok else 1


def add_motion_commands(commands) -> None:
    """`grasp plan` (kinematics and motion)."""
    plan = commands.add_parser("plan", help="collision-free, time-optimal joint motion to a flange or TCP pose",
                               description="Plan from joint angles to a UR pose (base frame): RRT-Connect, shortcut, "
                                           "checked B-spline, TOPP; prints duration, waypoints and clearance. "
                                           "Vectors are comma-separated, e.g. --from-q -1.57,0,...")
    plan.add_argument("--from-q", required=True, type=num.joints, help="start joint angles q1,...,q6 (rad)")
    plan.add_argument("--to-pose", required=True, type=num.pose,
                      help="goal pose x,y,z,rx,ry,rz (m, rotation vector in rad)")
    plan.add_argument("--scene", help="scene YAML (default: table, rack and 10 tubes in front of the robot)")
    plan.add_argument("--tcp", type=num.pose,
                      help="TCP offset on the flange x,y,z,rx,ry,rz (default: none, the pose is tool0)")
    plan.add_argument("--clearance", type=num.bounded(limits.CLEARANCE_M),
                      help="minimum clearance in metres (default: the scene's)")
    plan.add_argument("--centripetal", action="store_true", help="centripetal spline parameters (default chord)")
    plan.add_argument("--seed", type=num.bounded(limits.SEED), default=0, help="planner random seed (default 0)")
    plan.add_argument("--json", action="store_true", help="print ok, duration_s, min_clearance_m, q_final, samples")
    plan.add_argument("--plot", type=num.output_file, help="write a PNG of joint position, velocity and acceleration")
    plan.set_defaults(func=cmd_plan)


def _pick_request(args):
    from pathlib import Path

    from grasp.pick import PickRequest
    from grasp.pick.layout import parse_slot

    if args.tube not in ("nearest", "all") and not args.tube.isdigit():
        raise InputError(f"--tube must be nearest, all or a detected tube's index, got {args.tube!r}")
    return PickRequest(args.robot, args.gripper, args.camera, Path(args.intrinsics), Path(args.handeye), args.tube,
                       parse_slot(args.place) if args.place else None, args.method, args.dry_run, Path(args.log),
                       Path(args.png_dir) if args.png_dir else None, Path(args.layout) if args.layout else None,
                       connect_timeout_s=args.timeout, views=args.views)


def _print_pick(record) -> None:
    attempt = record["attempts"][-1] if record["attempts"] else None
    if attempt:
        tube, times = attempt["tube"], attempt["timings_s"]
        print(f"tube {tube['index']} at {' '.join(f'{v:+.4f}' for v in tube['top_base_m'])} m "
              f"(1-sigma {1000 * tube['sigma_xy_m']:.1f} mm horizontal) of {attempt['detected']} detected; "
              f"slot {attempt['slot'][0]},{attempt['slot'][1]}; planned {attempt['planned_duration_s']:.2f} s")
        print("stages (ms): " + ", ".join(f"{k} {1000 * v:.0f}" for k, v in times.items()))
        if attempt.get("true_tube"):
            print(f"true tube {attempt['true_tube']['id']}: top error {1000 * attempt['true_tube']['top_error_m']:.1f}"
                  f" mm")
    print(("OK: " if record["ok"] else f"FAIL ({record['cause']}): ") + record["message"])


def cmd_pick(args) -> int:
    from calib.files import refuse_overwriting_inputs
    from calib.validation.record import default_record_path
    from grasp.pick import open_session, pick_once

    refuse_overwriting_inputs({"--log": args.log}, {
        "--intrinsics": args.intrinsics, "--handeye": args.handeye, "--layout": args.layout,
        "the verification record beside --handeye": default_record_path(args.handeye),
        "--camera": _recording(args.camera)})
    request = _pick_request(args)
    session = open_session(request)
    records = []
    try:
        while True:
            records.append(pick_once(session))
            if args.tube != "all" or not records[-1]["ok"] or request.dry_run:
                break
    finally:
        session.close()
    for record in records if not args.json else []:
        _print_pick(record)
    if args.json:
        print(json.dumps(records if args.tube == "all" else records[0], indent=2))
    picked = sum(r["ok"] for r in records)
    if args.tube == "all":
        stop = records[-1]
        print(f"{picked} tube(s) picked; stopped: {stop['cause'] or 'done'}", file=sys.stderr)
        return 0 if picked and stop["cause"] in (None, "not_detected", "unreachable") else 1
    return 0 if records[0]["ok"] else 1


def cmd_trials(args) -> int:
    from pathlib import Path

    from calib.files import refuse_overwriting_inputs
    from grasp.pick.trials import available_methods, format_table, paired_test, run_trials, written_files

    methods = available_methods(args.method)
    refuse_overwriting_inputs(written_files(args.out, args.seed, args.count), {"--intrinsics": args.intrinsics})

    def progress(trial, method, outcome, record):
        if not args.json:
            print(f"trial {trial + 1}/{args.count} {method}: {outcome}" + (f" ({record['message']})"
                                                                           if outcome != "success" else ""))

    from grasp.pick.trial_calibration import sample_camera_file

    camera = args.intrinsics or sample_camera_file(args.out)
    summaries = run_trials(args.host, args.count, args.seed, methods, camera, args.out, progress, args.resume,
                           args.views)
    paired = paired_test(Path(args.out) / "outcomes.jsonl", "learned", "geometric",
                         range(args.seed, args.seed + args.count), args.views) \
        if {"learned", "geometric"} <= set(methods) else None
    if args.json:
        print(json.dumps({"methods": summaries, "mcnemar": paired} if paired else summaries, indent=2))
        return 0
    print(format_table(summaries))
    if paired:
        print(f"McNemar (learned vs geometric, {paired['cells']} paired cells): both {paired['both']}, only learned "
              f"{paired['only_a']}, only geometric {paired['only_b']}, neither {paired['neither']}; exact two-sided "
              f"p = {paired['p_value']:.3g}")
    return 0


def add_pick_commands(commands) -> None:
    """`grasp pick` and `grasp trials` (the executor and its trials)."""
    from grasp.depth.method_names import PICK_METHODS

    pick = commands.add_parser("pick", help="pick a tube: gate, look, complete depth, find tops, plan, grasp, place")
    pick.add_argument("--robot", required=True, help="UR controller host")
    pick.add_argument("--gripper", required=True, help="PGI gripper host (RTU over TCP, port 54321)")
    pick.add_argument("--camera", required=True, help="frame source: sim:HOST, realsense[:SERIAL] or bag:FILE")
    pick.add_argument("--intrinsics", required=True, help="camera.yaml")
    pick.add_argument("--handeye", required=True, help="handeye.yaml (eye-in-hand, verified)")
    pick.add_argument("--tube", default="nearest", help="nearest (default), all, or a detected tube's index")
    pick.add_argument("--place", help="destination slot ROW,COL (default: the first free one)")
    pick.add_argument("--method", choices=("auto", *PICK_METHODS), default="auto", help="depth completion "
                      "(default auto: learned when data/models/cues.onnx is present, else geometric, as grasp "
                      "complete --cues)")
    pick.add_argument("--layout", help="cell layout YAML with the racks (default: from the simulated cell)")
    pick.add_argument("--dry-run", action="store_true", help="do everything but move")
    pick.add_argument("--log", default="out/pick/picks.jsonl", type=num.output_file, help="append-only JSON-lines log")
    pick.add_argument("--png-dir", default="out/pick", type=num.output_folder, help="folder for the per-pick PNG")
    pick.add_argument("--timeout", type=num.bounded(limits.TIMEOUT_S), default=20.0,
                      help="robot connect timeout in s (default 20)")
    pick.add_argument("--views", type=num.view_count, default="1",
                      help="views the target's top is fused from: N (at most N) or auto (at most 4, stopping when "
                           "its 1-sigma is 0.3 mm across and 0.5 mm up); default 1")
    pick.add_argument("--json", action="store_true", help="print the pick record(s) as JSON")
    pick.set_defaults(func=cmd_pick)
    trials = commands.add_parser("trials", help="full picks in fresh randomised simulated cells: Table 4")
    trials.add_argument("--count", type=num.bounded(limits.COUNT), default=10, help="number of cells (default 10)")
    trials.add_argument("--seed", type=num.bounded(limits.SEED), default=1, help="first cell's seed (default 1)")
    trials.add_argument("--method", choices=(*PICK_METHODS, "all"), default="all", help="method(s) (default all)")
    trials.add_argument("--host", default="127.0.0.159", help="loopback address for the cell (default 127.0.0.159)")
    trials.add_argument("--intrinsics", help="camera.yaml shared by every cell (default: calibrated from the "
                        "embedded intrinsics sample boards)")
    trials.add_argument("--out", default="out/trials", type=num.output_folder,
                        help="folder for calibrations, log and PNGs")
    trials.add_argument("--resume", action="store_true", help="skip the picks already in OUT/outcomes.jsonl and "
                        "report every pick of these seeds there")
    trials.add_argument("--views", type=num.view_count, default="1",
                        help="views each pick fuses its target from (grasp pick --views; use one --out per setting)")
    trials.add_argument("--json", action="store_true", help="print the summaries as JSON")
    trials.set_defaults(func=cmd_trials)


def build_grasp_parser() -> argparse.ArgumentParser:
    parser = num.OneLineParser(prog="grasp", description="Transparent-tube perception, robot and motion")
    commands = parser.add_subparsers(dest="command", required=True)
    add_perception_commands(commands)
    add_robot_commands(commands)
    add_motion_commands(commands)
    add_pick_commands(commands)
    return parser


def grasp_main(argv=None) -> int:
    """Entry point of the `grasp` console script."""
    return _run(build_grasp_parser, argv)


if __name__ == "__main__":
    sys.exit(main())
