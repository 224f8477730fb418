"""Ctrl-C at any moment of `calib intrinsics`, `calib handeye`, `grasp complete` and `grasp tube-scenes`, run as a
user runs them (the console scripts, in child processes; see calib/interrupts.py).

Each command is timed once (that run's outputs are the reference), then SIGINT is sent at 10 moments spread over a
run from the end of the console script's start-up (Python starting and importing cli, timed with `grasp --help`:
Python's own handling), then twice 50 ms apart, then three times (the last two while the first is being handled). Every run ends with
exit code 130 and the last line "interrupted" on stderr, or with 0 when it had finished first; never a traceback
or an abort; its output folder holds every output (each readable) or none, and no temporary file. An interrupted
`grasp tube-scenes` keeps whole scenes only, and a rerun without --force completes the set.

The last tests send real SIGINTs to this process at the moments the runs above hit only by chance: during a commit
of outputs, while the arguments are parsed, during the cleanup of a first interrupt.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from calib import interrupts
from calib.camera_file import read_camera_file
from calib.files import write_file_set
from calib.handeye.handeye_file import read_handeye_file
from conftest import REPO, SAMPLE_BOARDS
from grasp.depth.dataset import INTRINSICS_FILE, TUBES_SUFFIX
from grasp.depth.images import read_depth

pytestmark = pytest.mark.timeout(400)

BIN = REPO / ".venv" / "bin"
SCENES = REPO / "data" / "tube_scenes"
FRACTIONS = [0.05 + 0.1 * k for k in range(10)]
SCENE_COUNT = 3
FILES_PER_SCENE = 7
WAIT_S = 120


def run_with_sigints(argv, delays_s) -> tuple[int, str]:
    """Run argv in a child process and send it SIGINT at each of delays_s (seconds after the start, ascending; none
    once it has ended). Returns its exit code and stderr."""
    proc = subprocess.Popen([str(a) for a in argv], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=REPO)
    start = time.monotonic()
    for delay in delays_s:
        time.sleep(max(0.0, start + delay - time.monotonic()))
        if proc.poll() is not None:
            break
        proc.send_signal(signal.SIGINT)
    try:
        _, stderr = proc.communicate(timeout=WAIT_S)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate(timeout=WAIT_S)
        raise
    return proc.returncode, stderr


@dataclass
class Command:
    """A command under test: its arguments for an output folder, and a check of what that folder holds."""

    name: str
    argv: Callable[[Path], list]  # the arguments for an output folder
    outputs: Callable[[Path, Path], bool]  # (out, reference folder): True when all outputs are there, False if none

    def reference(self, root: Path) -> tuple[Path, float]:
        """Run once unhindered into root/name; returns the folder and the run's duration."""
        out = root / self.name
        start = time.monotonic()
        code, stderr = run_with_sigints(self.argv(out), [])
        assert code == 0, stderr
        return out, time.monotonic() - start


def _files(out: Path) -> list[Path]:
    """The files in out (none when it does not exist); a temporary one (a name starting with '.') fails the test."""
    files = sorted(out.iterdir()) if out.is_dir() else []
    assert not [f.name for f in files if f.name.startswith(".")], files
    return files


def _all_or_none(out: Path, names) -> bool:
    """True when out holds exactly `names`, False when it holds none of them (anything else fails the test)."""
    present = [f.name for f in _files(out)]
    assert present in ([], sorted(names)), present
    return bool(present)


def _intrinsics_outputs(out: Path, reference: Path) -> bool:
    """camera.yaml (the reference's camera matrix) and its report, or neither."""
    if not _all_or_none(out, ("camera.yaml", "camera_report.png")):
        return False
    assert np.allclose(read_camera_file(out / "camera.yaml").camera_matrix,
                       read_camera_file(reference / "camera.yaml").camera_matrix)
    assert cv2.imread(str(out / "camera_report.png")) is not None
    return True


def _handeye_outputs(out: Path, reference: Path) -> bool:
    """handeye.yaml (the reference's X) with the camera model refined beside it when the reference run wrote one,
    or nothing."""
    if not _all_or_none(out, [f.name for f in _files(reference)]):
        return False
    assert np.allclose(read_handeye_file(out / "handeye.yaml").X, read_handeye_file(reference / "handeye.yaml").X)
    return True


def _complete_outputs(out: Path, reference: Path) -> bool:
    """The completed depth (the reference's), or nothing."""
    if not _all_or_none(out, ("depth.exr",)):
        return False
    assert np.allclose(read_depth(out / "depth.exr"), read_depth(reference / "depth.exr"))
    return True


def _scene_outputs(out: Path, reference: Path) -> bool:
    """Whole scenes only, each byte for byte the reference's; True when the set is complete (camera_intrinsics.yaml,
    written last, is there), False otherwise."""
    files = {f.name for f in _files(out)}
    prefixes = {name.removesuffix(TUBES_SUFFIX) for name in files if name.endswith(TUBES_SUFFIX)}
    scene_files = {f.name for f in reference.iterdir() if f.name[:9] in prefixes}
    assert files - {INTRINSICS_FILE} == scene_files, sorted(files)
    assert len(scene_files) == FILES_PER_SCENE * len(prefixes)
    for name in files:
        assert (out / name).read_bytes() == (reference / name).read_bytes(), name
    complete = INTRINSICS_FILE in files
    assert not complete or len(prefixes) == SCENE_COUNT
    return complete


def _handeye_inputs(root: Path) -> Path:
    """The first 10 views of the sample hand-eye set: their poses file (the images are picked by a glob)."""
    poses = yaml.safe_load((SAMPLE_BOARDS / "handeye" / "poses.yaml").read_text())
    poses["poses"] = poses["poses"][:10]
    path = root / "handeye_poses.yaml"
    path.write_text(yaml.safe_dump(poses))
    return path


@pytest.fixture(scope="module")
def commands(tmp_path_factory):
    """The four commands on small inputs, each with its reference folder and duration, and the start-up time of
    the console scripts (Python starting and importing cli: before the commands' own code, Python's handling)."""
    root = tmp_path_factory.mktemp("interrupts")
    intrinsics = Command("intrinsics", lambda out: [BIN / "calib", "intrinsics", "--images",
                                                     SAMPLE_BOARDS / "intrinsics" / "view_0*.png",
                                                     "--out", out / "camera.yaml"], _intrinsics_outputs)
    references = {}
    references["intrinsics"] = (intrinsics, *intrinsics.reference(root / "reference"))
    camera = references["intrinsics"][1] / "camera.yaml"
    poses = _handeye_inputs(root)
    others = [
        Command("handeye", lambda out: [BIN / "calib", "handeye", "--poses", poses, "--images",
                                        SAMPLE_BOARDS / "handeye" / "images" / "view_0*.png", "--intrinsics", camera,
                                        "--no-leave-one-out", "--no-report", "--out", out / "handeye.yaml"],
                _handeye_outputs),
        Command("complete", lambda out: [BIN / "grasp", "complete", "--rgb",
                                         SCENES / "000000002-transparent-rgb-img.jpg", "--depth",
                                         SCENES / "000000002-transparent-depth-img.exr", "--intrinsics",
                                         SCENES / "camera_intrinsics.yaml", "--out", out / "depth.exr"],
                _complete_outputs),
        Command("tube-scenes", lambda out: [BIN / "grasp", "tube-scenes", "--out", out, "--count", SCENE_COUNT,
                                            "--size", "160x120", "--seed", 7], _scene_outputs),
    ]
    for command in others:
        references[command.name] = (command, *command.reference(root / "reference"))
    startup = []
    for _ in range(2):
        start = time.monotonic()
        assert run_with_sigints([BIN / "grasp", "--help"], [])[0] == 0
        startup.append(time.monotonic() - start)
    return root, references, 1.5 * max(startup)


def _moment(startup_s: float, duration_s: float, fraction: float) -> float:
    """The time `fraction` of the way from the end of start-up to the end of a run."""
    return startup_s + fraction * max(duration_s - startup_s, 0.0)


def _check_run(command: Command, code: int, stderr: str, out: Path, reference: Path) -> bool:
    """Check one interrupted run; returns whether it had finished (exit code 0)."""
    assert "Traceback" not in stderr and "FATAL" not in stderr and "Fatal" not in stderr, stderr[-3000:]
    assert code in (0, 130), (code, stderr[-3000:])
    complete = command.outputs(out, reference)
    if code == 0:
        assert complete, "exit 0 but the outputs are not all there"
    else:
        assert stderr.strip().splitlines()[-1] == "interrupted", stderr[-3000:]
    return code == 0


NAMES = ("intrinsics", "handeye", "complete", "tube-scenes")


@pytest.mark.parametrize("name", NAMES)
def test_sigint_at_ten_moments_ends_cleanly(commands, name):
    root, references, startup = commands
    command, reference, duration = references[name]
    finished = []
    for k, fraction in enumerate(FRACTIONS):
        out = root / f"{name}-moment{k}"
        code, stderr = run_with_sigints(command.argv(out), [_moment(startup, duration, fraction)])
        finished.append(_check_run(command, code, stderr, out, reference))
    assert not all(finished), "no run was interrupted: the moments do not cover the runs"


@pytest.mark.parametrize("name", NAMES)
def test_repeated_sigint_ends_cleanly(commands, name):
    """Two SIGINTs 50 ms apart mid-run, then three early in a run: the second and third arrive while the first is
    being handled (KeyboardInterrupt propagating, worker threads being joined, the output commit finishing)."""
    root, references, startup = commands
    command, reference, duration = references[name]
    first = _moment(startup, duration, 0.5)
    second = _moment(startup, duration, 0.3)
    for label, delays in (("double", [first, first + 0.05]), ("triple", [second, second + 0.01, second + 0.1])):
        out = root / f"{name}-{label}"
        code, stderr = run_with_sigints(command.argv(out), delays)
        _check_run(command, code, stderr, out, reference)


def test_interrupted_tube_scenes_resume_without_force(commands):
    root, references, startup = commands
    command, reference, duration = references["tube-scenes"]
    out = root / "tube-scenes-resumed"
    code, stderr = run_with_sigints(command.argv(out), [_moment(startup, duration, 0.5)])
    assert code == 130, (code, stderr)
    assert not _scene_outputs(out, reference)
    kept = len(list(out.glob("*" + TUBES_SUFFIX)))
    rerun = subprocess.run([str(a) for a in command.argv(out)], capture_output=True, text=True, cwd=REPO,
                           timeout=WAIT_S)
    assert rerun.returncode == 0, rerun.stderr
    assert f"wrote {SCENE_COUNT - kept} scenes" in rerun.stdout
    assert (f"{kept} were already there" in rerun.stdout) == (kept > 0)
    assert _scene_outputs(out, reference)
    again = subprocess.run([str(a) for a in command.argv(out)], capture_output=True, text=True, cwd=REPO,
                           timeout=WAIT_S)
    assert again.returncode == 2 and "--force" in again.stderr  # a finished set is not written again by accident


def _sigint_self() -> None:
    """Send this process a real SIGINT and give its handler the chance to run."""
    os.kill(os.getpid(), signal.SIGINT)
    time.sleep(0.05)


def test_a_sigint_during_a_commit_is_raised_after_the_whole_set_is_written(tmp_path):
    files = {tmp_path / "a.yaml": b"a: 1\n", tmp_path / "b.yaml": b"b: 2\n"}
    with interrupts.handled(until_exit=False), pytest.raises(KeyboardInterrupt), interrupts.raising():
        with interrupts.deferred():
            _sigint_self()
            write_file_set(files)  # deferred inside deferred: the signal stays held until the outer block ends
            assert all(path.read_bytes() == data for path, data in files.items())
        pytest.fail("the held SIGINT was not raised when the deferred block ended")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.yaml", "b.yaml"]


def test_a_sigint_while_arguments_are_parsed_is_raised_when_the_command_starts():
    with interrupts.handled(until_exit=False):
        _sigint_self()  # not raised here: no command runs yet
        with pytest.raises(KeyboardInterrupt), interrupts.raising():
            pytest.fail("the held SIGINT was not raised as the command started")


def test_after_the_first_sigint_further_ones_are_swallowed_and_the_previous_handler_returns():
    previous = signal.getsignal(signal.SIGINT)
    cleaned = False
    with interrupts.handled(until_exit=False), pytest.raises(KeyboardInterrupt), interrupts.raising():
        try:
            _sigint_self()
        except KeyboardInterrupt:
            _sigint_self()  # during the cleanup of the first one: not interrupted again
            _sigint_self()
            cleaned = True
    assert cleaned  # and the command still ended as interrupted (pytest.raises)
    assert signal.getsignal(signal.SIGINT) is previous


def test_an_error_a_library_makes_of_the_interrupt_ends_the_command_as_interrupted():
    with interrupts.handled(until_exit=False), pytest.raises(KeyboardInterrupt), interrupts.raising():
        try:
            _sigint_self()
        except KeyboardInterrupt as interrupt:
            raise ImportError("initialization failed") from interrupt  # as pybind11 does during a module's import
