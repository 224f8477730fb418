"""Back-projection and surface normals of a depth image.

Normals use ClearGrasp's camera frame (x right, y up, z toward the camera); a point is P = depth * ray with the
ray of pixel (u, v) = ((u - cx)/fx, (cy - v)/fy, -1). Depth in metres, pixel coordinates OpenCV-style.
"""

from __future__ import annotations

import cv2
import numpy as np

from grasp.depth.camera import Intrinsics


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
    return np.divide(vectors, length, out=np.zeros_like(vectors), where=length > 1e-9)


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
    # The back-projected points' coordinates as separate images, differenced at the interior pixels only (the
    # border has no central difference and no normal): three times np.cross's speed on H x W x 3, same sums.
    x = depth * ((np.arange(intrinsics.width_px) - intrinsics.cx) / intrinsics.fx)[None, :]
    y = depth * ((intrinsics.cy - np.arange(intrinsics.height_px)) / intrinsics.fy)[:, None]
    along_row = [c[1:-1, 2:] - c[1:-1, :-2] for c in (x, y, -depth)]
    down_column = [c[2:, 1:-1] - c[:-2, 1:-1] for c in (x, y, -depth)]
    normals = np.zeros((*depth.shape, 3))
    inner = normals[1:-1, 1:-1]  # down_column x along_row, made unit length in place
    inner[..., 0] = down_column[1] * along_row[2] - down_column[2] * along_row[1]
    inner[..., 1] = down_column[2] * along_row[0] - down_column[0] * along_row[2]
    inner[..., 2] = down_column[0] * along_row[1] - down_column[1] * along_row[0]
    length = np.sqrt(np.einsum("...i,...i->...", inner, inner))
    degenerate = length <= 1e-9
    np.divide(inner, length[..., None], out=inner, where=~degenerate[..., None])
    inner[degenerate] = 0.0
    known = depth > 0
    known[:, 1:-1] &= known[:, 2:] & known[:, :-2]
    known[1:-1, :] &= known[2:, :] & known[:-2, :]
    known[[0, -1], :] = False
    known[:, [0, -1]] = False
    normals[~known] = 0.0
    flip = normals[..., 2] < 0
    normals[flip] *= -1.0
    return normals
