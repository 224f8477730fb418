"""Numbers without bounds: every numeric option and every numeric field of the input files has a finite, physical
range (calib.limits), refused with exit 2 and one line naming the option or the file, the range, and the unit when
the value looks like millimetres or degrees. ROS frame names are checked as tf2 takes them.

The cases run in this process (cli.main / cli.grasp_main), as the bad-input corpus does; for every option a value at
its limit is accepted by the option's own type.
"""

from __future__ import annotations

import argparse
import math

import pytest
import yaml

import cli
from calib.arg_types import image_size, output_file, output_folder
from calib.files import dump_yaml
from conftest import REPO, SAMPLE_BOARDS, assert_one_error_line
from sim.cell.world import draw_world

HANDEYE = SAMPLE_BOARDS / "handeye"
SCENES = REPO / "data" / "tube_scenes"
HOST = "127.0.0.220"  # nothing listens there: every case is refused before a connection is tried
CAMERA_HOST = "127.0.0.221"


def _run(entry, argv, capsys):
    try:
        code = entry([str(a) for a in argv])
    except SystemExit as exit_:  # argparse's own exits
        code = exit_.code
    return code, capsys.readouterr()


def _assert_refused(code, captured, *fragments) -> str:
    """assert_one_error_line on what capsys captured."""
    return assert_one_error_line(code, captured.err, *fragments, stdout=captured.out)


def _subcommands(parser) -> dict:
    actions = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return actions[0].choices if actions else {}


def _option_type(script, path, option):
    parser = cli.build_calib_parser() if script == "calib" else cli.build_grasp_parser()
    for name in path:
        parser = _subcommands(parser)[name]
    return next(a.type for a in parser._actions if option in a.option_strings)


def _numeric_actions():
    """(command, option, type) of every option of both scripts that takes a number, a vector or a size."""
    found = []

    def walk(parser, command):
        for name, sub in _subcommands(parser).items():
            walk(sub, f"{command} {name}")
        for action in parser._actions:
            if action.type is not None and action.type not in (output_file, output_folder):
                found.append((command, action.option_strings[0], action.type))

    walk(cli.build_calib_parser(), "calib")
    walk(cli.build_grasp_parser(), "grasp")
    return found


NUMERIC = _numeric_actions()


def test_every_numeric_option_has_a_finite_range():
    """Each option's type refuses 1e12 and -1e12 and accepts both ends of its range."""
    assert len(NUMERIC) >= 60, len(NUMERIC)
    for command, option, kind in NUMERIC:
        label = f"{command} {option}"
        if kind is image_size:
            assert image_size("32x32") == (32, 32) and image_size("8192x3000") == (8192, 3000), label
            for bad in ("100000x100000", "8193x480", "6000x5000"):
                with pytest.raises(argparse.ArgumentTypeError):
                    image_size(bad)
            continue
        ranges = getattr(kind, "ranges", None) or (getattr(kind, "allowed", None),)
        assert all(r is not None and math.isfinite(r.low) and math.isfinite(r.high) for r in ranges), label
        for ends in ((r.low for r in ranges), (r.high for r in ranges)):
            text = ",".join(str(int(v)) if r.integer else repr(float(v)) for v, r in zip(ends, ranges))
            kind(text)
        for bad in ("1e12", "-1e12"):
            with pytest.raises(argparse.ArgumentTypeError):
                kind(",".join([bad] * len(ranges)))


# the report's cases: (script, argv, the option, the good value at its limit)
TIMEOUTS = [
    ("calib", ("drift", "--intrinsics", "c.yaml", "--handeye", "h.yaml", "--live")),
    ("grasp", ("robot", "status", "--host", HOST)),
    ("grasp", ("gripper", "status", "--host", HOST)),
    ("grasp", ("pick", "--robot", HOST, "--gripper", HOST, "--camera", f"sim:{CAMERA_HOST}", "--intrinsics",
               "c.yaml", "--handeye", "h.yaml")),
]


@pytest.mark.parametrize("script, head", TIMEOUTS, ids=[" ".join(head[:2]) for _, head in TIMEOUTS])
def test_a_timeout_of_1e12_s_is_refused(script, head, capsys):
    entry = cli.main if script == "calib" else cli.grasp_main
    code, captured = _run(entry, [*head, "--timeout", "1e12"], capsys)
    _assert_refused(code, captured, "--timeout", "0.01..86400 s", "'1e12'")
    path = [head[0]] + ([head[1]] if head[0] in ("robot",) else [])
    assert _option_type(script, path, "--timeout")("86400") == 86400


REPORT = [
    ("calib", ("status", "--intrinsics", "c.yaml", "--handeye", "h.yaml"), "--max-age-h", "1e9", "0.01..8760 h",
     "8760"),
    ("grasp", ("tube-scenes", "--out", "@out"), "--count", "10000000000", "1..1000000", "1000000"),
    ("grasp", ("tube-scenes", "--out", "@out"), "--count", "1e10", "not an integer", "1"),
    ("grasp", ("tube-scenes", "--out", "@out"), "--size", "100000x100000", "32..8192 px", "8192x3000"),
    ("grasp", ("render-scenes", "--out", "@out"), "--size", "100000x100000", "32..8192 px", "32x32"),
    ("grasp", ("render-scenes", "--out", "@out"), "--size", "6000x5000", "25 megapixels", "5000x5000"),
    ("calib", ("intrinsics", "--images", HANDEYE / "images", "--pattern", "9x7", "--out", "@out/c.yaml"), "--square",
     "1e-9", "0.001..0.5 m", "0.001"),
    ("calib", ("intrinsics", "--images", HANDEYE / "images", "--pattern", "9x7", "--out", "@out/c.yaml"), "--square",
     "20", "looks like millimetres", "0.5"),
    ("calib", ("handeye", "--poses", HANDEYE / "poses.yaml", "--camera-poses", HANDEYE / "poses.yaml", "--out",
               "@out/h.yaml"), "--robot-sigma-mm", "1e9", "0.001..50 mm", "50"),
    ("calib", ("handeye", "--poses", HANDEYE / "poses.yaml", "--camera-poses", HANDEYE / "poses.yaml", "--out",
               "@out/h.yaml"), "--robot-sigma-mm", "0.0002", "looks like metres", "0.001"),
    ("calib", ("intrinsics", "--images", HANDEYE / "images", "--out", "@out/c.yaml"), "--working-distance", "1e6",
     "0.05..5 m", "5"),
    ("calib", ("intrinsics", "--images", HANDEYE / "images", "--out", "@out/c.yaml"), "--working-distance", "450",
     "looks like millimetres", "0.05"),
    ("grasp", ("robot", "move", "--host", HOST, "--dry-run"), "--joints", "0,-90,90,-90,-90,0",
     "looks like degrees", "0,-1.5708,1.5708,-1.5708,-1.5708,6.2831"),
    ("grasp", ("plan", "--from-q", "0,-1.5,1.5,-1.5,-1.5,0"), "--to-pose", "450,0,300,3.14,0,0",
     "looks like millimetres", "0.45,0,0.3,3.14,0,0"),
    ("calib", ("capture", "--robot", HOST, "--camera", f"sim:{CAMERA_HOST}", "--out", "@out"), "--tilt", "0.7",
     "looks like radians", "60"),
]


@pytest.mark.parametrize("script, head, option, bad, fragment, good", REPORT,
                         ids=[f"{head[0]} {option} {bad}" for _, head, option, bad, _, _ in REPORT])
def test_out_of_range_options_are_refused(script, head, option, bad, fragment, good, tmp_path, capsys):
    out = tmp_path / "out"
    argv = [str(a).replace("@out", str(out)) for a in (*head, option, bad)]
    code, captured = _run(cli.main if script == "calib" else cli.grasp_main, argv, capsys)
    _assert_refused(code, captured, option, fragment)
    assert not out.exists()
    path = [head[0]] + ([head[1]] if head[0] == "robot" else [])
    assert _option_type(script, path, option)(good) is not None


# ---- files ----

RACK = {"pitch_m": 0.022, "rows": 5, "cols": 10, "hole_radius_m": 0.0095}


@pytest.mark.parametrize("change, fragments", [
    ({"pitch_m": 20}, ("pitch_m", "0.005..0.2 m", "looks like millimetres")),
    ({"rows": 100000, "cols": 100000}, ("rows", "1..100")),
    ({"rows": 10**400}, ("rows", "a 401-digit integer")),
    ({"pitch_m": 10**400}, ("pitch_m", "a 401-digit integer")),
    ({"hole_radius_m": 9.5}, ("hole_radius_m", "looks like millimetres")),
    ({"tube_radius_range_m": [5.5, 10.5]}, ("tube_radius_range_m", "looks like millimetres")),
    ({"max_tilt_deg": 90}, ("max_tilt_deg", "0..44 deg")),
    ({"hole_radius_m": 0.012}, ("hole_radius_m", "below half the pitch")),
])
def test_rack_description_fields_have_ranges(change, fragments, tmp_path, capsys):
    rack = tmp_path / "rack.yaml"
    rack.write_text(yaml.safe_dump({**RACK, **change}))
    code, captured = _run(cli.grasp_main, ["tube-top", "--depth", SCENES / "000000000-opaque-depth-img.exr",
                                           "--intrinsics", SCENES / "camera_intrinsics.yaml", "--rack", rack], capsys)
    _assert_refused(code, captured, str(rack), *fragments)


def _layout(tmp_path, change=None, role="source"):
    """The simulated cell's layout (world seed 7) as a layout.yaml, with `change` applied to one rack."""
    racks = {rack.name: rack.describe() for rack in draw_world(7).racks}
    racks[role].update(change or {})
    path = tmp_path / "layout.yaml"
    path.write_text(dump_yaml({"racks": racks}))
    return path


@pytest.mark.parametrize("change, fragments", [
    ({"rows": 100000, "cols": 100000}, ("rack 'source' rows", "1..100")),
    ({"pitch_m": 24}, ("rack 'source' pitch_m", "looks like millimetres")),
    ({"depth_m": 40}, ("rack 'source' depth_m", "looks like millimetres")),
    ({"size_m": [240, 130, 60]}, ("rack 'source' size_m", "looks like millimetres")),
])
def test_layout_fields_have_ranges(change, fragments, tmp_path, capsys):
    layout = _layout(tmp_path, change)
    code, captured = _run(cli.grasp_main, ["locate-tubes", "--frames", tmp_path, "--intrinsics", "c.yaml",
                                           "--handeye", "h.yaml", "--layout", layout], capsys)
    _assert_refused(code, captured, str(layout), *fragments)


def test_layout_pose_in_millimetres_is_refused_by_pick(tmp_path, capsys):
    racks = {rack.name: rack.describe() for rack in draw_world(7).racks}
    T = racks["destination"]["T_base_rack"]
    T[0][3], T[1][3], T[2][3] = T[0][3] * 1000, T[1][3] * 1000, T[2][3] * 1000
    layout = tmp_path / "layout.yaml"
    layout.write_text(dump_yaml({"racks": racks}))
    code, captured = _run(cli.grasp_main, ["pick", "--robot", HOST, "--gripper", HOST, "--camera", "realsense",
                                           "--intrinsics", "c.yaml", "--handeye", "h.yaml", "--layout", layout,
                                           "--log", tmp_path / "out" / "p.jsonl", "--png-dir", tmp_path / "out"],
                          capsys)
    _assert_refused(code, captured, str(layout), "rack 'destination' T_base_rack translation", "millimetres")
    assert not (tmp_path / "out").exists()


def test_the_unchanged_layout_is_read(tmp_path):
    from grasp.pick.layout import read_layout

    layout = read_layout(_layout(tmp_path))
    assert layout.source.rows * layout.source.cols >= 10 and 0.005 <= layout.source.pitch_m <= 0.2


@pytest.mark.parametrize("change, fragments", [
    ({"square_size_m": 1e-9}, ("square_size_m", "0.001..0.5 m")),
    ({"square_size_m": 20}, ("square_size_m", "looks like millimetres")),
    ({"inner_corners": [100000, 100000]}, ("inner_corners", "2..100")),
])
def test_board_file_fields_have_ranges(change, fragments, tmp_path, capsys):
    board = yaml.safe_load((SAMPLE_BOARDS / "checkerboard_9x7_20mm.yaml").read_text())
    path = tmp_path / "board.yaml"
    path.write_text(yaml.safe_dump({**board, **change}))
    code, captured = _run(cli.main, ["intrinsics", "--images", HANDEYE / "images", "--board", path, "--out",
                                     tmp_path / "out" / "camera.yaml"], capsys)
    _assert_refused(code, captured, str(path), *fragments)


@pytest.mark.parametrize("scene, fragments", [
    ({"rack": {"center_m": [450, 0, 30], "size_m": [0.2, 0.1, 0.06]}}, ("rack.center_m", "looks like millimetres")),
    ({"table": {"center_m": [0.3, 0, -0.025], "size_m": [1e9, 1.6, 0.05]}}, ("table.size_m", "0.0001..5 m")),
    ({"clearance_m": 10}, ("clearance_m", "looks like millimetres")),
    ({"obstacles": [{"kind": "box", "center_m": [0.3, 0.3, 0.2], "size_m": [0.1, 0.1, 0.1],
                     "rotvec_rad": [90, 0, 0]}]}, ("rotvec_rad", "looks like degrees")),
])
def test_scene_file_fields_have_ranges(scene, fragments, tmp_path, capsys):
    path = tmp_path / "scene.yaml"
    path.write_text(yaml.safe_dump(scene))
    code, captured = _run(cli.grasp_main, ["plan", "--from-q", "0,-1.5,1.5,-1.5,-1.5,0", "--to-pose",
                                           "0.4,0,0.3,3.14,0,0", "--scene", path], capsys)
    _assert_refused(code, captured, str(path), *fragments)


def test_check_poses_in_degrees_are_refused(tmp_path, capsys):
    shipped = yaml.safe_load((SAMPLE_BOARDS / "validation" / "check_poses.yaml").read_text())
    for entry in shipped["check_poses"]:
        entry["q"] = [math.degrees(v) for v in entry["q"]]
    path = tmp_path / "check_poses.yaml"
    path.write_text(yaml.safe_dump(shipped))
    code, captured = _run(cli.main, ["drift", "--intrinsics", "c.yaml", "--handeye", "h.yaml", "--live",
                                     "--robot-host", HOST, "--check-poses", path, "--capture-dir", tmp_path / "out"],
                          capsys)
    _assert_refused(code, captured, str(path), "q[", "looks like degrees")
    assert not (tmp_path / "out").exists()


# ---- ROS frame names ----

HANDEYE_RUN = ("handeye", "--poses", HANDEYE / "poses.yaml", "--camera-poses", HANDEYE / "poses.yaml")


@pytest.mark.parametrize("option, name, fragment", [
    ("--child-frame", "", "cannot be empty"),
    ("--parent-frame", "", "cannot be empty"),
    ("--child-frame", "tool0", "is the parent frame too"),
    ("--child-frame", "camera frame", "' ' is not allowed"),
    ("--child-frame", 'camera"', "'\"' is not allowed"),
    ("--parent-frame", "tool0'", "\"'\" is not allowed"),
    ("--child-frame", "/camera_color_optical_frame", "cannot start with a '/'"),
])
def test_bad_frame_names_are_refused(option, name, fragment, tmp_path, capsys):
    out = tmp_path / "handeye.yaml"
    code, captured = _run(cli.main, [*HANDEYE_RUN, "--out", out, option, name, "--print", "ros2"], capsys)
    _assert_refused(code, captured, option, fragment)
    assert not out.exists()


def test_good_frame_names_make_a_valid_command(calibrated_cell, tmp_path, capsys):
    out = tmp_path / "handeye.yaml"
    code, captured = _run(cli.main, ["handeye", "--poses", HANDEYE / "poses.yaml", "--images", HANDEYE / "images",
                                     "--intrinsics", calibrated_cell[0], "--out", out, "--no-leave-one-out",
                                     "--parent-frame", "ur/tool0", "--child-frame", "d435i.color_optical-frame",
                                     "--print", "ros2"], capsys)
    assert code == 0, captured.err
    command = next(line for line in captured.out.splitlines() if line.startswith("ros2 run"))
    assert command.endswith("--frame-id ur/tool0 --child-frame-id d435i.color_optical-frame")
    assert yaml.safe_load(out.read_text())["frames"] == {"parent": "ur/tool0", "child": "d435i.color_optical-frame"}


def test_envelope_joint_limits_in_degrees_are_named(tmp_path, capsys):
    path = tmp_path / "envelope.yaml"
    path.write_text(yaml.safe_dump({"joint_limits_rad": [[-360, 360]] * 6, "workspace_max_m": [850, 850, 1000]}))
    code, captured = _run(cli.grasp_main, ["robot", "move", "--host", HOST, "--joints", "0,-1.5,1.5,-1.5,-1.5,0",
                                           "--envelope", path, "--dry-run"], capsys)
    _assert_refused(code, captured, str(path), "joint_limits_rad", "looks like degrees")


def test_detections_for_a_100000_px_image_are_refused(tmp_path, capsys):
    """Corners really detected on the sample boards, filed for an image size no camera has."""
    import cv2

    from calib.boards import DEFAULT_BOARD_FILE, load_board

    board = load_board(DEFAULT_BOARD_FILE)
    views = []
    for path in sorted((SAMPLE_BOARDS / "intrinsics").glob("*.png"))[:4]:
        found = board.detect(cv2.imread(str(path), cv2.IMREAD_GRAYSCALE))
        views.append({"name": path.name, "image_points": found.image_points_px.reshape(-1, 2).tolist(),
                      "object_points": found.object_points_m.tolist()})
    detections = tmp_path / "detections.yaml"
    detections.write_text(dump_yaml({"image_size": [100000, 100000], "views": views}))
    code, captured = _run(cli.main, ["intrinsics", "--detections", detections, "--out", tmp_path / "out" / "c.yaml"],
                          capsys)
    _assert_refused(code, captured, str(detections), "image_size", "megapixel")
    assert not (tmp_path / "out").exists()
