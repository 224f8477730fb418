"""`calib intrinsics` as a library call: images or detections in, a checked camera model and its records out."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from calib.files import sha256_file
from calib.intrinsics.data_quality import Finding, assess_data_quality
from calib.intrinsics.detect_views import DetectionRun, detect_board_in_images
from calib.intrinsics.detections_file import load_detections
from calib.intrinsics.image_set import list_images
from calib.intrinsics.model_choice import ModelChoice, choice_trigger, choose_model
from calib.intrinsics.uncertainty import ImageMap, cross_validation, projection_uncertainty
from calib.intrinsics.verdict import Verdict, fit_verdict
from calib.intrinsics.zhang import ModelOptions, ZhangResult, calibrate_zhang, solve_model, would_reject_a_view


@dataclass
class IntrinsicsRun:
    """Everything a calibration run produced: the solve, its verdict, weaknesses and uncertainty, and where the data
    came from. `model_choice` is set when the model was chosen automatically; `cross_validation` is None when the
    views are too few to split in two."""

    result: ZhangResult
    findings: list[Finding]
    board: object | None
    inputs: dict
    detection: DetectionRun | None = None
    not_found: list[str] = field(default_factory=list)
    verdict: Verdict | None = None
    model_choice: ModelChoice | None = None
    uncertainty: ImageMap | None = None
    working_distance_m: float | None = None
    cross_validation: ImageMap | None = None


def solve_and_assess(views, image_size_px, options=None, working_distance_m=None) -> dict:
    """Calibrate, choosing the model automatically when `options` is None and the data are weak (see
    `calib.intrinsics.model_choice`), then judge the fit and map its projection uncertainty and cross-validation.

    Returns the keyword arguments of `IntrinsicsRun` that describe the solve.
    """
    result = calibrate_zhang(views, image_size_px, options or ModelOptions())
    choice = None
    if options is None:
        trigger = choice_trigger(result)
        if trigger is not None:
            choice = choose_model(result, trigger)
            if choice.options != result.options:
                reusable = not result.rejected and not would_reject_a_view(choice.solved)
                result = choice.solved if reusable else calibrate_zhang(
                    views, image_size_px, choice.options, initial=(result.camera_matrix, result.dist_coeffs))
    uncertainty, distance = projection_uncertainty(result, working_distance_m)
    halves = cross_validation(result, lambda half: solve_model(half, image_size_px, result.options))
    return {"result": result, "findings": assess_data_quality(result), "verdict": fit_verdict(result),
            "model_choice": choice, "uncertainty": uncertainty, "working_distance_m": distance,
            "cross_validation": halves}


def calibrate_from_images(images, board, options=None, detector="classic", jobs=None, on_image_done=None,
                          working_distance_m=None):
    """Detect `board` in the images named by `images` (folder or glob) and calibrate; see `solve_and_assess`."""
    paths = list_images(images)
    detection = detect_board_in_images(paths, board, detector, jobs, on_image_done)
    solved = solve_and_assess(detection.views, detection.image_size_px, options, working_distance_m)
    inputs = {"images": {v.name: v.source_sha256 for v in detection.views}}
    return IntrinsicsRun(board=board, inputs=inputs, detection=detection,
                         not_found=detection.not_found_names, **solved)


def calibrate_from_detections(path, options=None, working_distance_m=None):
    """Calibrate from a detections file (see `calib.intrinsics.detections_file`)."""
    image_size, views = load_detections(path)
    solved = solve_and_assess(views, image_size, options, working_distance_m)
    inputs = {"detections_file": {Path(path).name: sha256_file(path)}}
    return IntrinsicsRun(board=None, inputs=inputs, **solved)
