"""A second estimate of a tube top's centre from the colour image: the rim (an open tube's glass lip, or a cap's
edge) is a circle of the tube's radius in the top plane, and its image, an ellipse, lies on colour edges that run
along it.

The circle found in depth is slid over the top plane (shifts up to max_shift_m, step_m apart) and tried at radii
within radius_slack_m; each placement is scored by the mean grey-level gradient across its projected outline
(the gradient's component along the outline's normal, sampled bilinearly at RIM_SAMPLES points). The best placement is the colour estimate; its
sharpness (the best score over the median score) says whether the image shows a rim at all.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from grasp.depth.camera import Intrinsics
from grasp.tubes.rack import plane_basis

RIM_SAMPLES = 48


@dataclass(frozen=True)
class RimEstimate:
    """The colour estimate: centre (camera frame, m), radius (m), sharpness (best over median edge score, >= 1)."""

    centre_cam_m: np.ndarray
    radius_m: float
    sharpness: float


def edge_strength(rgb: np.ndarray) -> np.ndarray:
    """Grey-level gradient (d/du, d/dv) of an RGB uint8 image, lightly smoothed: H x W x 2 float32."""
    grey = cv2.GaussianBlur(cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY).astype(np.float32), (0, 0), 0.7)
    return np.dstack([cv2.Sobel(grey, cv2.CV_32F, 1, 0, ksize=3), cv2.Sobel(grey, cv2.CV_32F, 0, 1, ksize=3)])


def project(points: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    """Pixel coordinates (u, v) of camera-frame points (..., 3)."""
    z = np.maximum(points[..., 2], 1e-6)
    return np.stack([intrinsics.fx * points[..., 0] / z + intrinsics.cx,
                     intrinsics.fy * points[..., 1] / z + intrinsics.cy], -1)


def rim_estimate(edges: np.ndarray, intrinsics: Intrinsics, centre: np.ndarray, normal: np.ndarray, radius: float,
                 max_shift_m: float = 0.004, step_m: float = 0.0005, radius_slack_m: float = 0.001) -> RimEstimate:
    """The rim circle in the top plane (through `centre`, orthogonal to `normal`; m) that best follows the edges."""
    basis = plane_basis(normal)
    steps = np.arange(-max_shift_m, max_shift_m + 1e-9, step_m)
    shifts = np.stack(np.meshgrid(steps, steps), -1).reshape(-1, 2)
    shifts = shifts[np.hypot(shifts[:, 0], shifts[:, 1]) <= max_shift_m + 1e-9]
    radii = radius + np.array([-radius_slack_m, 0.0, radius_slack_m])
    angles = np.linspace(0, 2 * np.pi, RIM_SAMPLES, endpoint=False)
    ring = np.column_stack([np.cos(angles), np.sin(angles)]) @ basis  # RIM_SAMPLES x 3
    centres = centre + shifts @ basis  # S x 3
    outline = centres[:, None, None, :] + radii[None, :, None, None] * ring[None, None]  # S x R x A x 3
    pixels = project(outline, intrinsics).astype(np.float32)
    tangent = np.roll(pixels, -1, axis=2) - np.roll(pixels, 1, axis=2)
    across = np.stack([tangent[..., 1], -tangent[..., 0]], -1)
    across /= np.maximum(np.linalg.norm(across, axis=-1, keepdims=True), 1e-9)
    sampled = cv2.remap(edges, pixels[..., 0].reshape(-1, RIM_SAMPLES), pixels[..., 1].reshape(-1, RIM_SAMPLES),
                        cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    crossing = np.abs(np.sum(sampled.reshape(across.shape) * across, axis=-1))  # the gradient across the outline
    scores = crossing.mean(axis=-1).reshape(len(shifts), len(radii))
    best = np.unravel_index(int(np.argmax(scores)), scores.shape)
    sharpness = float(scores[best] / max(float(np.median(scores)), 1e-6))
    return RimEstimate(centres[best[0]], float(radii[best[1]]), sharpness)
