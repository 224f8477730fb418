"""A corpus of bad inputs over every command, run in this process so it stays cheap (a few minutes in CI).

Each case asserts what the project promises for bad input: the exit code (2; 1 for an unreachable robot), exactly one
line on stderr naming the file or the option and the cause, no traceback, and nothing written to the output folder.
Cases are generated per kind: every YAML input gets the same hostile files (missing, empty, garbage, truncated,
not a mapping, bombs, too large, a folder, a symlink loop, unicode and spaces in the name); every numeric option
gets nan, inf, huge, negative, zero and text; every output path gets an existing folder, a file where a folder is
expected, an unwritable place, a symlink loop, a FIFO; images get tiny, huge, corrupt, empty and duplicate names.
"""

from __future__ import annotations

import os
import zlib
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

import cli
from calib.files import dump_yaml
from conftest import SAMPLE_BOARDS
from handeye_fixtures import copy_calibration

HANDEYE = SAMPLE_BOARDS / "handeye"
TUBE_SCENES = Path(__file__).resolve().parent.parent / "data" / "tube_scenes"
UNREACHABLE = "127.0.0.197"  # our test range; nothing listens there


@dataclass(frozen=True)
class Case:
    """One bad invocation: the script, argv (with @name placeholders), fragments the error line must hold."""

    script: str
    argv: tuple
    fragments: tuple
    code: int = 2

    def label(self) -> str:
        return f"{self.script} " + " ".join(self.argv)


# ---- the hostile files, made once per session (@name in argv) ----

BAD_YAML = {
    "missing.yaml": None,
    "empty.yaml": b"",
    "garbage.yaml": bytes(range(256)) * 4,
    "not_utf8.yaml": "calibration: caf\u00e9".encode("latin-1"),
    "truncated.yaml": b"poses:\n  - image: a.png\n    tcp_pose: [0.1, 0.2",
    "list.yaml": b"- 1\n- 2\n",
    "scalar.yaml": b"42\n",
    "tabs.yaml": b"a:\n\tb: 1\n",
    "two_docs.yaml": b"a: 1\n---\nb: 2\n",
    "bomb.yaml": b"a: &a [x, x, x, x, x, x, x, x, x]\n" + b"".join(
        f"{chr(98 + i)}: &{chr(98 + i)} [{', '.join(['*' + chr(97 + i)] * 9)}]\n".encode() for i in range(8)),
    "deep.yaml": b"a: " + b"[" * 5000 + b"]" * 5000 + b"\n",
    "huge.yaml": "sparse",  # a 40 MB sparse file: refused by size before it is read
    "folder.yaml": "folder",
    "loop.yaml": "loop",
    "\u00fcn\u00efc\u00f6d\u00e9 dir/with space.yaml": None,
}
YAML_NAMES = tuple(BAD_YAML)


def _make_bad_files(root: Path) -> None:
    for name, content in BAD_YAML.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        if content is None:
            continue
        if content == "sparse":
            with open(path, "wb") as stream:
                stream.truncate(40 * 1024 * 1024)
        elif content == "folder":
            path.mkdir()
        elif content == "loop":
            os.symlink(root / "loop2.yaml", path)
            os.symlink(path, root / "loop2.yaml")
        else:
            path.write_bytes(content)
    images = root / "images"
    for folder, files in {
        "tiny": {"a.png": np.zeros((1, 1), np.uint8)},
        "thin": {"a.png": np.zeros((600, 8), np.uint8)},
        "corrupt": {"a.jpg": b"\xff\xd8\xff\xe0 not a jpeg"},
        "empty_file": {"a.png": b""},
        "text_only": {"notes.txt": b"no pictures"},
        "dup1": {"view_00.png": np.full((64, 64), 255, np.uint8)},
        "dup2": {"view_00.png": np.full((64, 64), 255, np.uint8)},
    }.items():
        (images / folder).mkdir(parents=True)
        for name, data in files.items():
            if isinstance(data, np.ndarray):
                cv2.imwrite(str(images / folder / name), data)
            else:
                (images / folder / name).write_bytes(data)
    (images / "huge").mkdir()  # a valid PNG header claiming 20000 x 20000 px: refused before decoding
    small = cv2.imencode(".png", np.zeros((8, 8), np.uint8))[1].tobytes()
    ihdr = b"IHDR" + (20000).to_bytes(4, "big") * 2 + small[24:29]
    (images / "huge" / "a.png").write_bytes(small[:12] + ihdr + zlib.crc32(ihdr).to_bytes(4, "big") + small[33:])
    np.save(root / "depth_ok.npy", np.ones((64, 64), np.float32))
    np.save(root / "depth_640.npy", np.ones((480, 640), np.float32))
    (root / "depth_empty.npy").write_bytes(b"")
    (root / "depth_truncated.npy").write_bytes((root / "depth_ok.npy").read_bytes()[:200])
    np.save(root / "depth_3x4.npy", np.ones((3, 4), np.float32))
    np.save(root / "depth_1d.npy", np.ones(100, np.float32))
    np.save(root / "depth_text.npy", np.array(["a", "b"]))
    (root / "envelope_inf.yaml").write_text("max_joint_speed_rad_s: .inf\n")
    (root / "envelope_fast.yaml").write_text("max_joint_speed_rad_s: 50\n")
    (root / "envelope_nan.yaml").write_text("max_tcp_speed_m_s: .nan\n")
    (root / "envelope_far.yaml").write_text("workspace_max_m: [5, 5, 5]\n")
    (root / "envelope_joints.yaml").write_text("joint_limits_rad: [[-10, 10], [-1, 1], [-1, 1], [-1, 1], [-1, 1], "
                                               "[-1, 1]]\n")
    (root / "envelope_key.yaml").write_text("max_speed: 1\n")
    (root / "poses_bad.csv").write_text("image,x,y,z,rx,ry,rz\na.png,0.1,0.2,x,0,0,0\n")
    (root / "poses_header.csv").write_text("name,px,py\na.png,1,2\n")
    (root / "poses_short.csv").write_text("image,x,y,z,rx,ry,rz\na.png,0.1\n")
    (root / "poses_mm.csv").write_text("image,x,y,z,rx,ry,rz\na.png,100,200,300,0,0,0\n")
    (root / "moveit_short.yaml").write_text("- effector_wrt_world: [1, 0, 0]\n  object_wrt_sensor: [1, 0, 0]\n")
    (root / "easy_missing.yaml").write_text("samples:\n- robot: {translation: {x: 0, y: 0}}\n")
    (root / "poses_nan.yaml").write_text("poses:\n- image: a.png\n  tcp_pose: [.nan, 0, 0, 0, 0, 0]\n")
    (root / "a_file").write_text("a file, not a folder")
    (root / "board_mm.yaml").write_text("type: checkerboard\ninner_corners: [9, 7]\nsquare_size_m: 20\n")
    (root / "board_huge.yaml").write_text("type: checkerboard\ninner_corners: [100000, 100000]\n"
                                          "square_size_m: 0.02\n")
    (root / "rack_mm.yaml").write_text("pitch_m: 20\nrows: 5\ncols: 10\nhole_radius_m: 9.5\n")
    (root / "rack_holes.yaml").write_text("pitch_m: 0.022\nrows: 100000\ncols: 100000\nhole_radius_m: 0.0095\n")
    rack = ("{T_base_rack: [[1, 0, 0, 0.45], [0, 1, 0, 0], [0, 0, 1, 0.06], [0, 0, 0, 1]], "
            "size_m: [0.24, 0.13, 0.06], depth_m: 0.04, rows: ROWS, cols: 10, pitch_m: 0.022}")
    (root / "layout_holes.yaml").write_text(f"racks:\n  source: {rack.replace('ROWS', '100000')}\n"
                                            f"  destination: {rack.replace('ROWS', '2')}\n")
    (root / "scene_mm.yaml").write_text("rack: {center_m: [450, 0, 30], size_m: [200, 100, 60]}\n")
    (root / "check_poses_deg.yaml").write_text("check_poses:\n- name: a\n  q: [0, -90, 90, -90, -90, 0]\n")
    os.symlink(root / "out_loop2", root / "out_loop")
    os.symlink(root / "out_loop", root / "out_loop2")
    os.mkfifo(root / "out_fifo")  # an output that is a FIFO, like /dev/null a node no rename may replace


@pytest.fixture(scope="session")
def bad_files(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("bad files ünï")
    _make_bad_files(root)
    return root


# ---- the cases ----

NUMBER_VALUES = ("nan", "inf", "-inf", "1e999", "abc", "")


def _numeric(script, head, option, extra_bad=(), rest=()):
    """Cases for one numeric option: nan, inf, text... plus the option's own out-of-range values."""
    return [Case(script, (*head, option, value, *rest), (option,)) for value in (*NUMBER_VALUES, *extra_bad)]


def _yaml_inputs(script, head, option, rest=(), names=YAML_NAMES):
    return [Case(script, (*head, option, f"@{name}", *rest), (f"@{name}",)) for name in names]


CAMERA = "@camera.yaml"  # a real calibrated camera file, copied beside the bad files
CAMERA_VARIANTS = {  # name: (key, index in its data, value) changed in the calibrated camera file
    "camera_fx.yaml": ("camera_matrix", 0, 1e12),
    "camera_cx.yaml": ("camera_matrix", 2, -300.0),
    "camera_k1.yaml": ("distortion_coefficients", 0, 1e6),
}
POSES = str(HANDEYE / "poses.yaml")
IMAGES = str(HANDEYE / "images")
VALID = str(SAMPLE_BOARDS / "validation" / "ok")


def _cases() -> list[Case]:
    cases: list[Case] = []
    intr = ("intrinsics", "--out", "@out/camera.yaml")
    # intrinsics: inputs
    cases += _yaml_inputs("calib", intr, "--detections")
    cases += _yaml_inputs("calib", (*intr, "--images", "@images/dup1"), "--board")
    cases += [Case("calib", (*intr, "--images", f"@images/{folder}"), (f"@images/{folder}", cause))
              for folder, cause in (("tiny", "too small"), ("thin", "too small"), ("huge", "megapixel limit"),
                                    ("corrupt", "corrupt"), ("empty_file", "corrupt"), ("text_only", "no images"),
                                    ("nowhere", "not found"))]
    cases += [Case("calib", (*intr, "--images", "@images/dup*/*.png"), ("view_00.png", "unique"))]
    cases += [Case("calib", (*intr, "--images", "@images/nothing*.png"), ("no files match",))]
    cases += [Case("calib", ("intrinsics", "--out", "@out/c.yaml"), ("exactly one of",))]
    cases += [Case("calib", ("intrinsics", "--out", "@out/c.yaml", "--images", IMAGES, "--detections", POSES),
                   ("exactly one of",))]
    cases += _numeric("calib", (*intr, "--images", IMAGES), "--jobs", ("0", "-3", "1.5", "257"))
    cases += _numeric("calib", (*intr, "--images", IMAGES), "--working-distance", ("0", "-1", "1e6", "450"))
    cases += _numeric("calib", (*intr, "--images", IMAGES, "--pattern", "9x6"), "--square",
                      ("0", "-0.02", "1e-9", "20"))
    cases += [Case("calib", (*intr, "--images", IMAGES, "--pattern", p, "--square", "0.02"), ("pattern",))
              for p in ("9", "axb", "0x0", "1x1", "-9x6", "100000x100000")]
    cases += [Case("calib", (*intr, "--images", IMAGES, "--distortion", "fisheye"), ("--distortion",))]
    # handeye
    he = ("handeye", "--out", "@out/handeye.yaml", "--camera-poses", POSES)
    cases += _yaml_inputs("calib", he, "--poses")
    cases += _yaml_inputs("calib", ("handeye", "--out", "@out/h.yaml", "--poses", POSES), "--camera-poses",
                          names=YAML_NAMES[:9])
    cases += _yaml_inputs("calib", ("handeye", "--out", "@out/h.yaml", "--poses", POSES, "--images", IMAGES),
                          "--intrinsics")
    cases += [Case("calib", (*he[:-2], "--camera-poses", POSES, "--poses", f"@{name}"), (f"@{name}",))
              for name in ("poses_bad.csv", "poses_header.csv", "poses_short.csv", "poses_mm.csv",
                           "moveit_short.yaml", "easy_missing.yaml", "poses_nan.yaml")]
    for option, bad in (("--robot-sigma-mm", ("0", "-1", "1e9")), ("--robot-sigma-deg", ("0", "-1", "90")),
                        ("--pixel-sigma-px", ("0", "-0.5", "1e9"))):
        cases += _numeric("calib", (*he, "--poses", POSES), option, bad)
    cases += [Case("calib", (*he, "--poses", POSES, "--setup", "eye-on-head"), ("--setup",))]
    cases += [Case("calib", ("handeye", "--out", "@out/h.yaml", "--poses", POSES, "--images", IMAGES),
                   ("--intrinsics",))]
    # validate / drift
    for kind in ("validate", "drift"):
        base = (kind, "--out", "@out/verification.yaml", "--poses", f"{VALID}/poses.yaml", "--images",
                f"{VALID}/images")
        cases += _yaml_inputs("calib", (*base, "--handeye", POSES), "--intrinsics", names=YAML_NAMES[:10])
        cases += _yaml_inputs("calib", (*base, "--intrinsics", "@camera.yaml"), "--handeye", names=YAML_NAMES[:10])
    cases += [Case("calib", ("drift", "--intrinsics", "@camera.yaml", "--handeye", "@handeye.yaml", "--live"),
                   ("--live needs",))]
    cases += _numeric("calib", ("drift", "--intrinsics", "@camera.yaml", "--handeye", "@handeye.yaml", "--live"),
                      "--timeout", ("0", "-1", "1e12"))
    cases += [Case("calib", ("drift", "--intrinsics", "@camera.yaml", "--handeye", "@handeye.yaml", "--live",
                             "--robot-host", UNREACHABLE, "--check-poses",
                             str(SAMPLE_BOARDS / "validation" / "check_poses.yaml"), "--timeout", "1",
                             "--capture-dir", "@out/capture"), (f"--robot-host {UNREACHABLE}",), 1)]
    # status
    st = ("status", "--handeye", "@handeye.yaml")
    cases += _yaml_inputs("calib", st, "--intrinsics", names=YAML_NAMES[:10])
    cases += _yaml_inputs("calib", ("status", "--intrinsics", "@camera.yaml"), "--handeye", names=YAML_NAMES[:10])
    cases += [Case("calib", ("status", "--intrinsics", "@camera.yaml", "--handeye", "@handeye.yaml", "--record",
                             f"@{name}"), (f"@{name}", "verification record")) for name in ("bomb.yaml", "huge.yaml",
                                                                                            "garbage.yaml")]
    cases += _numeric("calib", ("status", "--intrinsics", "@camera.yaml", "--handeye", "@handeye.yaml"),
                      "--max-age-h", ("0", "-1", "1e9"))
    # capture, frames export, export, sample-boards, demo
    cap = ("capture", "--robot", UNREACHABLE, "--camera", "sim:127.0.0.198", "--out", "@out/capture")
    for option, bad in (("--stations", ("2", "201", "1.5")), ("--distance", ("0", "5", "450")),
                        ("--tilt", ("10", "90")), ("--clearance", ("-0.01", "10")), ("--timeout", ("0", "1e12")),
                        ("--seed", ("-1", "4294967296"))):
        cases += _numeric("calib", cap, option, bad)
    cases += [Case("calib", (*cap, "--mount-guess", v), ("--mount-guess",)) for v in ("1,2,3", "a,b,c,d,e,f",
                                                                                       "nan,0,0,0,0,0")]
    cases += [Case("calib", (*cap, "--board-pose", "1,2"), ("--board-pose",))]
    cases += [Case("calib", ("frames", "export", "--camera", "bag:/nowhere.db3", "--out", "@out/frames", "--every",
                             v), ("--every",)) for v in ("0", "-1", "x", "10000000")]
    cases += [Case("calib", ("frames", "export", "--camera", "bag:/nowhere.db3", "--out", "@out/frames", "--limit",
                             v), ("--limit",)) for v in ("0", "-5")]
    cases += _yaml_inputs("calib", ("export", "--format", "opencv", "--out", "@out/c.yaml"), "--intrinsics",
                          names=YAML_NAMES[:10])
    cases += [Case("calib", ("export", "--intrinsics", "@camera.yaml", "--format", "matlab"), ("--format",))]
    cases += [Case("calib", ("sample-boards", "--out", str(SAMPLE_BOARDS)), ("already holds", "--force"))]
    cases += _numeric("calib", ("sample-boards", "--out", "@out/samples"), "--seed", ("-1", "1.5", "4294967296"))
    # outputs: every --out gets an existing folder, a file as its folder, an unwritable place, a symlink loop, a FIFO
    file_outputs = [
        ("calib", ("intrinsics", "--images", IMAGES), "--out"),
        ("calib", ("handeye", "--poses", POSES, "--camera-poses", POSES), "--out"),
        ("calib", ("validate", "--intrinsics", "@camera.yaml", "--handeye", "@handeye.yaml"), "--out"),
        ("calib", ("export", "--intrinsics", "@camera.yaml", "--format", "ros"), "--out"),
        ("grasp", ("complete", "--rgb", "x.png", "--depth", "x.npy", "--intrinsics", "x.yaml"), "--out"),
        ("grasp", ("plan", "--from-q", "0,0,0,0,0,0", "--to-pose", "0.4,0,0.3,3.14,0,0"), "--plot"),
        ("grasp", ("train-cues", "--data", "x"), "--out"),
    ]
    for script, head, option in file_outputs:
        for target, cause in (("@out_existing_dir", "is a directory"), ("@a_file/x.yaml", "is a file"),
                              ("/proc/calib_test/x.yaml", "cannot write"), ("@out_loop", "symlink"),
                              ("@out_fifo", "FIFO")):
            cases.append(Case(script, (*head, option, target), (option, cause)))
    folder_outputs = [
        ("calib", ("capture", "--robot", UNREACHABLE, "--camera", "sim:127.0.0.198"), "--out"),
        ("calib", ("frames", "export", "--camera", "bag:/nowhere.db3"), "--out"),
        ("calib", ("sample-boards",), "--out"),
        ("calib", ("demo",), "--out"),
        ("grasp", ("tube-scenes",), "--out"),
        ("grasp", ("render-scenes",), "--out"),
    ]
    for script, head, option in folder_outputs:
        for target, cause in (("@a_file", "is a file"), ("@a_file/sub", "is a file"),
                              ("/proc/calib_test", "cannot write"), ("@out_loop", "symlink")):
            cases.append(Case(script, (*head, option, target), (option, cause)))
    cases += [Case("grasp", ("tube-scenes", "--out", str(TUBE_SCENES)), ("already holds", "--force"))]
    # grasp perception
    comp = ("complete", "--out", "@out/depth.npy")
    cases += [Case("grasp", (*comp, "--rgb", "@images/dup1/view_00.png", "--intrinsics", CAMERA, "--depth",
                             f"@{name}"), (f"@{name}",)) for name in ("depth_empty.npy", "depth_truncated.npy",
                                                                       "depth_3x4.npy", "depth_1d.npy",
                                                                       "depth_text.npy", "missing.npy", "garbage.yaml")]
    cases += [Case("grasp", (*comp, "--depth", "@depth_ok.npy", "--intrinsics", CAMERA, "--rgb",
                             f"@images/{folder}/a.{ext}"), (f"@images/{folder}",))
              for folder, ext in (("tiny", "png"), ("huge", "png"), ("corrupt", "jpg"), ("empty_file", "png"))]
    cases += _yaml_inputs("grasp", (*comp, "--rgb", "@images/dup1/view_00.png", "--depth", "@depth_ok.npy"),
                          "--intrinsics", names=YAML_NAMES[:10])
    cases += _numeric("grasp", (*comp, "--rgb", "x.png", "--depth", "x.npy", "--intrinsics", "x.yaml"),
                      "--solve-width", ("0", "-1", "16", "100000"))
    tt = ("tube-top", "--intrinsics", CAMERA)
    cases += [Case("grasp", (*tt, "--depth", f"@{name}"), (f"@{name}",))
              for name in ("depth_empty.npy", "depth_truncated.npy", "depth_3x4.npy", "depth_1d.npy", "missing.npy")]
    cases += _numeric("grasp", (*tt, "--depth", "@depth_ok.npy"), "--min-confidence", ("-0.1", "2"))
    cases += _yaml_inputs("grasp", (*tt, "--depth", "@depth_640.npy"), "--rack", names=YAML_NAMES[:10])
    cases += _numeric("grasp", ("eval-depth", "--dataset", "x"), "--solve-width", ("0",))
    cases += [Case("grasp", ("eval-depth", "--dataset", "@nowhere"), ("@nowhere",))]
    ts = ("tube-scenes", "--out", "@out/scenes")
    cases += _numeric("grasp", ts, "--count", ("0", "-1", "10000000000"))
    cases += _numeric("grasp", ts, "--seed", ("-1",))
    cases += [Case("grasp", (*ts, "--size", s), ("--size",)) for s in ("640", "8x8", "axb", "-640x480",
                                                                              "100000x100000", "6000x5000")]
    rs = ("render-scenes", "--out", "@out/renders")
    for option, bad in (("--count", ("0", "10000000")), ("--jobs", ("0", "1000")), ("--spp", ("0", "100000")),
                        ("--views", ("0", "65")), ("--start", ("-1", "10000000"))):
        cases += _numeric("grasp", rs, option, bad)
    cases += [Case("grasp", (*rs, "--size", "100000x100000"), ("--size", "32..8192 px"))]
    cases += [Case("grasp", (*rs, "--mix", m), ("--mix",)) for m in ("1,1,1", "0.5,0.5", "a,b,c")]
    tc = ("train-cues", "--data", "x", "--out", "@out/model.onnx")
    for option, bad in (("--epochs", ("0", "10000000")), ("--steps", ("0",)), ("--batch", ("0", "100000")),
                        ("--width", ("0", "1000"))):
        cases += _numeric("grasp", tc, option, bad)
    # robot, gripper, plan, emulators, pick
    mv = ("robot", "move", "--host", UNREACHABLE, "--dry-run")
    q = "0,-1.5,1.5,-1.5,-1.5,0"
    cases += [Case("grasp", (*mv, "--joints", v), ("--joints",)) for v in ("1,2,3", "a,b,c,d,e,f", "nan,0,0,0,0,0",
                                                                           "inf,0,0,0,0,0", "1,2,3,4,5,6,7")]
    cases += [Case("grasp", (*mv, "--pose", v), ("--pose",)) for v in ("0.4,0,0.3", "0.4,0,0.3,x,0,0")]
    cases += _numeric("grasp", (*mv, "--joints", q), "--speed", ("0", "-0.5", "10"))
    cases += _numeric("grasp", (*mv, "--joints", q), "--acceleration", ("0", "-1", "1000"))
    cases += [Case("grasp", (*mv, "--joints", q, "--envelope", f"@{name}"), (f"@{name}",))
              for name in ("envelope_inf.yaml", "envelope_fast.yaml", "envelope_nan.yaml", "envelope_far.yaml",
                           "envelope_joints.yaml", "envelope_key.yaml", *YAML_NAMES[:10])]
    cases += [Case("grasp", (*mv,), ("exactly one of",)), Case("grasp", (*mv, "--joints", q, "--pose", q),
                                                                ("exactly one of",))]
    cases += [Case("grasp", (*mv, "--joints", "0,0,9,0,0,0"), ("joint 2",)),
              Case("grasp", (*mv, "--joints", q, "--speed", "50"), ("speed",))]
    cases += _numeric("grasp", ("robot", "status", "--host", UNREACHABLE), "--timeout", ("0", "-1", "1e12"))
    cases += [Case("grasp", ("robot", "status", "--host", UNREACHABLE, "--timeout", "1"), (UNREACHABLE,), 1)]
    gr = ("gripper", "status", "--host", UNREACHABLE)
    cases += [Case("grasp", ("gripper", "move", "--host", UNREACHABLE), ("--position",))]
    for option, bad in (("--position", ("-1", "1001", "0.5")), ("--force", ("0", "19", "101")),
                        ("--speed", ("0", "101")), ("--timeout", ("0", "-1", "1e12")), ("--port", ("0", "70000"))):
        cases += _numeric("grasp", gr, option, bad)
    cases += [Case("grasp", ("gripper", "status"), ("--host",))]
    pl = ("plan", "--to-pose", "0.4,0,0.3,3.14,0,0")
    cases += [Case("grasp", (*pl, "--from-q", v), ("--from-q",)) for v in ("1,2,3", "x,0,0,0,0,0", "nan,0,0,0,0,0",
                                                                           "-inf,0,0,0,0,0", "")]
    cases += [Case("grasp", ("plan", "--from-q", q, "--to-pose", v), ("--to-pose",)) for v in ("1", "0,0,0,0,0,x")]
    cases += _numeric("grasp", (*pl, "--from-q", q), "--clearance", ("-0.01", "10"))
    cases += _numeric("grasp", (*pl, "--from-q", q), "--seed", ("-1",))
    cases += [Case("grasp", (*pl, "--from-q", q, "--tcp", "0,0"), ("--tcp",))]
    cases += _yaml_inputs("grasp", (*pl, "--from-q", q), "--scene", names=YAML_NAMES[:10])
    cases += _numeric("grasp", ("emulate-pgi", "--host", UNREACHABLE), "--port", ("0", "65536"))
    cases += _numeric("grasp", ("sim-cell", "--host", UNREACHABLE), "--seed", ("-1", "4294967296"))
    cases += [Case("grasp", ("emulate-ur", "--host", UNREACHABLE, "--version", "9.9"), ("--version",))]
    pick = ("pick", "--robot", UNREACHABLE, "--gripper", UNREACHABLE, "--camera", "sim:127.0.0.198", "--intrinsics",
            CAMERA, "--handeye", POSES)
    cases += [Case("grasp", (*pick, "--log", "@out/p.jsonl", "--png-dir", "@out/png", "--tube", t), ("--tube",))
              for t in ("first", "-1", "1.5")]
    cases += [Case("grasp", (*pick, "--method", "magic"), ("--method",))]
    cases += _numeric("grasp", (*pick, "--log", "@out/p.jsonl", "--png-dir", "@out/png"), "--timeout",
                      ("0", "-1", "1e12"))
    trials = ("trials", "--host", UNREACHABLE, "--out", "@out/trials")
    cases += _numeric("grasp", trials, "--count", ("0", "-1", "10000000"))
    cases += _numeric("grasp", trials, "--seed", ("-1",))
    cases += [Case("grasp", ("trials", "--out", "@a_file"), ("--out", "is a file"))]
    cases += [Case("grasp", (*pick, "--log", "@out_existing_dir"), ("--log", "is a directory")),
              Case("grasp", (*pick, "--png-dir", "@a_file"), ("--png-dir", "is a file"))]
    # physical ranges of file fields, vectors, frame names and camera models
    cases += [Case("calib", (*intr, "--images", "@images/dup1", "--board", f"@{name}"), (f"@{name}", field))
              for name, field in (("board_mm.yaml", "millimetres"), ("board_huge.yaml", "inner_corners"))]
    cases += [Case("grasp", (*tt, "--depth", "@depth_640.npy", "--rack", f"@{name}"), (f"@{name}", field))
              for name, field in (("rack_mm.yaml", "millimetres"), ("rack_holes.yaml", "rows"))]
    cases += [Case("grasp", (*pick, "--log", "@out/p.jsonl", "--png-dir", "@out/png", "--layout",
                             "@layout_holes.yaml"), ("@layout_holes.yaml", "rows"))]
    cases += [Case("grasp", (*pl, "--from-q", q, "--scene", "@scene_mm.yaml"), ("@scene_mm.yaml", "millimetres"))]
    cases += [Case("calib", ("drift", "--intrinsics", "@camera.yaml", "--handeye", "@handeye.yaml", "--live",
                             "--robot-host", UNREACHABLE, "--check-poses", "@check_poses_deg.yaml",
                             "--capture-dir", "@out/capture"), ("@check_poses_deg.yaml", "degrees"))]
    cases += [Case("grasp", (*mv, "--joints", "0,-90,90,-90,-90,0"), ("--joints", "degrees")),
              Case("grasp", (*pl, "--from-q", q, "--tcp", "0,0,150,0,0,0"), ("--tcp", "millimetres")),
              Case("grasp", ("plan", "--from-q", q, "--to-pose", "450,0,300,3.14,0,0"), ("--to-pose", "millimetres")),
              Case("calib", (*cap, "--mount-guess", "0,0,100,0,0,0"), ("--mount-guess", "millimetres"))]
    cases += [Case("calib", (*he, "--poses", POSES, option, name), (option, cause))
              for option, name, cause in (("--child-frame", "", "empty"), ("--child-frame", "tool0", "parent"),
                                          ("--child-frame", "cam era", "not allowed"),
                                          ("--parent-frame", "/base", "cannot start with a '/'"))]
    for name, (_, index, _) in CAMERA_VARIANTS.items():
        field = {0: "fx", 2: "cx"}[index] if name != "camera_k1.yaml" else "k1"
        cases += [Case("calib", ("handeye", "--out", "@out/h.yaml", "--poses", POSES, "--images", IMAGES,
                                 "--intrinsics", f"@{name}"), (f"@{name}", field)),
                  Case("calib", ("export", "--format", "ros", "--intrinsics", f"@{name}"), (f"@{name}", field)),
                  Case("grasp", (*comp, "--rgb", "@images/dup1/view_00.png", "--depth", "@depth_ok.npy",
                                 "--intrinsics", f"@{name}"), (f"@{name}", field))]
    return cases


CASES = _cases()


@pytest.fixture(scope="session")
def calibrated_files(bad_files, calibrated_cell):
    """@camera.yaml / @handeye.yaml: a real calibrated pair beside the bad files."""
    camera, handeye = calibrated_cell
    copy_calibration(camera, handeye, bad_files)
    for name, (key, index, value) in CAMERA_VARIANTS.items():  # models no lens has, see calib.camera_plausibility
        mapping = yaml.safe_load(camera.read_text())
        mapping[key]["data"][index] = value
        (bad_files / name).write_text(dump_yaml(mapping))
    return bad_files


def _resolve(argv, root: Path, out: Path) -> list[str]:
    resolved = []
    for arg in argv:
        if arg.startswith("@out/"):
            arg = str(out / arg[5:])
        elif arg.startswith("@"):
            arg = str(root / arg[1:])
        resolved.append(arg)
    return resolved


def test_the_corpus_is_large():
    assert len(CASES) >= 300, len(CASES)
    assert len({case.label() for case in CASES}) == len(CASES), "duplicate cases"


@pytest.mark.parametrize("case", CASES, ids=[case.label()[:120] for case in CASES])
def test_bad_input(case, calibrated_files, tmp_path, capsys, monkeypatch):
    root = calibrated_files
    out = tmp_path / "out"
    (root / "out_existing_dir").mkdir(exist_ok=True)
    monkeypatch.chdir(tmp_path)
    argv = _resolve(case.argv, root, out)
    entry = cli.main if case.script == "calib" else cli.grasp_main
    try:
        code = entry(argv)
    except SystemExit as exit_:  # argparse's own exits
        code = exit_.code
    captured = capsys.readouterr()
    assert code == case.code, (code, captured.out[-500:], captured.err)
    assert "Traceback" not in captured.err
    lines = [line for line in captured.err.splitlines() if line.strip()]
    assert len(lines) == 1, captured.err
    for fragment in _resolve(case.fragments, root, out):
        assert fragment in lines[0], (fragment, lines[0])
    assert not out.exists() or not any(out.rglob("*")), sorted(out.rglob("*"))
    assert sorted(p.name for p in tmp_path.iterdir()) in ([], ["out"]), sorted(tmp_path.iterdir())
