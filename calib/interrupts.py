"""Ctrl-C (SIGINT) in the console commands: whatever the moment of the signal, a command ends with the line
"interrupted" and exit code 130, no traceback, and each set of output files written whole or not at all.

- The first SIGINT while a command runs (`raising`) raises KeyboardInterrupt in the main thread; one that arrives
  while the arguments are parsed is held and raised as the command starts. Once one has arrived, the command ends
  as interrupted whatever a library made of the KeyboardInterrupt.
- Inside `deferred` (calib.files.write_file_set: staging and renaming a set of files) it is held and raised when the
  block ends, so an interrupted commit still puts the whole set in place.
- Every later SIGINT is swallowed, and after a console command SIGINT is ignored, so the cleanup run by the first
  one (worker threads joined, worker processes terminated) finishes. A KeyboardInterrupt raised in that cleanup
  would let the interpreter finalise while a worker thread is inside OpenCV; when that thread takes the GIL back
  it is ended by pthread_exit, whose forced unwinding through OpenCV's catch(...) aborts the process ("FATAL:
  exception not rethrown" or "terminate called without an active exception", exit 134).
- An interrupted console command then exits without Python's finalisation (`interrupted_exit_code`).
- Worker processes ignore SIGINT (`ignore_in_worker`): the terminal sends Ctrl-C to the whole process group, and
  the parent, which writes the outputs, ends its workers itself.

The handler is Python's (it runs in the main thread between bytecodes), so a SIGINT during a long native call
takes effect when the call returns. A SIGINT before the command's code runs (the interpreter starting and
`import cli`, the first ~0.1 s) gets Python's own handling.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading


class _State:
    """What the handler knows: whether the first SIGINT may raise now, and what has arrived."""

    def __init__(self):
        self.raising = False  # a command runs: the first SIGINT raises KeyboardInterrupt
        self.holding = 0  # depth of `deferred` blocks
        self.received = 0  # SIGINTs since the handler was installed
        self.pending = False  # the first SIGINT arrived while it could not raise


_state = _State()


def _on_sigint(signum, frame) -> None:
    """The SIGINT handler: raise on the first signal when a command runs outside a deferred block, hold it
    otherwise, swallow every later one."""
    _state.received += 1
    if _state.received > 1:
        return
    if _state.raising and not _state.holding:
        raise KeyboardInterrupt
    _state.pending = True


def _raise_pending() -> None:
    """Raise the held first SIGINT as KeyboardInterrupt, when there is one and a command runs outside a deferred
    block."""
    if _state.pending and _state.raising and not _state.holding:
        _state.pending = False
        raise KeyboardInterrupt


@contextlib.contextmanager
def handled(until_exit: bool):
    """Handle SIGINT as this module describes while the block runs. With until_exit (a console command: the process
    ends after the block) SIGINT is ignored after it, so a SIGINT while Python shuts down (joining threads, running
    atexit callbacks, or after it has reset its handlers, which would let the signal kill the process) changes
    nothing; otherwise the previous handler comes back. Nothing changes when SIGINT is ignored (a background job of
    a script) or outside the main thread."""
    global _state
    _state = _State()
    if threading.current_thread() is not threading.main_thread() or signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        yield
        return
    previous = signal.signal(signal.SIGINT, _on_sigint)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN if until_exit else previous)


@contextlib.contextmanager
def raising():
    """The block is the command's work: a first SIGINT (also one held since `handled` began) raises
    KeyboardInterrupt in it, and once one has arrived the block ends with KeyboardInterrupt whatever else it does: a
    library may turn the KeyboardInterrupt into another exception (pybind11 raises ImportError "initialization
    failed" for one raised while a native module initialises) or swallow it (an optional import that fails)."""
    _state.raising = True
    try:
        _raise_pending()
        yield
    except Exception:
        if not _state.received:
            raise
    finally:
        _state.raising = False
    if _state.received:
        raise KeyboardInterrupt


@contextlib.contextmanager
def deferred():
    """Hold a first SIGINT while the block runs (a commit of outputs); it is raised as KeyboardInterrupt when the
    outermost deferred block ends. Usable as a decorator. In another thread than the main one (where the handler
    runs) it does nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _state.holding += 1
    try:
        yield
    finally:
        _state.holding -= 1
    _raise_pending()


def interrupted_exit_code(until_exit: bool) -> int:
    """The exit code of an interrupted command, 130, once it has printed "interrupted". A console command
    (until_exit) ends here, its output streams flushed, without Python's finalisation, which has nothing left to
    write (the outputs are complete or absent) and after an interrupt has been seen to abort the process now and
    then ("Fatal Python error: PyThreadState_Get: ... the GIL is released", runtime state finalizing, about one
    run in a few hundred: native code calling Python without the GIL while the interpreter shuts down)."""
    if until_exit:
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(OSError, ValueError):
                stream.flush()
        os._exit(130)
    return 130


def ignore_in_worker() -> None:
    """Initializer of worker processes: ignore SIGINT (the parent process handles Ctrl-C and ends its workers)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
