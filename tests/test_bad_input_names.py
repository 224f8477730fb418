"""Odd file names and odd files in the image folders: real sample images under names that are not UTF-8, beside
macOS resource forks, dangling symlinks, symlink loops and FIFOs, under a name too long for the file system, and a
3 GB file with a valid header. Every command reads the good images, names each file it skips with the reason, never
opens a FIFO, and refuses what it cannot read with one line (exit 2), never a traceback."""

from __future__ import annotations

import os
import shutil

import numpy as np
import pytest
import yaml

import cli
from calib.camera_file import camera_info_mapping
from calib.files import dump_yaml
from calib.intrinsics.image_set import find_images
from calib.transforms import nested_list
from conftest import SAMPLE_BOARDS, assert_one_error_line, bounded
from grasp.tubes.recorded_views import RecordedView, write_views

INTRINSICS = SAMPLE_BOARDS / "intrinsics"
HANDEYE = SAMPLE_BOARDS / "handeye"
NOT_UTF8 = os.fsdecode(b"view_\xff03.png")  # the byte 0xff is not UTF-8: Python holds it as a lone surrogate
APPLEDOUBLE = b"\x00\x05\x16\x07\x00\x02\x00\x00Mac OS X        " + bytes(4000)  # a ._NAME resource fork's header
LONG_NAME = "v" * 296 + ".png"  # 300 bytes: above the 255 every file system allows
FIFO_SECONDS = 120  # a command that opened a FIFO would block forever: end the run with the stacks instead


def run(script: str, argv, capsys) -> tuple[int, str, str]:
    """Run `calib ARGV` or `grasp ARGV` in this process; (exit code, stdout, stderr)."""
    entry = cli.main if script == "calib" else cli.grasp_main
    try:
        code = entry([str(arg) for arg in argv])
    except SystemExit as exit_:
        code = exit_.code
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def copy_views(folder, count=12, source=INTRINSICS):
    """A folder holding the first `count` sample board images; returns it."""
    folder.mkdir(parents=True, exist_ok=True)
    for path in sorted(source.glob("view_*.png"))[:count]:
        shutil.copy(path, folder / path.name)
    return folder


def add_odd_files(folder) -> dict:
    """A resource fork, a dangling symlink, a symlink loop and a FIFO, all named .png; {name: reason expected}."""
    (folder / "._view_00.png").write_bytes(APPLEDOUBLE)
    os.symlink(folder / "gone.png", folder / "dangling.png")
    os.symlink(folder / "loop_b.png", folder / "loop_a.png")
    os.symlink(folder / "loop_a.png", folder / "loop_b.png")
    os.mkfifo(folder / "fifo.png")
    return {"._view_00.png": "hidden file", "dangling.png": "dangling symlink", "loop_a.png": "symlink loop",
            "loop_b.png": "symlink loop", "fifo.png": "FIFO"}


def test_each_odd_file_is_skipped_with_its_reason(tmp_path):
    folder = copy_views(tmp_path / "views", 2)
    expected = add_odd_files(folder)
    images, skipped = find_images(folder)
    assert [p.name for p in images] == ["view_00.png", "view_01.png"]
    reasons = {path.name: reason for path, reason in skipped}
    assert set(reasons) == set(expected)
    for name, reason in expected.items():
        assert reason in reasons[name], (name, reasons[name])


def test_a_folder_of_only_odd_files_names_them_in_one_line(tmp_path, capsys):
    folder = tmp_path / "views"
    folder.mkdir()
    add_odd_files(folder)
    with bounded(FIFO_SECONDS):
        code, _, err = run("calib", ["intrinsics", "--images", folder, "--out", tmp_path / "out" / "camera.yaml"],
                           capsys)
    assert_one_error_line(code, err, "no images", "skipped ._view_00.png: hidden file", "fifo.png", "symlink loop")
    assert not (tmp_path / "out").exists()


def test_intrinsics_reads_a_name_that_is_not_utf8_and_skips_the_odd_files(tmp_path, capsys):
    folder = copy_views(tmp_path / "views")
    os.rename(folder / "view_03.png", folder / NOT_UTF8)
    expected = add_odd_files(folder)
    out = tmp_path / "out" / "camera.yaml"
    with bounded(FIFO_SECONDS):
        code, stdout, err = run("calib", ["intrinsics", "--images", folder, "--out", out], capsys)
    assert code == 0, err
    assert "Traceback" not in err
    assert "view_\\xff03.png: 63 corners" in stdout  # read, and printed with the byte escaped
    assert "views used: 12," in stdout
    for name, reason in expected.items():
        assert any(line.startswith(f"skipped {name}: ") and reason in line for line in stdout.splitlines()), name
    camera = yaml.safe_load(out.read_text(encoding="utf-8"))
    assert "view_\\xff03.png" in camera["calibration"]["per_view_rms_px"]
    assert (tmp_path / "out" / "camera_report.png").stat().st_size > 10_000  # the report draws the name too


def test_a_name_too_long_is_one_line(tmp_path, capsys):
    too_long = tmp_path / LONG_NAME
    code, _, err = run("calib", ["intrinsics", "--images", too_long, "--out", tmp_path / "camera.yaml"], capsys)
    assert_one_error_line(code, err, "file name too long", "300 bytes", "255")
    code, _, err = run("calib", ["handeye", "--poses", too_long.with_suffix(".yaml"), "--camera-poses",
                                 HANDEYE / "poses.yaml", "--out", tmp_path / "handeye.yaml"], capsys)
    assert_one_error_line(code, err, "pose file", "file name too long")
    code, _, err = run("calib", ["intrinsics", "--images", INTRINSICS, "--out", too_long], capsys)
    assert_one_error_line(code, err, "--out", "file name too long")
    # any other place a name is first used (here a data set folder) gives the same one line
    code, _, err = run("grasp", ["eval-depth", "--dataset", too_long], capsys)
    assert_one_error_line(code, err, LONG_NAME, "file name too long (300 bytes")


def test_a_3_gb_image_with_a_valid_header_is_refused_before_it_is_read(tmp_path, capsys):
    folder = copy_views(tmp_path / "views", 1)
    huge = folder / "view_01.png"
    huge.write_bytes((INTRINSICS / "view_01.png").read_bytes())
    with open(huge, "r+b") as stream:
        stream.truncate(3 * 2**30)  # sparse: the header is a real 640x480 PNG's, the rest holes
    code, _, err = run("calib", ["intrinsics", "--images", folder, "--out", tmp_path / "out" / "camera.yaml"], capsys)
    assert_one_error_line(code, err, "view_01.png", "3072 MiB", "200 MiB limit")
    code, _, err = run("grasp", ["tube-top", "--depth", huge, "--intrinsics", tmp_path / "none.yaml"], capsys)
    assert_one_error_line(code, err, "view_01.png", "depth image file is 3072 MiB")


def test_handeye_skips_a_resource_fork_and_writes_no_report_with_no_report(tmp_path, capsys):
    camera = tmp_path / "camera.yaml"
    code, _, err = run("calib", ["intrinsics", "--images", INTRINSICS, "--out", camera, "--no-report"], capsys)
    assert code == 0, err
    assert not (tmp_path / "camera_report.png").exists()  # intrinsics' own --no-report
    images = shutil.copytree(HANDEYE / "images", tmp_path / "images")
    (images / "._view_00.png").write_bytes(APPLEDOUBLE)
    out = tmp_path / "he" / "handeye.yaml"
    code, stdout, err = run("calib", ["handeye", "--poses", HANDEYE / "poses.yaml", "--images", images,
                                      "--intrinsics", camera, "--out", out, "--no-report", "--no-leave-one-out"],
                            capsys)
    assert code == 0, err
    assert "skipped ._view_00.png: hidden file" in stdout
    assert "views used: 18," in stdout
    assert not list(out.parent.glob("*.png")), "--no-report writes no report"
    assert {p.name for p in out.parent.iterdir()} <= {"handeye.yaml", "camera.refined.yaml"}
    assert f"wrote {out}\n" in stdout
    lines = stdout.splitlines()
    header = next(line for line in lines if line.startswith("method "))
    row = next(line for line in lines if line.startswith("TSAI "))
    # every number column of the method table ends where its header ends (the method names are left-aligned)
    assert [m.end() for m in _cells(header)][1:] == [m.end() for m in _cells(row)][1:]
    assert len(_cells(header)) == len(_cells(row)) == 11
    assert any(line.strip().startswith("spread: ") for line in lines)
    assert any("half-turned board orders: views" in line for line in lines)


def _cells(line):
    """The cells of a table line: runs separated by two spaces or more (a header may hold single spaces)."""
    import re

    return list(re.finditer(r"\S+(?: \S+)*", line))


def _frames_folder(root):
    """A recorded-views folder (grasp locate-tubes --frames) of two flat 320x240 views, with camera.yaml,
    handeye.yaml and layout.yaml beside it; returns (folder, camera, handeye)."""
    size = (320, 240)
    K = np.array([[300.0, 0, 160], [0, 300.0, 120], [0, 0, 1]])
    camera = root / "camera.yaml"
    camera.write_text(dump_yaml(camera_info_mapping(K, np.zeros(5), size, "plumb_bob")))
    handeye = root / "handeye.yaml"
    handeye.write_text(dump_yaml({
        "setup": "eye-in-hand", "T_ee_cam": nested_list(np.eye(4)), "T_base_board": nested_list(np.eye(4)),
        "board": {"type": "checkerboard", "inner_corners": [9, 7], "square_size_m": 0.02},
        "uncertainty_1sigma": {"translation_mm": [0.3, 0.3, 0.3], "rotation_deg": [0.03, 0.03, 0.03]}}))
    T = np.eye(4)
    T[:3, 3] = [0.4, 0.0, 0.5]
    views = [RecordedView(name, number, 0.5 * number, np.full((240, 320, 3), 90, np.uint8),
                          np.full((240, 320), 0.5, np.float32), None, T) for number, name in enumerate("ab", 1)]
    folder = root / "frames"
    write_views(folder, views)
    rack = {"size_m": [0.25, 0.13, 0.05], "depth_m": 0.04, "rows": 5, "cols": 10, "pitch_m": 0.022}
    layout = {"source": {"T_base_rack": nested_list(np.eye(4)), **rack},
              "destination": {"T_base_rack": nested_list(np.eye(4)), **rack, "rows": 2, "cols": 5}}
    (folder / "layout.yaml").write_text(dump_yaml({"racks": layout}))
    return folder, camera, handeye


@pytest.mark.parametrize("kind, fragment", [("fifo", "is a FIFO (named pipe), not a file"),
                                            ("dangling", "dangling symlink"), ("folder", "is a directory")])
def test_locate_tubes_refuses_a_listed_frame_that_is_no_file(kind, fragment, tmp_path, capsys):
    folder, camera, handeye = _frames_folder(tmp_path)
    image = folder / "images" / "b.png"
    image.unlink()
    if kind == "fifo":
        os.mkfifo(image)
    elif kind == "dangling":
        os.symlink(tmp_path / "gone.png", image)
    else:
        image.mkdir()
    with bounded(FIFO_SECONDS):
        code, _, err = run("grasp", ["locate-tubes", "--frames", folder, "--intrinsics", camera, "--handeye",
                                     handeye, "--method", "geometric"], capsys)
    assert_one_error_line(code, err, "b.png", fragment)


def test_locate_tubes_names_a_frame_name_too_long(tmp_path, capsys):
    folder, camera, handeye = _frames_folder(tmp_path)
    frames = yaml.safe_load((folder / "frames.yaml").read_text())
    frames["frames"][1]["image"] = LONG_NAME
    (folder / "frames.yaml").write_text(dump_yaml(frames))
    code, _, err = run("grasp", ["locate-tubes", "--frames", folder, "--intrinsics", camera, "--handeye", handeye,
                                 "--method", "geometric"], capsys)
    assert_one_error_line(code, err, "file name too long (300 bytes")
