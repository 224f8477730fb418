"""The grasp gate: no grasp runs on a calibration that was not just verified against fresh evidence.

`require_verified(camera_path, handeye_path)` returns the verified chain, or raises `GateRefused` with the exact
reason: no record, a malformed record, an edited record, a failed record, a record for other files, or a record
older than the shift (12 h by default).
"""

from __future__ import annotations

import datetime as _dt
from dataclasses import dataclass
from pathlib import Path

from calib.camera_file import read_camera_file
from calib.errors import CheckFailed, InputError
from calib.files import parse_yaml, read_text_limited, sha256_file
from calib.handeye.handeye_file import read_handeye_file
from calib.validation.record import default_record_path, record_digest

DEFAULT_SHIFT_S = 12 * 3600.0


class GateRefused(CheckFailed):
    """The gate refused the calibration; `code` is one of no_record, malformed, edited, failed, other_files,
    expired."""

    def __init__(self, code: str, message: str):
        self.code = code
        super().__init__(message)


@dataclass(frozen=True)
class VerifiedChain:
    """A calibration that passed its verification: the camera, the hand-eye chain, the record and its expiry."""

    camera: object
    handeye: object
    record: dict
    verified_at: _dt.datetime
    expires_at: _dt.datetime


def parse_time(text) -> _dt.datetime:
    """An ISO 8601 UTC time as written by `utc_now_iso`."""
    return _dt.datetime.fromisoformat(str(text).replace("Z", "+00:00"))


def read_record(record_path) -> dict:
    """Load a verification record and check its integrity; raises GateRefused (no_record, malformed, edited)."""
    record_path = Path(record_path)
    if not record_path.is_file():
        raise GateRefused("no_record", f"{record_path}: no verification record; run calib validate or calib drift")
    try:
        record = parse_yaml(read_text_limited(record_path, "verification record"), record_path, "verification record")
    except InputError as error:
        raise GateRefused("malformed", str(error)) from None
    required = ("verdict", "created_at", "files", "record_sha256")
    if not isinstance(record, dict) or any(k not in record for k in required):
        raise GateRefused("malformed", f"{record_path}: malformed verification record (missing fields)")
    if record_digest(record) != record["record_sha256"]:
        raise GateRefused("edited", f"{record_path}: verification record was edited (its digest does not match)")
    try:
        parse_time(record["created_at"])
        record["files"]["intrinsics"]["sha256"], record["files"]["handeye"]["sha256"]
    except (ValueError, TypeError, KeyError):
        raise GateRefused("malformed", f"{record_path}: malformed verification record (time or files)") from None
    return record


def require_verified(camera_path, handeye_path, record_path=None, max_age_s=DEFAULT_SHIFT_S, now=None):
    """Return a `VerifiedChain` for these calibration files, or raise GateRefused with the reason. The camera
    file is the one that belongs with the hand-eye file (its refined model, when the hand-eye solve refined
    camera_path's intrinsics)."""
    record_path = Path(record_path) if record_path else default_record_path(handeye_path)
    record = read_record(record_path)
    handeye = None
    if Path(handeye_path).is_file() and Path(camera_path).is_file():  # the chain's own camera file
        handeye = read_handeye_file(handeye_path)
        camera_path = handeye.camera_file(camera_path)
    if record["verdict"] != "pass":
        raise GateRefused("failed", f"{record_path}: the last verification failed: {record.get('diagnosis', '')}")
    for role, path in (("intrinsics", camera_path), ("handeye", handeye_path)):
        if not Path(path).is_file():
            raise GateRefused("other_files", f"{path}: calibration file not found")
        if sha256_file(path) != record["files"][role]["sha256"]:
            raise GateRefused("other_files", f"{record_path}: the record is for another {role} file than {path} "
                                             "(hashes differ); verify the current files")
    verified_at = parse_time(record["created_at"])
    expires_at = verified_at + _dt.timedelta(seconds=max_age_s)
    now = now or _dt.datetime.now(_dt.timezone.utc)
    if now > expires_at:
        age_h = (now - verified_at).total_seconds() / 3600
        raise GateRefused("expired", f"{record_path}: the verification is {age_h:.1f} h old, older than the shift "
                                     f"({max_age_s / 3600:g} h); run calib drift")
    return VerifiedChain(read_camera_file(camera_path), handeye, record, verified_at, expires_at)
