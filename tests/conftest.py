"""Shared test helpers: the repository paths, the external data folder, and running the CLI as a user would."""

from __future__ import annotations

import faulthandler
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
SHARED_DATA = REPO.parent / "shared" / "data"
SAMPLE_BOARDS = REPO / "data" / "sample_boards"


def shared_data(name: str) -> Path:
    """Path of a folder of ../shared/data; skips the test with a clear message when it is absent."""
    path = SHARED_DATA / name
    if not path.is_dir():
        pytest.skip(f"external data folder {path} is absent (it ships beside the repo as ../shared/data)")
    return path


def run_cli(*args, timeout=240, cwd=None, script="calib") -> subprocess.CompletedProcess:
    """Run a console command (`calib` or `grasp`) in a child process and capture its output."""
    code = f"import sys, cli; sys.exit(cli.{'main' if script == 'calib' else script + '_main'}())"
    return subprocess.run(
        [sys.executable, "-c", code, *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=cwd or REPO,
    )


def assert_one_error_line(code, stderr: str, *fragments: str, stdout: str = "") -> str:
    """Check a bad-input exit: code 2, one line on stderr naming every fragment, no traceback. Returns the line."""
    assert code == 2, (code, stdout[-300:], stderr)
    assert "Traceback" not in stderr
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert len(lines) == 1, stderr
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])
    return lines[0]


def assert_clean_input_error(proc: subprocess.CompletedProcess, *fragments: str) -> str:
    """assert_one_error_line for a finished subprocess."""
    return assert_one_error_line(proc.returncode, proc.stderr, *fragments, stdout=proc.stdout)


@contextmanager
def bounded(seconds: float):
    """Run a block of blocking calls (ur_rtde's have no timeouts of their own, an opened FIFO blocks); if it takes
    longer than `seconds`, dump the stacks and end the run. The dump goes to the process's own stderr, so this also
    works while capsys holds sys.stderr."""
    faulthandler.dump_traceback_later(seconds, exit=True, file=sys.__stderr__)
    try:
        yield
    finally:
        faulthandler.cancel_dump_traceback_later()


def poll_until(read, done, timeout_s: float = 2.0, interval_s: float = 0.002):
    """Call `read()` until `done(value)` holds or `timeout_s` passed; returns the last value read. A streamed
    state (ur_rtde's receive interface, a status port) can lag the call that changed it on a loaded machine, so
    tests wait for it with a bound instead of reading it once right after the call."""
    deadline = time.monotonic() + timeout_s
    value = read()
    while not done(value) and time.monotonic() < deadline:
        time.sleep(interval_s)
        value = read()
    return value


@pytest.fixture(scope="module")
def emulator(request):
    """A PGI gripper emulator (Modbus RTU over TCP) bound to the requesting test module's `HOST`, for the
    module's tests; stopped after them."""
    from sim.pgi_emulator import PgiEmulator

    instance = PgiEmulator(request.module.HOST).start()
    yield instance
    instance.stop()


@pytest.fixture
def gripper(emulator, request):
    """The PGI driver connected over TCP to the module's gripper emulator, with no object between the fingers."""
    from grasp.gripper.pgi import PgiGripper

    emulator.model.place_object(None)
    with PgiGripper.over_tcp(request.module.HOST) as instance:
        yield instance


def ur_emulator_fixture(host: str, version: str):
    """A module-scoped fixture `emulator`: the UR emulator process for controller `version` on loopback `host`,
    running for the module's tests and stopped after them. Assign it in a test module (`emulator = ...`)."""
    from sim.ur_emulator.launch import start_emulator_process

    @pytest.fixture(scope="module", name="emulator")
    def emulator():
        with start_emulator_process(host, version) as process:
            yield process

    return emulator


pytest_plugins = ["handeye_fixtures"]
