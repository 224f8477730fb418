"""Pinhole intrinsics of a depth frame (pixels), read from a camera.yaml or ClearGrasp's camera_intrinsics.yaml.

Pixel convention is OpenCV's: (0, 0) is the centre of the top-left pixel, rows grow downward.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from calib.camera_file import read_camera_file
from calib.camera_plausibility import check_camera_model
from calib.errors import InputError
from calib.files import load_mapping


@dataclass(frozen=True)
class Intrinsics:
    """Focal lengths and principal point (px) of an undistorted pinhole image of width_px x height_px."""

    fx: float
    fy: float
    cx: float
    cy: float
    width_px: int
    height_px: int

    def scaled(self, width_px: int, height_px: int) -> "Intrinsics":
        """The same camera for the image resized to width_px x height_px (pixel centres kept aligned)."""
        sx, sy = width_px / self.width_px, height_px / self.height_px
        return Intrinsics(self.fx * sx, self.fy * sy, (self.cx + 0.5) * sx - 0.5, (self.cy + 0.5) * sy - 0.5,
                          int(width_px), int(height_px))

    def matrix(self) -> np.ndarray:
        """The 3 x 3 camera matrix K (px)."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def check_image(self, shape, path=None) -> None:
        """Raise InputError when an image of `shape` (rows, cols, ...) does not match these intrinsics."""
        rows, cols = int(shape[0]), int(shape[1])
        if (cols, rows) != (self.width_px, self.height_px):
            raise InputError(f"wrong intrinsics: they are for {self.width_px}x{self.height_px} px but the image is "
                             f"{cols}x{rows} px", path)


def _checked(fx, fy, cx, cy, width, height, path) -> Intrinsics:
    """Intrinsics from raw values (px), or an InputError naming what is wrong with them (the camera model checked
    as every camera file is, see calib.camera_plausibility)."""
    values = (fx, fy, cx, cy)
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in values):
        raise InputError("wrong intrinsics: fx, fy, cx, cy must be finite numbers", path)
    if not all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in (width, height)):
        raise InputError("wrong intrinsics: the image width and height must be positive integers", path)
    intrinsics = Intrinsics(float(fx), float(fy), float(cx), float(cy), width, height)
    check_camera_model(intrinsics.matrix(), None, (width, height), path)
    return intrinsics


def read_intrinsics(path) -> Intrinsics:
    """Read intrinsics from a ROS/calib camera.yaml (camera_matrix, image_width...) or a ClearGrasp
    camera_intrinsics.yaml (fx, fy, cx, cy, xres, yres). Lens distortion, if any, is ignored: depth frames are
    rectified."""
    path = Path(path)
    data = load_mapping(path, "intrinsics file")
    if "camera_matrix" in data:
        model = read_camera_file(path)
        K = model.camera_matrix
        width, height = model.image_size_px
        return Intrinsics(float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]), width, height)
    if all(key in data for key in ("fx", "fy", "cx", "cy", "xres", "yres")):
        return _checked(data["fx"], data["fy"], data["cx"], data["cy"], data["xres"], data["yres"], path)
    raise InputError("wrong intrinsics: expected a camera.yaml (camera_matrix, image_width, image_height) or a "
                     "ClearGrasp camera_intrinsics.yaml (fx, fy, cx, cy, xres, yres)", path)


def cleargrasp_intrinsics_text(intrinsics: Intrinsics, camera_name: str) -> str:
    """The camera_intrinsics.yaml text of ClearGrasp's data sets for these intrinsics."""
    return (f"camera_name: '{camera_name}'\nxres: {intrinsics.width_px}\nyres: {intrinsics.height_px}\n"
            f"fx: {intrinsics.fx:.6f}\nfy: {intrinsics.fy:.6f}\ncx: {intrinsics.cx:.6f}\ncy: {intrinsics.cy:.6f}\n")
