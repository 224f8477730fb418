"""Outputs never replace what is not a regular file, and never overwrite the command's own inputs.

An output path (or a file a command writes beside it, such as `<out>_report.png` or the verification log) that is a
character device, a FIFO or a Unix socket is refused before any work: exit 2, one line naming the path, no
traceback, the node still the same node afterwards and nothing written beside it. An output that is one of the
command's input files (the same path, a hard link or a symlink to it) is refused the same way, and the input keeps
its bytes. Commands run in this process as in tests/test_bad_input_corpus.py.
"""

from __future__ import annotations

import os
import shutil
import socket
import stat
from pathlib import Path

import pytest

import cli
from calib.errors import InputError
from calib.files import atomic_write_text, refuse_overwriting_inputs, write_file_set
from conftest import REPO, SAMPLE_BOARDS

pytestmark = pytest.mark.timeout(120)  # a FIFO opened by mistake would block: the run ends instead of hanging

INTRINSICS_IMAGES = SAMPLE_BOARDS / "intrinsics"
HANDEYE = SAMPLE_BOARDS / "handeye"
VALID = SAMPLE_BOARDS / "validation" / "ok"
SCENES = REPO / "data" / "tube_scenes"
NODE_KINDS = ("character device", "FIFO", "socket")


def make_node(path: Path, kind: str) -> Path:
    """A character device (1,3, what /dev/null is), a FIFO or a bound Unix socket at `path`."""
    if kind == "character device":
        try:
            os.mknod(path, 0o666 | stat.S_IFCHR, os.makedev(1, 3))
        except PermissionError:
            pytest.skip("making a character device node needs root (CAP_MKNOD); not permitted here")
    elif kind == "FIFO":
        os.mkfifo(path)
    else:
        with socket.socket(socket.AF_UNIX) as server:
            server.bind(str(path))
    return path


def identity(path: Path) -> tuple:
    """What a node is, read without following a symlink: its type bits, device number and inode."""
    info = os.lstat(path)
    return stat.S_IFMT(info.st_mode), info.st_rdev, info.st_ino


def run(script: str, argv) -> int:
    """Run `calib ARGV` or `grasp ARGV` in this process; argparse's own exits give their code."""
    entry = cli.main if script == "calib" else cli.grasp_main
    try:
        return entry([str(arg) for arg in argv])
    except SystemExit as exit_:
        return exit_.code


def refused_line(code, capsys, *fragments) -> str:
    """Assert a bad-input exit: 2, one line on stderr holding every fragment, no traceback; returns the line."""
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    for fragment in fragments:
        assert str(fragment) in lines[0], (fragment, lines[0])
    return lines[0]


@pytest.fixture(autouse=True)
def in_tmp_folder(tmp_path_factory, monkeypatch):
    """Run each command from an empty folder of its own, so default output paths never land in the repository."""
    monkeypatch.chdir(tmp_path_factory.mktemp("cwd"))


@pytest.fixture()
def cell(tmp_path, calibrated_cell):
    """A private copy of a calibrated camera.yaml and handeye.yaml in tmp_path/cell."""
    folder = tmp_path / "cell"
    folder.mkdir()
    for path in calibrated_cell:
        shutil.copy(path, folder / path.name)
    return folder / "camera.yaml", folder / "handeye.yaml"


@pytest.fixture()
def scene(tmp_path):
    """A copy of a shipped tube scene's colour image, raw depth and intrinsics in tmp_path/scene."""
    folder = tmp_path / "scene"
    folder.mkdir()
    files = []
    for name in ("000000002-transparent-rgb-img.jpg", "000000002-transparent-depth-img.exr", "camera_intrinsics.yaml"):
        shutil.copy(SCENES / name, folder / name)
        files.append(folder / name)
    return tuple(files)


def writing_commands(out: Path, cell, scene) -> dict:
    """argv of each command that writes a file, writing it to `out` from real inputs."""
    camera, handeye = cell
    rgb, depth, intrinsics = scene
    return {
        "calib intrinsics": ("calib", ["intrinsics", "--images", INTRINSICS_IMAGES, "--out", out]),
        "calib handeye": ("calib", ["handeye", "--poses", HANDEYE / "poses.yaml", "--images", HANDEYE / "images",
                                    "--intrinsics", camera, "--out", out]),
        "calib validate": ("calib", ["validate", "--intrinsics", camera, "--handeye", handeye, "--poses",
                                     VALID / "poses.yaml", "--images", VALID / "images", "--out", out]),
        "calib export": ("calib", ["export", "--intrinsics", camera, "--format", "ros", "--out", out]),
        "grasp complete": ("grasp", ["complete", "--rgb", rgb, "--depth", depth, "--intrinsics", intrinsics,
                                     "--out", out]),
        "grasp plan --plot": ("grasp", ["plan", "--from-q", "0,-1.5,1.5,-1.5,-1.5,0", "--to-pose",
                                        "0.4,0,0.3,3.14,0,0", "--plot", out]),
        "grasp pick --log": ("grasp", ["pick", "--robot", "127.0.0.197", "--gripper", "127.0.0.197", "--camera",
                                       "sim:127.0.0.198", "--intrinsics", camera, "--handeye", handeye, "--log", out]),
    }


COMMANDS = ("calib intrinsics", "calib handeye", "calib validate", "calib export", "grasp complete",
            "grasp plan --plot", "grasp pick --log")


@pytest.mark.parametrize("kind", NODE_KINDS)
@pytest.mark.parametrize("command", COMMANDS)
def test_an_output_that_is_a_node_is_refused_and_left_as_it_is(command, kind, tmp_path, cell, scene, capsys):
    folder = tmp_path / "nodes"
    folder.mkdir()
    node = make_node(folder / "out.npy", kind)
    before, listing = identity(node), sorted(os.listdir(folder))
    script, argv = writing_commands(node, cell, scene)[command]
    refused_line(run(script, argv), capsys, node, {"character device": "device", "FIFO": "FIFO",
                                                   "socket": "socket"}[kind])
    assert identity(node) == before
    assert sorted(os.listdir(folder)) == listing


def test_a_symlink_to_a_device_is_refused_and_neither_is_touched(tmp_path, cell, capsys):
    node = make_node(tmp_path / "null", "character device")
    link = tmp_path / "camera.ros.yaml"
    link.symlink_to(node)
    before = identity(node)
    code = run("calib", ["export", "--intrinsics", cell[0], "--format", "ros", "--out", link])
    refused_line(code, capsys, link, "device")
    assert identity(node) == before and link.is_symlink() and os.readlink(link) == str(node)


DERIVED = {  # command -> (argv writing OUT/main output, the name beside it that is written too)
    "calib intrinsics": (lambda out, cell: ("calib", ["intrinsics", "--images", INTRINSICS_IMAGES, "--out",
                                                      out / "camera.yaml"]), "camera_report.png"),
    "calib handeye": (lambda out, cell: ("calib", ["handeye", "--poses", HANDEYE / "poses.yaml", "--images",
                                                   HANDEYE / "images", "--intrinsics", cell[0], "--out",
                                                   out / "handeye.yaml"]), "handeye_report.png"),
    "calib validate": (lambda out, cell: ("calib", ["validate", "--intrinsics", cell[0], "--handeye", cell[1],
                                                    "--poses", VALID / "poses.yaml", "--images", VALID / "images",
                                                    "--out", out / "verification.yaml"]), "verification_log.jsonl"),
    "grasp train-cues": (lambda out, cell: ("grasp", ["train-cues", "--data", SCENES, "--epochs", "1", "--steps",
                                                      "1", "--out", out / "model.onnx"]), "model.card.yaml"),
    "calib frames export": (lambda out, cell: ("calib", ["frames", "export", "--camera", "bag:/nowhere/x.db3",
                                                         "--out", out]), "frames.yaml"),
}


@pytest.mark.parametrize("kind", ("character device", "FIFO"))
@pytest.mark.parametrize("command", tuple(DERIVED))
def test_a_node_where_a_derived_output_goes_is_refused_before_any_work(command, kind, tmp_path, cell, capsys):
    folder = tmp_path / "out"
    folder.mkdir()
    build, derived = DERIVED[command]
    node = make_node(folder / derived, kind)
    before = identity(node)
    script, argv = build(folder, cell)
    refused_line(run(script, argv), capsys, node)
    assert identity(node) == before
    assert os.listdir(folder) == [derived]  # the main output was not written either


# ---- write_file_set itself ----


@pytest.mark.parametrize("kind", NODE_KINDS)
def test_write_file_set_never_renames_over_a_node(kind, tmp_path):
    node = make_node(tmp_path / "node", kind)
    before = identity(node)
    with pytest.raises(InputError) as refused:
        write_file_set({tmp_path / "a.yaml": b"a: 1\n", node: b"data"})
    assert str(node) in str(refused.value)
    assert identity(node) == before
    assert sorted(os.listdir(tmp_path)) == ["node"]  # no temporary file, and the set's other file not written


def test_write_file_set_refuses_a_symlink_to_a_fifo_and_a_dangling_one(tmp_path):
    fifo = make_node(tmp_path / "fifo", "FIFO")
    (tmp_path / "to_fifo").symlink_to(fifo)
    (tmp_path / "dangling").symlink_to(tmp_path / "nothing")
    for link in (tmp_path / "to_fifo", tmp_path / "dangling"):
        with pytest.raises(InputError, match="output not written"):
            atomic_write_text(link, "x")
        assert link.is_symlink()
    assert identity(fifo)[0] == stat.S_IFIFO
    assert sorted(os.listdir(tmp_path)) == ["dangling", "fifo", "to_fifo"]


def test_a_symlink_to_a_regular_file_is_replaced_and_its_target_kept(tmp_path):
    target, link = tmp_path / "target.yaml", tmp_path / "link.yaml"
    target.write_text("old\n")
    link.symlink_to(target)
    atomic_write_text(link, "new\n")
    assert not link.is_symlink() and link.read_text() == "new\n" and target.read_text() == "old\n"


# ---- outputs that are the command's own inputs ----


def _unchanged(path: Path):
    """A check that `path` still holds the bytes it holds now."""
    data = path.read_bytes()
    return lambda: path.read_bytes() == data


def test_intrinsics_out_an_input_image(tmp_path, capsys):
    images = tmp_path / "imgs"
    shutil.copytree(INTRINSICS_IMAGES, images)
    same = _unchanged(images / "view_00.png")
    code = run("calib", ["intrinsics", "--images", images, "--out", images / "view_00.png"])
    refused_line(code, capsys, images / "view_00.png", "--out is the input --images; it would be overwritten")
    assert same() and not (images / "view_00_report.png").exists()


def test_intrinsics_report_beside_out_an_input_image(tmp_path, capsys):
    images = tmp_path / "imgs"
    shutil.copytree(INTRINSICS_IMAGES, images)
    shutil.copy(images / "view_01.png", images / "cam_report.png")  # an earlier run's report, now in the set
    same = _unchanged(images / "cam_report.png")
    code = run("calib", ["intrinsics", "--images", images, "--out", images / "cam.yaml"])
    refused_line(code, capsys, images / "cam_report.png", "the report beside --out is the input --images")
    assert same() and not (images / "cam.yaml").exists()


def test_handeye_out_its_intrinsics(cell, capsys):
    camera = cell[0]
    same = _unchanged(camera)
    code = run("calib", ["handeye", "--poses", HANDEYE / "poses.yaml", "--images", HANDEYE / "images",
                         "--intrinsics", camera, "--out", camera])
    refused_line(code, capsys, f"{camera}: --out is the input --intrinsics; it would be overwritten")
    assert same() and not camera.with_name("camera_report.png").exists()


def test_handeye_out_its_poses(tmp_path, cell, capsys):
    poses = tmp_path / "poses.yaml"
    shutil.copy(HANDEYE / "poses.yaml", poses)
    same = _unchanged(poses)
    code = run("calib", ["handeye", "--poses", poses, "--images", HANDEYE / "images", "--intrinsics", cell[0],
                         "--out", poses])
    refused_line(code, capsys, poses, "--out is the input --poses")
    assert same()


def test_handeye_out_a_symlink_to_its_intrinsics(cell, capsys):
    camera = cell[0]
    link = camera.with_name("link.yaml")
    link.symlink_to(camera)
    same = _unchanged(camera)
    code = run("calib", ["handeye", "--poses", HANDEYE / "poses.yaml", "--images", HANDEYE / "images",
                         "--intrinsics", camera, "--out", link])
    refused_line(code, capsys, link, f"--out is {camera}, the input --intrinsics")
    assert same() and link.is_symlink()


def test_validate_out_its_handeye(cell, capsys):
    camera, handeye = cell
    same = _unchanged(handeye)
    code = run("calib", ["validate", "--intrinsics", camera, "--handeye", handeye, "--poses", VALID / "poses.yaml",
                         "--images", VALID / "images", "--out", handeye])
    refused_line(code, capsys, handeye, "--out is the input --handeye; it would be overwritten")
    assert same() and not handeye.with_name("verification_log.jsonl").exists()


def test_validate_out_a_hard_link_to_its_intrinsics(cell, capsys):
    camera, handeye = cell
    link = camera.with_name("record.yaml")
    os.link(camera, link)
    same = _unchanged(camera)
    code = run("calib", ["validate", "--intrinsics", camera, "--handeye", handeye, "--poses", VALID / "poses.yaml",
                         "--images", VALID / "images", "--out", link])
    refused_line(code, capsys, link, f"--out is {camera}, the input --intrinsics")
    assert same() and os.stat(link).st_nlink == 2


def test_export_out_its_input(cell, capsys):
    camera = cell[0]
    same = _unchanged(camera)
    refused_line(run("calib", ["export", "--intrinsics", camera, "--format", "opencv", "--out", camera]), capsys,
                 f"{camera}: --out is the input --intrinsics; it would be overwritten")
    assert same()


def test_export_out_a_hard_link_to_its_input(cell, capsys):
    camera = cell[0]
    link = camera.with_name("exported.yaml")
    os.link(camera, link)
    same = _unchanged(camera)
    refused_line(run("calib", ["export", "--intrinsics", camera, "--format", "kalibr", "--out", link]), capsys,
                 link, "the input --intrinsics")
    assert same()


def test_export_to_another_file_still_works(cell, capsys):
    out = cell[0].with_name("camera_info.yaml")
    assert run("calib", ["export", "--intrinsics", cell[0], "--format", "ros", "--out", out]) == 0
    assert "distortion_model: plumb_bob" in out.read_text()


@pytest.mark.parametrize("option", ("--depth", "--rgb"))
def test_complete_out_its_depth_or_rgb(option, scene, capsys):
    rgb, depth, intrinsics = scene
    target = depth if option == "--depth" else rgb
    same = _unchanged(target)
    code = run("grasp", ["complete", "--rgb", rgb, "--depth", depth, "--intrinsics", intrinsics, "--out", target])
    refused_line(code, capsys, target, f"--out is the input {option}; it would be overwritten")
    assert same()


def test_complete_out_a_symlink_to_its_depth(scene, capsys):
    rgb, depth, intrinsics = scene
    link = depth.with_name("completed.exr")
    link.symlink_to(depth)
    same = _unchanged(depth)
    code = run("grasp", ["complete", "--rgb", rgb, "--depth", depth, "--intrinsics", intrinsics, "--out", link])
    refused_line(code, capsys, link, "the input --depth")
    assert same() and link.is_symlink()


def test_train_cues_out_its_init(tmp_path, capsys):
    model = tmp_path / "cues.onnx"
    shutil.copy(REPO / "data" / "models" / "cues.onnx", model)
    same = _unchanged(model)
    code = run("grasp", ["train-cues", "--data", SCENES, "--init", model, "--out", model])
    refused_line(code, capsys, model, "--out is the input --init; it would be overwritten")
    assert same() and not (tmp_path / "cues.training").exists()


def test_pick_log_its_handeye(cell, capsys):
    camera, handeye = cell
    same = _unchanged(handeye)
    code = run("grasp", ["pick", "--robot", "127.0.0.197", "--gripper", "127.0.0.197", "--camera", "sim:127.0.0.198",
                         "--intrinsics", camera, "--handeye", handeye, "--log", handeye])
    refused_line(code, capsys, handeye, "--log is the input --handeye")
    assert same()


@pytest.mark.parametrize("command", ("frames export", "drift --live"))
def test_record_the_recording_being_played(command, tmp_path, cell, capsys):
    recording = tmp_path / "take.db3"
    recording.write_bytes(b"SQLite format 3\x00")  # never opened: the refusal comes first
    link = tmp_path / "again.db3"
    os.link(recording, link)
    head = ["frames", "export", "--out", tmp_path / "frames"] if command == "frames export" else [
        "drift", "--intrinsics", cell[0], "--handeye", cell[1], "--live", "--robot-host", "127.0.0.197",
        "--check-poses", SAMPLE_BOARDS / "validation" / "check_poses.yaml", "--capture-dir", tmp_path / "views"]
    code = run("calib", [*head, "--camera", f"bag:{recording}", "--record", link])
    refused_line(code, capsys, link, f"--record is {recording}, the input --camera")
    assert recording.read_bytes() == b"SQLite format 3\x00"
    assert not (tmp_path / "frames").exists() and not (tmp_path / "views").exists()


def test_trials_intrinsics_a_cell_copy_it_would_write(tmp_path, cell, capsys):
    out = tmp_path / "trials"
    (out / "seed_2").mkdir(parents=True)
    camera = shutil.copy(cell[0], out / "seed_2" / "camera.yaml")  # an earlier run's copy of the camera file
    same = _unchanged(camera)
    code = run("grasp", ["trials", "--host", "127.0.0.197", "--out", out, "--seed", "1", "--count", "3",
                         "--intrinsics", camera])
    refused_line(code, capsys, camera, "camera.yaml of cell 2 is the input --intrinsics")
    assert same() and sorted(os.listdir(out)) == ["seed_2"]


def test_refuse_overwriting_inputs_compares_paths_and_inodes(tmp_path):
    a, b = tmp_path / "a.yaml", tmp_path / "b.yaml"
    a.write_text("a\n")
    b.write_text("a\n")  # the same bytes in another file: not the input
    refuse_overwriting_inputs({"--out": b, "--log": None}, {"--in": a, "--images": [tmp_path / "c.png"]})
    refuse_overwriting_inputs({"--out": tmp_path / "new.yaml"}, {"--in": None})
    (tmp_path / "sub").mkdir()
    os.link(a, tmp_path / "hard.yaml")
    (tmp_path / "soft.yaml").symlink_to(a)
    for out in (tmp_path / "sub" / ".." / "a.yaml", tmp_path / "hard.yaml", tmp_path / "soft.yaml"):
        with pytest.raises(InputError, match="--out is .*the input --in; it would be overwritten"):
            refuse_overwriting_inputs({"--out": out}, {"--other": b, "--in": [tmp_path / "c.png", a]})
