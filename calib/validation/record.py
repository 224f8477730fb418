"""Verification records: one atomically written file per check, and an append-only log of every check.

A record holds the sha256 of each calibration file, the thresholds, the results, the time, the host and the
verdict, and `record_sha256`, the sha256 of its own canonical JSON content without that field. An edited record no
longer matches its digest and the gate refuses it. (The digest catches edits and corruption; it is not a signature.)
"""

from __future__ import annotations

import hashlib
import json
import os
import socket
from pathlib import Path

import numpy as np

from calib import __version__
from calib.files import atomic_write_text, dump_yaml, utc_now_iso

RECORD_FORMAT_VERSION = 1
DEFAULT_RECORD_NAME = "verification.yaml"
LOG_NAME = "verification_log.jsonl"


def default_record_path(handeye_path) -> Path:
    """verification.yaml beside the hand-eye file."""
    return Path(handeye_path).with_name(DEFAULT_RECORD_NAME)


def log_path_for(record_path) -> Path:
    """The append-only log beside a verification record: verification_log.jsonl in its folder."""
    return Path(record_path).with_name(LOG_NAME)


def record_digest(record: dict) -> str:
    """sha256 of a record's canonical JSON, the `record_sha256` field left out."""
    content = {k: v for k, v in record.items() if k != "record_sha256"}
    return hashlib.sha256(json.dumps(content, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def _plain(value):
    """Numpy scalars and arrays to plain Python, recursively (for YAML and JSON)."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    return value


def build_record(kind, result, thresholds, camera, handeye, inputs, training_views=()) -> dict:
    """The verification record of one check (`kind` is 'validate' or 'drift'); `training_views` names the checked
    views the calibration was solved from (allowed with --allow-training-views)."""
    record = {
        "format_version": RECORD_FORMAT_VERSION,
        "kind": kind,
        "created_at": utc_now_iso(),
        "host": socket.gethostname(),
        "software_version": __version__,
        "verdict": "pass" if result.passed else "fail",
        "diagnosis": result.diagnosis,
        "failures": list(result.failures),
        "files": {
            "intrinsics": {"path": str(Path(camera.source_path).resolve()), "sha256": camera.source_sha256},
            "handeye": {"path": str(Path(handeye.path).resolve()), "sha256": handeye.sha256},
        },
        "inputs_sha256": inputs,
        "training_views": list(training_views),
        "thresholds": thresholds.as_record(),
        "results": {
            "views": len(result.views),
            "rms_px": result.rms_px,
            "max_px": result.max_px,
            "rms_mm": result.rms_m * 1000,
            "max_mm": result.max_m * 1000,
            "excess_rms_mm": result.excess_rms_m * 1000,
            "worst_view_excess_mm": result.worst_excess_m * 1000,
            "per_view": [{"image": v.name, "rms_px": v.rms_px, "max_px": v.max_px, "rms_mm": v.rms_m * 1000,
                          "max_mm": v.max_m * 1000, "excess_mm": v.excess_m * 1000} for v in result.views],
            "camera_on_flange": result.camera_change.as_record(),
            "board_on_table": result.board_change.as_record(),
            "focal_change_percent": None if result.focal_change_relative is None
            else result.focal_change_relative * 100,
            "focal_change_se_percent": None if result.focal_change_se is None else result.focal_change_se * 100,
        },
    }
    record = _plain(record)
    record["record_sha256"] = record_digest(record)
    return record


def write_record(record: dict, record_path) -> Path:
    """Write the record atomically and append it to the log beside it (the log is only ever appended to)."""
    record_path = Path(record_path)
    atomic_write_text(record_path, dump_yaml(record))
    log_path = log_path_for(record_path)
    with open(log_path, "a", encoding="utf-8") as log:
        log.write(json.dumps(record, sort_keys=True) + "\n")
        log.flush()
        os.fsync(log.fileno())
    return log_path
