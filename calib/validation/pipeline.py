"""`calib validate` and `calib drift` as library calls: fresh views in, a verdict and its records out."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from calib.camera_file import read_camera_file
from calib.errors import CheckFailed, InputError
from calib.files import check_output_file, sha256_file
from calib.handeye.handeye_file import read_handeye_file
from calib.handeye.inputs import board_views_for_camera, pair_by_name
from calib.handeye.pose_file import read_robot_poses
from calib.validation.check import VerificationResult, verify
from calib.validation.record import build_record, default_record_path, write_record
from calib.validation.thresholds import Thresholds


@dataclass
class VerificationRun:
    """A finished check: its result, the record written, and where the record and the log are."""

    result: VerificationResult
    record: dict
    record_path: Path
    log_path: Path
    not_found: list
    warnings: list = field(default_factory=list)


def training_views(views, handeye) -> list[str]:
    """Names of the views whose image sha256 is one the hand-eye calibration was solved from."""
    training = set(handeye.training_images.values())
    return [v.name for v in views if v.source_sha256 in training]


def run_verification(kind, camera_path, handeye_path, poses_path, images, board=None, record_path=None,
                     thresholds=Thresholds(), detector="classic", allow_training_views=False) -> VerificationRun:
    """Verify the calibration files against fresh views (`kind`: 'validate' or 'drift') and record the verdict.

    Views the calibration was solved from (same image sha256 as recorded in handeye.yaml) cannot show its error:
    they raise CheckFailed before anything is written, or with `allow_training_views` are checked with a warning.
    """
    record_path = check_output_file(record_path or default_record_path(handeye_path), "--out")
    camera = read_camera_file(camera_path)
    handeye = read_handeye_file(handeye_path)
    chain_camera = handeye.camera_file(camera_path)
    if chain_camera != Path(camera_path):  # the model refined with the chain
        camera_path, camera = chain_camera, read_camera_file(chain_camera)
    if not handeye.solved_with(camera.source_sha256):
        raise InputError("this hand-eye file was solved with another intrinsics file (sha256 differs)", handeye_path)
    board = board or handeye.board
    robot = read_robot_poses(poses_path)
    paths, views, not_found = board_views_for_camera(images, board, camera, detector, camera_path)
    pair_by_name(robot, [p.name for p in paths], poses_path, "images")
    seen = training_views(views, handeye)
    warnings = []
    if seen:
        what = (f"{len(seen)} of {len(views)} views ({', '.join(seen[:4])}{', ...' if len(seen) > 4 else ''}) are "
                f"images the calibration {handeye_path} was solved from (same sha256)")
        if not allow_training_views:
            raise CheckFailed(f"{what}: they cannot show its error; check fresh views (or --allow-training-views); "
                              "nothing written")
        warnings.append(f"{what}: a pass on them does not show the calibration is right (--allow-training-views)")
    result = verify(views, robot, camera, handeye, thresholds)
    inputs = {"poses": sha256_file(poses_path), "images": {v.name: v.source_sha256 for v in views}}
    record = build_record(kind, result, thresholds, camera, handeye, inputs, seen)
    log_path = write_record(record, record_path)
    return VerificationRun(result, record, record_path, log_path, not_found, warnings)
