"""`calib intrinsics` as a library call: images or detections in, a checked camera model and its records out."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from calib.files import sha256_file
from calib.intrinsics.data_quality import Finding, assess_data_quality
from calib.intrinsics.detect_views import DetectionRun, detect_board_in_images
from calib.intrinsics.detections_file import load_detections
from calib.intrinsics.image_set import list_images
from calib.intrinsics.zhang import ModelOptions, ZhangResult, calibrate_zhang


@dataclass
class IntrinsicsRun:
    """Everything a calibration run produced: the solve, its weaknesses, and where the data came from."""

    result: ZhangResult
    findings: list[Finding]
    board: object | None
    inputs: dict
    detection: DetectionRun | None = None
    not_found: list[str] = field(default_factory=list)


def calibrate_from_images(images, board, options=ModelOptions(), detector="classic", jobs=None, on_image_done=None):
    """Detect `board` in the images named by `images` (folder or glob) and calibrate; see `calibrate_zhang`."""
    paths = list_images(images)
    detection = detect_board_in_images(paths, board, detector, jobs, on_image_done)
    result = calibrate_zhang(detection.views, detection.image_size_px, options)
    inputs = {"images": {v.name: v.source_sha256 for v in detection.views}}
    return IntrinsicsRun(
        result, assess_data_quality(result), board, inputs, detection, [p.name for p in detection.not_found]
    )


def calibrate_from_detections(path, options=ModelOptions()):
    """Calibrate from a detections file (see `calib.intrinsics.detections_file`)."""
    image_size, views = load_detections(path)
    result = calibrate_zhang(views, image_size, options)
    inputs = {"detections_file": {Path(path).name: sha256_file(path)}}
    return IntrinsicsRun(result, assess_data_quality(result), None, inputs)
