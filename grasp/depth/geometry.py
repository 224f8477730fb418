"""Back-projection and surface normals of a depth image.

Normals use ClearGrasp's camera frame (x right, y up, z toward the camera); a point is P = depth * ray with the
ray of pixel (u, v) = ((u - cx)/fx, (cy - v)/fy, -1). Depth in metres, pixel coordinates OpenCV-style.
"""

from __future__ import annotations

import cv2
import numpy as np

from grasp.depth.camera import Intrinsics

MIN_LENGTH = 1e-9  # a vector no longer than this has no direction: its unit vector is zero


def pixel_rays(intrinsics: Intrinsics) -> np.ndarray:
    """H x W x 3 rays (x right, y up, z toward camera) with P = depth * ray; dimensionless."""
    cols = (np.arange(intrinsics.width_px) - intrinsics.cx) / intrinsics.fx
    rows = (intrinsics.cy - np.arange(intrinsics.height_px)) / intrinsics.fy
    rays = np.empty((intrinsics.height_px, intrinsics.width_px, 3))
    rays[..., 0] = cols[None, :]
    rays[..., 1] = rows[:, None]
    rays[..., 2] = -1.0
    return rays


def normalised(vectors: np.ndarray) -> np.ndarray:
    """Unit vectors along the last axis; zero (unknown) where the input is zero, NaN or infinite."""
    vectors = np.array(vectors, dtype=np.float64)
    unknown = ~np.isfinite(vectors)
    if unknown.any():
        vectors[unknown] = 0.0
    length = np.sqrt(np.einsum("...i,...i->...", vectors, vectors))[..., None]  # 2.5x np.linalg.norm's speed
    return np.divide(vectors, length, out=np.zeros_like(vectors), where=length > MIN_LENGTH)


def normals_from_depth(depth_m: np.ndarray, intrinsics: Intrinsics, smooth_px: float = 1.5) -> np.ndarray:
    """Unit normals (H x W x 3, toward the camera) from central differences of the back-projected depth.

    The depth is Gaussian-smoothed (sigma smooth_px) first; pixels with a missing neighbour get a zero normal.
    """
    depth = np.nan_to_num(np.asarray(depth_m, dtype=np.float64), nan=0.0)
    if smooth_px > 0:
        valid = (depth > 0).astype(np.float64)
        blur = lambda image: cv2.GaussianBlur(image, (0, 0), smooth_px)  # noqa: E731
        weight = blur(valid)
        depth = np.where(depth > 0, np.divide(blur(depth), weight, out=np.zeros_like(depth), where=weight > 0), 0)
    known = depth > 0  # the pixel and its four neighbours have depth
    known[:, 1:-1] &= known[:, 2:] & known[:, :-2]
    known[1:-1, :] &= known[2:, :] & known[:-2, :]
    # The back-projected points' coordinates as separate images, differenced at the interior pixels only (the
    # border has no central difference and no normal): 1.5x the speed of np.cross on H x W x 3 and a normalisation,
    # the same numbers to an ulp.
    x = depth * ((np.arange(intrinsics.width_px) - intrinsics.cx) / intrinsics.fx)[None, :]
    y = depth * ((intrinsics.cy - np.arange(intrinsics.height_px)) / intrinsics.fy)[:, None]
    du = [c[1:-1, 2:] - c[1:-1, :-2] for c in (x, y, -depth)]  # along a row
    dv = [c[2:, 1:-1] - c[:-2, 1:-1] for c in (x, y, -depth)]  # down a column
    cross = (dv[1] * du[2] - dv[2] * du[1], dv[2] * du[0] - dv[0] * du[2], dv[0] * du[1] - dv[1] * du[0])
    length = np.sqrt(cross[0] * cross[0] + cross[1] * cross[1] + cross[2] * cross[2])
    length[length <= MIN_LENGTH] = np.inf  # no normal: divides to zero
    unit = [component / length for component in cross]
    facing_away = unit[2] < 0
    normals = np.zeros((*depth.shape, 3))
    for axis, component in enumerate(unit):
        np.negative(component, out=component, where=facing_away)
        normals[1:-1, 1:-1, axis] = np.where(known[1:-1, 1:-1], component, 0.0)
    return normals
