"""Checks of an RGB-D input before completion: matching sizes, metres (not millimetres), some valid depth."""

from __future__ import annotations

import numpy as np

from calib.errors import InputError

# A RealSense D435 indoors measures 0.2 to about 10 m; a median valid depth above this many "metres" means the
# values are millimetres (a median of 20 mm would be far inside the sensor's minimum range).
MILLIMETRE_MEDIAN_THRESHOLD = 20.0
MIN_VALID_FRACTION = 0.01


def check_depth_metres(depth: np.ndarray, path=None) -> None:
    """Reject depth with no usable pixels (all zero, NaN or negative), or whose values are millimetres."""
    finite = np.isfinite(depth)
    valid = finite & (depth > 0)
    if not valid.any():
        state = "NaN" if not finite.any() else "zero or negative"
        raise InputError(f"depth holds no valid pixels (all {state})", path)
    if valid.mean() < MIN_VALID_FRACTION:
        raise InputError(f"depth holds only {100 * valid.mean():.2f} % valid pixels; nothing to complete from", path)
    median = float(np.median(depth[valid]))
    if median > MILLIMETRE_MEDIAN_THRESHOLD:
        raise InputError(f"depth looks like millimetres (median {median:.1f}); metres are expected (divide by "
                         f"1000)", path)
    if (finite & (depth < 0)).any():
        raise InputError("depth holds negative values", path)


def check_same_size(rgb: np.ndarray, depth: np.ndarray, rgb_path=None, depth_path=None) -> None:
    """Reject an RGB image and a depth image of different sizes (they must be registered pixel to pixel)."""
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise InputError(f"RGB image must be H x W x 3, got shape {rgb.shape}", rgb_path)
    if rgb.shape[:2] != depth.shape[:2]:
        raise InputError(f"RGB is {rgb.shape[1]}x{rgb.shape[0]} px but depth {depth_path or ''} is "
                         f"{depth.shape[1]}x{depth.shape[0]} px; they must be registered at the same size", rgb_path)
