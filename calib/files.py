"""File helpers shared by every calibration command: atomic writes, hashes, safe YAML/JSON loading, timestamps."""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import os
import re
import tempfile
from pathlib import Path

import yaml

from calib.errors import InputError
from calib.file_names import name_too_long, not_a_file, regular_file_size
from calib.interrupts import deferred


def sha256_file(path) -> str:
    """Return the hex sha256 of a file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as stream:
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def utc_now_iso() -> str:
    """Return the current UTC time as an ISO 8601 string with a 'Z' suffix, to the second."""
    return _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat().replace("+00:00", "Z")


def _current_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _existing_ancestor(path: Path) -> Path:
    """The nearest folder-or-file on the way up from `path` that exists (`path` itself when it exists)."""
    for candidate in (path, *path.parents):
        if candidate.exists() or candidate.is_symlink():
            return candidate
    return Path(".")


@deferred()
def _check_writable_folder(folder: Path, what: Path, option) -> None:
    """InputError unless a file can be created in `folder` (probed with a real temporary file: root ignores modes;
    Ctrl-C deferred until the probe is removed)."""
    try:
        handle, probe = tempfile.mkstemp(prefix=".write-probe.", dir=folder)
    except OSError as exc:
        raise _refuse(f"cannot write in {folder} ({exc.strerror or exc.__class__.__name__})", what, option) from None
    os.close(handle)
    os.unlink(probe)


def _refuse(cause: str, path, option) -> InputError:
    """The InputError for an output path: `path: option: cause` (the option left out when None)."""
    return InputError(f"{option}: {cause}" if option else cause, path)


def check_output_file(path, option: str | None = "--out") -> Path:
    """Check, before any work, that `path` can be written as a file; InputError naming the option otherwise.

    Refused: an existing directory, a symlink loop, a path below a file, a folder that cannot be written, and an
    existing path that is not a regular file nor a symlink to one (a device such as /dev/null, a FIFO, a socket).
    Missing folders are fine (they are created when the file is written). The path is only looked at (stat), never
    opened.
    """
    path = Path(path)
    if name_too_long(path):
        raise _refuse(name_too_long(path), path, option)
    if path.is_dir():
        raise _refuse("is a directory, expected a file name", path, option)
    try:
        path.resolve(strict=False)
    except (RuntimeError, OSError):
        raise _refuse("symlink loop", path, option) from None
    if path.is_symlink() and not path.exists():
        raise _refuse("a dangling or looping symlink", path, option)
    base = _existing_ancestor(path.parent)
    if not base.is_dir():
        raise _refuse(f"{base} is a file, not a folder", path, option)
    cause = _unreplaceable(path)
    if cause:
        raise _refuse(cause, path, option)
    _check_writable_folder(base, path, option)
    return path


def check_output_folder(path, option: str | None = "--out") -> Path:
    """Check, before any work, that `path` can be a folder we write into; InputError naming the option otherwise."""
    path = Path(path)
    if name_too_long(path):
        raise _refuse(name_too_long(path), path, option)
    if path.is_symlink() and not path.exists():
        raise _refuse("a dangling or looping symlink", path, option)
    base = _existing_ancestor(path)
    if not base.is_dir():
        raise _refuse(f"{base} is a file, not a folder", path, option)
    _check_writable_folder(base, path, option)
    return path


def refuse_existing_data(folder, markers, option: str = "--out") -> None:
    """InputError when `folder` already holds any of `markers` (names of files or folders of an earlier run).

    Commands that write a whole data set call it unless the user gave --force, so shipped or earlier data are
    never overwritten by accident.
    """
    found = [name for name in markers if (Path(folder) / name).exists()]
    if found:
        raise InputError(f"{option}: already holds a data set ({', '.join(found)}); give --force to overwrite it",
                         folder)


@deferred()
def write_file_set(files: dict) -> None:
    """Write several outputs of one command as one set: every file to a temporary name first, then all renamed.

    `files` maps paths to bytes. A failure before the renames leaves none of them (and no temporary file) behind.
    A target that exists and is not a regular file (a directory, a device such as /dev/null, a FIFO, a socket, a
    symlink to one of those or a dangling one) is refused (InputError) before anything is written, and checked again
    right before the renames, so a rename never replaces one. A symlink to a regular file is replaced by the new
    file; the file it pointed to is left as it was. Ctrl-C is deferred until the set is in place (see
    calib.interrupts.deferred), so an interrupt never leaves part of a set or a temporary file.
    """
    targets = [(Path(path), data) for path, data in files.items()]
    _refuse_unreplaceable(path for path, _ in targets)
    staged = []
    try:
        for path, data in targets:
            staged.append((_stage(path, data), path))
        _refuse_unreplaceable(path for _, path in staged)
        for tmp_name, path in staged:
            os.replace(tmp_name, path)
    except BaseException:
        for tmp_name, _ in staged:
            Path(tmp_name).unlink(missing_ok=True)
        raise


def _unreplaceable(path) -> str | None:
    """Why an output must not be written at `path`: it exists and is not a regular file nor a symlink to one (see
    calib.file_names.not_a_file, which only stats it), or None (a regular file, or nothing there yet)."""
    cause = not_a_file(path)
    return None if cause == "not found" else cause


def _refuse_unreplaceable(paths) -> None:
    """InputError naming the first of `paths` that an output must not replace (see _unreplaceable)."""
    for path in paths:
        cause = _unreplaceable(path)
        if cause:
            raise InputError(f"output not written: {cause}", path)


def _same_file(a, b) -> bool:
    """Whether two paths name one file: the same path once resolved, or, both existing, the same inode (a hard
    link, or a symlink to it). Only stats the paths."""
    try:
        if Path(a).resolve() == Path(b).resolve():
            return True
    except (OSError, RuntimeError):
        pass
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def _path_list(given) -> list:
    """An input's paths: none (None), one path, or a list of them."""
    if given is None:
        return []
    return [given] if isinstance(given, (str, os.PathLike)) else list(given)


def refuse_overwriting_inputs(outputs: dict, inputs: dict) -> None:
    """InputError when a file a command will write is one of the files it reads.

    `outputs` maps an option (or a description such as "the report beside --out") to the path written (None: not
    written), `inputs` an option to a path, a list of paths or None. Paths are compared resolved and by inode, so
    a hard link or a symlink to an input counts as that input. Paths are only looked at (stat), never opened.
    """
    written = [(option, path) for option, path in outputs.items() if path is not None]
    for out_option, out_path in written:
        for in_option, given in inputs.items():
            for in_path in _path_list(given):
                if _same_file(out_path, in_path):
                    other = "" if os.fspath(in_path) == os.fspath(out_path) else f"{in_path}, "
                    raise InputError(f"{out_option} is {other}the input {in_option}; it would be overwritten",
                                     out_path)


def check_outputs(outputs: dict, inputs: dict) -> None:
    """Check, before any work, every file a command will write (`outputs`: option or description -> path, None
    for one it will not write): each as check_output_file does, and none of them one of its `inputs` (see
    refuse_overwriting_inputs)."""
    for option, path in outputs.items():
        if path is not None:
            check_output_file(path, option)
    refuse_overwriting_inputs(outputs, inputs)


def _stage(path: Path, data: bytes) -> str:
    """Write bytes to a temporary file beside `path` (mode as a new file would get); returns its name."""
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.chmod(tmp_name, 0o666 & ~_current_umask())
        with os.fdopen(handle, "wb") as stream:
            stream.write(data)
            stream.flush()
            os.fsync(stream.fileno())
    except BaseException:
        Path(tmp_name).unlink(missing_ok=True)
        raise
    return tmp_name


def atomic_write_bytes(path, data: bytes) -> None:
    """Write bytes to `path` through a temporary file in the same folder and a rename.

    A reader never sees a half-written file, and a failure leaves no partial output behind.
    """
    write_file_set({path: data})


def atomic_write_text(path, text: str) -> None:
    """Write UTF-8 text atomically (see `atomic_write_bytes`)."""
    atomic_write_bytes(path, text.encode("utf-8"))


_SAFE_DUMPER = yaml.CSafeDumper if yaml.__with_libyaml__ else yaml.SafeDumper  # libyaml: same text, 4x faster


def dump_yaml(data) -> str:
    """Serialise plain data (dicts, lists, numbers, strings) as block-style YAML, keys in insertion order."""
    return yaml.dump(data, Dumper=_SAFE_DUMPER, sort_keys=False, default_flow_style=None, width=120)


MAX_TEXT_FILE_BYTES = 32 * 2**20  # a YAML/JSON input above 32 MiB is refused before it is parsed
MAX_YAML_ALIASES = 20  # more is refused: k aliases can expand a document at most ~e^(k/e) times (20: ~1600x)


class _AliasBomb(Exception):
    """Raised inside the loader when a document uses more than MAX_YAML_ALIASES aliases."""


class GuardedLoader(yaml.SafeLoader):
    """yaml.SafeLoader that refuses alias bombs and reads exponent floats without a dot (2e-2) as numbers."""

    def __init__(self, stream):
        """Same as SafeLoader; counts the aliases of the stream."""
        super().__init__(stream)
        self.alias_count = 0

    def compose_node(self, parent, index):
        """Compose as SafeLoader does, counting every alias (an alias bomb stops at MAX_YAML_ALIASES)."""
        if self.check_event(yaml.AliasEvent):
            self.alias_count += 1
            if self.alias_count > MAX_YAML_ALIASES:
                raise _AliasBomb
        return super().compose_node(parent, index)


GuardedLoader.add_implicit_resolver("tag:yaml.org,2002:float",
                                    re.compile(r"^[-+]?[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
                                    list("-+0123456789"))


def read_text_limited(path, what: str, limit: int = MAX_TEXT_FILE_BYTES) -> str:
    """The UTF-8 text of an input file (a leading byte order mark, as Excel writes one, dropped), refused
    (InputError naming it and the cause) when missing, not a regular file (a directory, a FIFO...: see
    calib.file_names.regular_file_size), unreadable or above `limit` bytes."""
    path = Path(path)
    size = regular_file_size(path, what)
    if size > limit:
        raise InputError(f"{what} is {size / 2**20:.1f} MiB, above the {limit >> 20} MiB limit", path)
    try:
        return path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read {what}: {exc.__class__.__name__}", path) from None


def parse_yaml_documents(text: str, path, what: str) -> list:
    """All documents of a YAML stream, parsed with GuardedLoader; InputError naming the file on any problem."""
    try:
        return list(yaml.load_all(text, Loader=GuardedLoader))
    except _AliasBomb:
        raise InputError(f"malformed {what}: more than {MAX_YAML_ALIASES} YAML aliases (refused as a bomb)",
                         path) from None
    except RecursionError:
        raise InputError(f"malformed {what}: nested too deeply", path) from None
    except yaml.YAMLError as exc:
        first_line = str(exc).strip().splitlines()[0] if str(exc).strip() else exc.__class__.__name__
        raise InputError(f"malformed {what}: {first_line}", path) from None


def parse_yaml(text: str, path, what: str):
    """The single document of a YAML text (None when empty), parsed with GuardedLoader (see parse_yaml_documents)."""
    documents = parse_yaml_documents(text, path, what)
    if len(documents) > 1:
        raise InputError(f"malformed {what}: {len(documents)} YAML documents, expected one", path)
    return documents[0] if documents else None


def load_mapping(path, what: str) -> dict:
    """Load a YAML or JSON file whose top level must be a mapping; `what` names the file's role in errors.

    Files above MAX_TEXT_FILE_BYTES and YAML with more than MAX_YAML_ALIASES aliases are refused before they cost
    memory; `2e-2` is a number.
    """
    path = Path(path)
    text = read_text_limited(path, what)
    if path.suffix.lower() == ".json":
        try:
            data = json.loads(text)
        except (json.JSONDecodeError, RecursionError) as exc:
            cause = str(exc).splitlines()[0] if isinstance(exc, json.JSONDecodeError) else "nested too deeply"
            raise InputError(f"malformed {what}: {cause}", path) from None
    else:
        data = parse_yaml(text, path, what)
    if not isinstance(data, dict):
        raise InputError(f"malformed {what}: the top level must be a mapping", path)
    return data
