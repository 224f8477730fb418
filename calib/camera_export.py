"""Our camera file in the spellings other tools read (`calib export`).

- `opencv`: OpenCV FileStorage YAML (`%YAML:1.0`, `!!opencv-matrix`), written by cv2.FileStorage itself, with
  the keys of OpenCV's calibration sample: image_width, image_height, camera_matrix, distortion_coefficients
  (and avg_reprojection_error when known). `cv2.FileStorage(path, READ)` opens it.
- `kalibr`: a Kalibr camchain YAML (cam0: pinhole, intrinsics [fu, fv, pu, pv], radtan [k1, k2, p1, p2],
  resolution [w, h]). radtan has no k3: for a model with k3 != 0 (or a rational one), k1 k2 p1 p2 are refitted
  over the whole image (radtan_fit) and the largest pixel shift left is measured. Above KALIBR_MAX_SHIFT_PX the
  export is refused unless forced; the shift is stated in a comment at the top of the file.
- `ros`: a plain sensor_msgs/CameraInfo message (ROS 2 field names: height, width, distortion_model, d, k, r, p)
  as `ros2 topic pub` takes it; P = [K | 0], R = identity.
All in pixels; distortion in OpenCV order.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib.camera_file import CameraModel
from calib.errors import InputError
from calib.files import dump_yaml

FORMATS = ("opencv", "kalibr", "ros")
KALIBR_MAX_SHIFT_PX = 0.1  # a radtan refit that moves pixels more than this (a good calibration's RMS) is refused
_GRID = (41, 31)  # image points the radtan refit is made and measured on, corners and borders included


def opencv_storage_text(camera: CameraModel) -> str:
    """The camera as OpenCV FileStorage YAML text (written by cv2.FileStorage)."""
    import cv2

    storage = cv2.FileStorage("camera.yaml", cv2.FILE_STORAGE_WRITE | cv2.FILE_STORAGE_MEMORY)
    storage.write("image_width", int(camera.image_size_px[0]))
    storage.write("image_height", int(camera.image_size_px[1]))
    storage.write("camera_matrix", np.asarray(camera.camera_matrix, dtype=np.float64))
    storage.write("distortion_coefficients", np.asarray(camera.dist_coeffs, dtype=np.float64).reshape(1, -1))
    if camera.rms_px is not None:
        storage.write("avg_reprojection_error", float(camera.rms_px))
    return storage.releaseAndGetString()


@dataclass(frozen=True)
class RadtanFit:
    """k1 k2 p1 p2 standing in for a camera's distortion, and the largest pixel shift (px) they leave over the
    image, at pixel where_px (u, v)."""

    coeffs: np.ndarray
    max_shift_px: float
    where_px: tuple[float, float]


def radtan_fit(camera: CameraModel) -> RadtanFit:
    """The radtan (k1 k2 p1 p2) coefficients closest to the camera's distortion: the terms beyond p2 (k3, a
    rational model's k4..k6) dropped and k1 k2 p1 p2 refitted by least squares so that the rays of a grid of pixels
    over the whole image land where they did. The shift is measured on the same grid, corners included."""
    import cv2
    from scipy.optimize import least_squares

    dist = np.asarray(camera.dist_coeffs, dtype=np.float64)
    if not np.any(dist[4:]):
        return RadtanFit(dist[:4].copy(), 0.0, (0.0, 0.0))
    K = np.asarray(camera.camera_matrix, dtype=np.float64)
    width, height = camera.image_size_px
    u, v = np.meshgrid(np.linspace(0, width - 1, _GRID[0]), np.linspace(0, height - 1, _GRID[1]))
    pixels = np.column_stack([u.ravel(), v.ravel()])
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)
    rays = cv2.undistortPoints(pixels.reshape(-1, 1, 2), K, dist, criteria=criteria).reshape(-1, 2)
    rays = np.column_stack([rays, np.ones(len(rays))])

    def shifts(coeffs):
        projected, _ = cv2.projectPoints(rays, np.zeros(3), np.zeros(3), K, np.append(coeffs, 0.0))
        return (projected.reshape(-1, 2) - pixels).ravel()

    coeffs = least_squares(shifts, dist[:4], x_scale="jac").x
    lengths = np.linalg.norm(shifts(coeffs).reshape(-1, 2), axis=1)
    worst = int(np.argmax(lengths))
    return RadtanFit(coeffs, float(lengths[worst]), (float(pixels[worst, 0]), float(pixels[worst, 1])))


def kalibr_mapping(camera: CameraModel, fit: RadtanFit, topic: str = "/camera/color/image_raw") -> dict:
    """The camera as a one-camera Kalibr camchain with the radtan coefficients of `fit` (see radtan_fit)."""
    K = camera.camera_matrix
    return {"cam0": {
        "camera_model": "pinhole",
        "intrinsics": [float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2])],
        "distortion_model": "radtan",
        "distortion_coeffs": [float(v) for v in fit.coeffs],
        "resolution": [int(camera.image_size_px[0]), int(camera.image_size_px[1])],
        "rostopic": topic,
    }}


def kalibr_text(camera: CameraModel, force: bool = False) -> tuple[str, str | None]:
    """The Kalibr camchain YAML text and, when terms radtan lacks were dropped, a note stating the pixel shift
    (also the file's first line, as a comment). InputError above KALIBR_MAX_SHIFT_PX unless `force`."""
    fit = radtan_fit(camera)
    dropped = np.asarray(camera.dist_coeffs, dtype=np.float64)[4:]
    if not np.any(dropped):
        return dump_yaml(kalibr_mapping(camera, fit)), None
    shift = (f"dropping k3.. = {np.round(dropped, 6).tolist()} and refitting k1 k2 p1 p2 moves pixels by up to "
             f"{fit.max_shift_px:.3f} px (at {fit.where_px[0]:.0f}, {fit.where_px[1]:.0f} px)")
    if fit.max_shift_px > KALIBR_MAX_SHIFT_PX and not force:
        raise InputError(f"Kalibr's radtan model has k1 k2 p1 p2 only: {shift}, above {KALIBR_MAX_SHIFT_PX} px; "
                         f"give --force to export anyway, or calibrate with --fix-k3", camera.source_path)
    return f"# radtan: {shift}\n" + dump_yaml(kalibr_mapping(camera, fit)), shift


def camera_info_message(camera: CameraModel, frame_id: str = "camera_color_optical_frame") -> dict:
    """The camera as a sensor_msgs/CameraInfo message mapping (ROS 2 field names)."""
    K = np.asarray(camera.camera_matrix, dtype=np.float64)
    P = np.hstack([K, np.zeros((3, 1))])
    return {
        "header": {"frame_id": frame_id},
        "height": int(camera.image_size_px[1]),
        "width": int(camera.image_size_px[0]),
        "distortion_model": camera.distortion_model,
        "d": [float(v) for v in camera.dist_coeffs],
        "k": [float(v) for v in K.ravel()],
        "r": [float(v) for v in np.eye(3).ravel()],
        "p": [float(v) for v in P.ravel()],
        "binning_x": 0,
        "binning_y": 0,
    }


def export_text(camera: CameraModel, fmt: str, force: bool = False) -> tuple[str, str | None]:
    """The camera file text in format `fmt` (one of FORMATS) and a note on what the conversion changed (None:
    nothing; see kalibr_text, which `force` is passed to)."""
    if fmt == "opencv":
        return opencv_storage_text(camera), None
    if fmt == "kalibr":
        return kalibr_text(camera, force)
    if fmt == "ros":
        return dump_yaml(camera_info_message(camera)), None
    raise InputError(f"unknown export format {fmt!r} (known: {', '.join(FORMATS)})")
