"""What a pinhole camera model must look like before any command uses it: one check for every camera file.

A file can hold numbers no lens has (fx = 1e12 px, k1 = 1e6, a principal point outside the image); the solvers
would use them and report nonsense (a hand-eye result of kilometres) with exit 0. `check_camera_model` refuses them
with the file and the field named. The bounds, in pixels of the image the model is for:

- image size: what `calib.image_limits` accepts for images (at least 32 px per side, at most 25 megapixels);
- fx, fy: FOCAL_PER_DIAGONAL (0.1..20) times the image diagonal, i.e. a diagonal field of view between about
  3 and 160 degrees; fy / fx within ASPECT (0.5..2);
- the principal point (cx, cy) inside the image;
- |skew| (K[0][1]) at most MAX_SKEW_PER_FX (0.01) of fx (OpenCV and ROS estimate none);
- tangential p1, p2 within +-MAX_TANGENTIAL (0.1);
- radial distortion (k1, k2, k3 and the rational k4, k5, k6): the distorted radius must grow monotonically with
  the undistorted one (and the rational denominator stay positive) out to the image's farthest edge (along the row
  or the column through the principal point), and undoing it must move that point to EDGE_RATIO
  (0.5..3) times its radius: a model that folds back inside the image or maps it to a pinhole of another size is
  not a lens. Folding only in the extreme corners is left alone: a fit from views that never reached the corners
  often does that (OpenCV's left01-05 samples with plumb_bob), and the model is fine everywhere the board was.
"""

from __future__ import annotations

import numpy as np

from calib.errors import InputError
from calib.image_limits import check_image_size

FOCAL_PER_DIAGONAL = (0.1, 20.0)
ASPECT = (0.5, 2.0)
MAX_SKEW_PER_FX = 0.01
MAX_TANGENTIAL = 0.1
EDGE_RATIO = (0.5, 3.0)
_RADIUS_SAMPLES = 4000


def _radial(dist: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(distorted radius, rational denominator) of undistorted normalised radii r under OpenCV's radial model."""
    k1, k2, k3 = dist[0], dist[1], dist[4]
    k4, k5, k6 = dist[5:8] if dist.size >= 8 else (0.0, 0.0, 0.0)
    r2 = r * r
    denominator = 1 + r2 * (k4 + r2 * (k5 + r2 * k6))
    return r * (1 + r2 * (k1 + r2 * (k2 + r2 * k3))) / denominator, denominator


def _radial_problem(dist: np.ndarray, edge_radius: float) -> str | None:
    """Why the radial distortion is no lens over an image whose farthest edge lies at normalised distorted radius
    `edge_radius`, or None."""
    r = np.linspace(0.0, EDGE_RATIO[1] * edge_radius, _RADIUS_SAMPLES)
    distorted, denominator = _radial(dist, r)
    reached = np.flatnonzero(distorted >= edge_radius)
    end = int(reached[0]) if reached.size else r.size - 1
    increasing = np.all(np.diff(distorted[: end + 1]) > 0) and np.all(denominator[: end + 1] > 0)
    if not increasing:
        return "fold back inside the image (the distorted radius stops growing before the image edge)"
    if not reached.size:
        return f"stretch the image edge beyond {EDGE_RATIO[1]:g} times its radius when undone"
    ratio = r[end] / edge_radius
    if ratio < EDGE_RATIO[0]:
        return f"shrink the image edge to {ratio:.2g} of its radius when undone (at least {EDGE_RATIO[0]:g})"
    return None


def implausibility(camera_matrix, dist_coeffs, image_size_px) -> str | None:
    """Why K (3x3, px), the distortion coefficients (OpenCV order: k1, k2, p1, p2, k3[, k4, k5, k6]; None for none)
    and the image size (width, height in px) are no camera, naming the field (see the module docstring for the
    bounds), or None for a plausible one."""
    K = np.asarray(camera_matrix, dtype=np.float64)
    dist = np.zeros(5) if dist_coeffs is None else np.asarray(dist_coeffs, dtype=np.float64).ravel()
    width, height = (int(v) for v in image_size_px)
    try:
        check_image_size(width, height, None, "the camera's image size")
    except InputError as error:
        return error.cause
    if not np.allclose(K[2], [0, 0, 1]) or K[1, 0] != 0:
        return "camera_matrix is not a pinhole matrix (rows [fx skew cx] [0 fy cy] [0 0 1])"
    fx, fy, cx, cy, skew = K[0, 0], K[1, 1], K[0, 2], K[1, 2], K[0, 1]
    if fx <= 0 or fy <= 0:
        return f"focal lengths must be positive (fx {fx:g}, fy {fy:g} px)"
    diagonal = float(np.hypot(width, height))
    low, high = (f * diagonal for f in FOCAL_PER_DIAGONAL)
    for name, value in (("fx", fx), ("fy", fy)):
        if not low <= value <= high:
            return (f"{name} {value:g} px is outside {FOCAL_PER_DIAGONAL[0]:g}..{FOCAL_PER_DIAGONAL[1]:g} x the image "
                    f"diagonal ({low:.0f}..{high:.0f} px for {width}x{height})")
    if not ASPECT[0] <= fy / fx <= ASPECT[1]:
        return f"fy / fx = {fy / fx:.3g} is outside {ASPECT[0]:g}..{ASPECT[1]:g}"
    if not (0 <= cx < width and 0 <= cy < height):
        return f"principal point cx {cx:g}, cy {cy:g} px lies outside the {width}x{height} image"
    if abs(skew) > MAX_SKEW_PER_FX * fx:
        return (f"skew (camera_matrix[0][1]) {skew:g} px is above {MAX_SKEW_PER_FX:g} x fx "
                f"({MAX_SKEW_PER_FX * fx:.3g} px)")
    for name, value in (("p1", dist[2]), ("p2", dist[3])):
        if abs(value) > MAX_TANGENTIAL:
            return f"tangential distortion {name} {value:g} is outside +-{MAX_TANGENTIAL:g}"
    edge_radius = max(max(cx, width - 1 - cx) / fx, max(cy, height - 1 - cy) / fy)
    problem = _radial_problem(dist, edge_radius)
    if problem:
        names = ("k1", "k2", "k3") if dist.size < 8 else ("k1", "k2", "k3", "k4", "k5", "k6")
        values = dict(zip(("k1", "k2", "k3", "k4", "k5", "k6"), [dist[0], dist[1], *dist[4:8]]))
        shown = ", ".join(f"{name} {values[name]:g}" for name in names)
        return f"the radial distortion coefficients ({shown}) {problem}"
    return None


def check_camera_model(camera_matrix, dist_coeffs, image_size_px, path) -> None:
    """InputError naming the file (`path`) and the field when the model is no camera (see implausibility)."""
    cause = implausibility(camera_matrix, dist_coeffs, image_size_px)
    if cause:
        raise InputError(f"implausible camera model: {cause}", path)
