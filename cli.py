"""Command-line front end: `calib ...` and `grasp ...`. Parses arguments and prints; the work lives in the packages."""

from __future__ import annotations

import argparse
import json
import sys

from calib.errors import CheckFailed, InputError


def _progress(total: int, enabled: bool, out):
    """A per-image callback: a tqdm bar on a terminal, and one line per image."""
    bar = None
    if enabled and sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=total, unit="img", file=sys.stderr, leave=False)

    def done(outcome):
        if outcome.view is None:
            line = f"  {outcome.path.name}: board not found, skipped"
        else:
            line = f"  {outcome.path.name}: {outcome.view.point_count} corners ({outcome.view.method})"
        if bar is not None:
            bar.write(line, file=out)
            bar.update(1)
        else:
            print(line, file=out)

    return done


def _add_board_options(parser):
    parser.add_argument("--board", help="board YAML file (default: data/sample_boards/checkerboard_9x7_20mm.yaml)")
    parser.add_argument("--pattern", help="inner corners COLSxROWS, e.g. 9x6 (with --square)")
    parser.add_argument("--square", type=float, help="square size in metres (with --pattern)")


def _model_options(args):
    from calib.intrinsics.zhang import ModelOptions

    return ModelOptions(args.distortion, args.fix_aspect, args.zero_tangential, args.fix_k3)


def cmd_intrinsics(args) -> int:
    from calib.boards import resolve_board
    from calib.intrinsics.image_set import list_images
    from calib.intrinsics.pipeline import calibrate_from_detections, calibrate_from_images
    from calib.intrinsics.records import summary, write_intrinsics_outputs
    from calib.intrinsics.worst_view import explain_worst_view

    if bool(args.images) == bool(args.detections):
        raise InputError("give exactly one of --images DIR|GLOB or --detections FILE")
    out = sys.stderr if args.json else sys.stdout
    options = _model_options(args)
    if args.images:
        board = resolve_board(args.board, args.pattern, args.square)
        total = len(list_images(args.images))
        print(f"detecting {board.label()} in {total} images", file=out)
        run = calibrate_from_images(
            args.images, board, options, args.detector, args.jobs, _progress(total, not args.json, out)
        )
    else:
        run = calibrate_from_detections(args.detections, options)
    camera_path, report_path = write_intrinsics_outputs(run, args.out, args.camera_name)
    if args.json:
        print(json.dumps(summary(run), indent=2))
        return 0
    result = run.result
    K = result.camera_matrix
    sd = result.std_devs
    print(f"views used: {len(result.used)}, rejected: {len(result.rejected)}, board not found: {len(run.not_found)}")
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
    print(f"wrote {camera_path} and {report_path}")
    return 0


def cmd_sample_boards(args) -> int:
    from sim.sample_intrinsics import generate_intrinsics_samples

    truth = generate_intrinsics_samples(args.out, seed=args.seed)
    print(f"wrote {truth.parent} (ground truth: {truth})")
    return 0


def cmd_demo(args) -> int:
    from calib.boards import DEFAULT_BOARD_FILE

    sample_dir = DEFAULT_BOARD_FILE.parent / "intrinsics"
    out_dir = args.out
    print(f"== calib intrinsics on the sample boards ({sample_dir})")
    intrinsics_args = build_calib_parser().parse_args(
        ["intrinsics", "--images", str(sample_dir), "--out", f"{out_dir}/camera.yaml"]
    )
    return cmd_intrinsics(intrinsics_args)


def build_calib_parser() -> argparse.ArgumentParser:
    from calib.checkerboard_detection import DETECTORS
    from calib.intrinsics.zhang import DISTORTION_MODELS

    parser = argparse.ArgumentParser(prog="calib", description="Camera and hand-eye calibration for the UR5 cell")
    commands = parser.add_subparsers(dest="command", required=True)

    intr = commands.add_parser("intrinsics", help="Zhang intrinsics from checkerboard images")
    intr.add_argument("--images", help="folder of images or a glob such as 'shots/left*.jpg'")
    intr.add_argument("--detections", help="YAML/JSON corner detections from another detector")
    _add_board_options(intr)
    intr.add_argument("--out", default="camera.yaml", help="camera file to write (default camera.yaml)")
    intr.add_argument("--camera-name", default="camera", help="camera_name in the ROS file")
    intr.add_argument("--distortion", choices=sorted(DISTORTION_MODELS), default="plumb_bob")
    intr.add_argument("--fix-aspect", action="store_true", help="estimate fx = fy")
    intr.add_argument("--zero-tangential", action="store_true", help="fix p1 = p2 = 0")
    intr.add_argument("--fix-k3", action="store_true", help="fix k3 = 0")
    intr.add_argument("--detector", choices=DETECTORS, default="classic",
                      help="first corner detector tried (the other is the fallback; default classic)")
    intr.add_argument("--jobs", type=int, help="detection threads (default: all cores)")
    intr.add_argument("--json", action="store_true", help="print a machine-readable summary on stdout")
    intr.set_defaults(func=cmd_intrinsics)

    samples = commands.add_parser("sample-boards", help="regenerate the simulated sample board images")
    samples.add_argument("--out", default="data/sample_boards/intrinsics")
    samples.add_argument("--seed", type=int, default=20261213)
    samples.set_defaults(func=cmd_sample_boards)

    demo = commands.add_parser("demo", help="run the main job on the embedded sample data")
    demo.add_argument("--out", default="out/demo", help="folder for the demo's calibration files")
    demo.set_defaults(func=cmd_demo)
    return parser


def _run(parser: argparse.ArgumentParser, argv) -> int:
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except CheckFailed as exc:
        print(f"FAIL: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


def main(argv=None) -> int:
    """Entry point of the `calib` console script."""
    return _run(build_calib_parser(), argv)


if __name__ == "__main__":
    sys.exit(main())
