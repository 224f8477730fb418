"""Input files as the file system holds them: names that print anywhere, and what a path is before it is opened.

A name's bytes that are not UTF-8 are printed as \\xNN (calib.errors.printable). not_a_file() looks at a path with
os.stat only, so a FIFO is never opened (opening one blocks until someone writes to it).
"""

from __future__ import annotations

import errno
import os
import stat
from pathlib import Path

from calib.errors import InputError

MAX_NAME_BYTES = 255  # the longest file name (one path component) of ext4, XFS, btrfs, APFS and NTFS


def name_too_long(path) -> str | None:
    """The cause when a name of the path is longer than any file system allows (MAX_NAME_BYTES), else None; looks
    at the text only, so it also serves for paths about to be written."""
    longest = max((len(os.fsencode(part)) for part in Path(path).parts), default=0)
    if longest > MAX_NAME_BYTES:
        return f"file name too long ({longest} bytes; file systems allow {MAX_NAME_BYTES})"
    return None


def not_a_file(path) -> str | None:
    """Why path cannot be read as a file (missing, a dangling symlink, a symlink loop, a name too long, a
    directory, a FIFO, socket or device), or None for a regular file. Only stats the path, never opens it."""
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        return "dangling symlink (its target does not exist)" if os.path.islink(path) else "not found"
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            return "symlink loop"
        if exc.errno == errno.ENAMETOOLONG:
            return name_too_long(path) or f"path too long ({len(os.fsencode(path))} bytes)"
        return exc.strerror or type(exc).__name__
    if stat.S_ISDIR(mode):
        return "is a directory, not a file"
    if stat.S_ISFIFO(mode):
        return "is a FIFO (named pipe), not a file"
    if not stat.S_ISREG(mode):
        return "is a socket or device, not a file"
    return None


def regular_file_size(path, what: str) -> int:
    """The size (bytes) of the regular file at path; InputError naming it and the cause (see not_a_file) otherwise.
    A missing file is '{what} not found'."""
    cause = not_a_file(path)
    if cause == "not found":
        raise InputError(f"{what} not found", path)
    if cause is not None:
        raise InputError(f"{what} {cause}" if cause.startswith("is ") else f"{what}: {cause}", path)
    return os.stat(path).st_size
