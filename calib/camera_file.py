"""camera.yaml: the ROS camera_info keys (readable by camera_calibration_parsers) plus our provenance block.

Reading accepts the other tools' spellings too (see `calib.camera_formats`).

The ROS keys are written exactly as camera_calibration_parsers expects them (image_width, image_height, camera_name,
camera_matrix, distortion_model, distortion_coefficients, rectification_matrix, projection_matrix; each matrix as
rows/cols/data). Our own fields live under the single extra key `calibration`, which ROS ignores.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib.camera_formats import parse_camera_file
from calib.camera_plausibility import check_camera_model
from calib.files import sha256_file

CAMERA_FILE_FORMAT_VERSION = 1


@dataclass(frozen=True)
class CameraModel:
    """A calibrated pinhole camera: K (3x3, px), Brown-Conrady coefficients, image size (px), and its evidence;
    `information` is the calibration views' evidence on every parameter (`calib.intrinsics.information`), when
    the file has it."""

    camera_matrix: np.ndarray
    dist_coeffs: np.ndarray
    image_size_px: tuple[int, int]
    distortion_model: str
    rms_px: float | None = None
    source_sha256: str | None = None
    source_path: str | None = None
    std_devs: dict | None = None
    spelling: str | None = None
    information: dict | None = None


def ros_matrix(values, rows: int, cols: int) -> dict:
    """A matrix in ROS camera_info YAML form."""
    return {"rows": rows, "cols": cols, "data": [float(v) for v in np.asarray(values, dtype=np.float64).ravel()]}


def camera_info_mapping(camera_matrix, dist_coeffs, image_size_px, distortion_model, camera_name="camera") -> dict:
    """The ROS camera_info keys for a monocular camera (identity rectification, P = [K | 0])."""
    K = np.asarray(camera_matrix, dtype=np.float64)
    return {
        "image_width": int(image_size_px[0]),
        "image_height": int(image_size_px[1]),
        "camera_name": camera_name,
        "camera_matrix": ros_matrix(K, 3, 3),
        "distortion_model": distortion_model,
        "distortion_coefficients": ros_matrix(dist_coeffs, 1, len(np.ravel(dist_coeffs))),
        "rectification_matrix": ros_matrix(np.eye(3), 3, 3),
        "projection_matrix": ros_matrix(np.hstack([K, np.zeros((3, 1))]), 3, 4),
    }


def read_camera_file(path) -> CameraModel:
    """Read and check a camera file in any spelling of `calib.camera_formats` (ours, ROS, camera_info echo, OpenCV,
    Kalibr): every command reads camera files here, so every one refuses a model no lens has (see
    `calib.camera_plausibility`). Our `calibration` block (rms_px, std_devs) is optional: without it those fields
    are None."""
    fields = parse_camera_file(path)
    K = fields.camera_matrix
    check_camera_model(K, fields.dist_coeffs, fields.image_size_px, path)
    extra = fields.extra
    rms = extra.get("rms_px")
    std_devs = extra.get("std_devs") if isinstance(extra.get("std_devs"), dict) else None
    return CameraModel(
        K, fields.dist_coeffs, fields.image_size_px, fields.distortion_model,
        float(rms) if isinstance(rms, (int, float)) and not isinstance(rms, bool) else None, sha256_file(path),
        str(path), std_devs, fields.spelling, _information(extra.get("information"), len(fields.dist_coeffs)),
    )


def _information(block, coefficient_count) -> dict | None:
    """The `information` block as arrays when it is well formed for this model, else None (then unused)."""
    if not isinstance(block, dict):
        return None
    count = 4 + coefficient_count
    try:
        normal = np.asarray(block.get("normal_matrix"), dtype=np.float64)
        gradient = np.asarray(block.get("gradient"), dtype=np.float64)
    except (TypeError, ValueError):
        return None
    if normal.shape != (count, count) or gradient.shape != (count,) or not np.all(np.isfinite(normal)):
        return None
    return {"normal_matrix": normal, "gradient": gradient}
