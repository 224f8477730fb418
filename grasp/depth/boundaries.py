"""Occlusion boundaries from depth jumps and colour edges, as labels (ClearGrasp's outlines) or probabilities.

ClearGrasp's outline labels: 0 background, 1 occlusion boundary (a depth discontinuity), 2 contact edge (a crease
where an object meets its support, without a depth jump).
"""

from __future__ import annotations

import cv2
import numpy as np

OCCLUSION_LABEL = 1
CONTACT_LABEL = 2


def depth_jumps(depth_m: np.ndarray, relative_jump: float = 0.02, min_jump_m: float = 0.01) -> np.ndarray:
    """H x W bool: pixels with a 4-neighbour whose depth differs by more than max(min_jump_m, relative_jump * d).

    Both sides of a jump are marked; missing depth (0 or NaN) is never a jump.
    """
    depth = np.nan_to_num(np.asarray(depth_m, dtype=np.float64), nan=0.0)
    edges = np.zeros(depth.shape, dtype=bool)
    for a, b in (((slice(None), slice(1, None)), (slice(None), slice(None, -1))),
                 ((slice(1, None), slice(None)), (slice(None, -1), slice(None)))):
        da, db = depth[a], depth[b]
        near = np.minimum(da, db)
        jump = (near > 0) & (np.abs(da - db) > np.maximum(min_jump_m, relative_jump * near))
        edges[a] |= jump
        edges[b] |= jump
    return edges


def outline_labels(depth_m: np.ndarray, normals: np.ndarray | None = None, width_px: int = 3,
                   crease_deg: float = 45.0) -> np.ndarray:
    """ClearGrasp-style outline labels (uint8) from a ground-truth depth and, for contact edges, its normals."""
    kernel = np.ones((width_px, width_px), np.uint8)
    occlusion = cv2.dilate(depth_jumps(depth_m).astype(np.uint8), kernel) > 0
    labels = np.zeros(occlusion.shape, dtype=np.uint8)
    if normals is not None:
        crease = np.zeros(occlusion.shape, dtype=bool)
        cos_limit = np.cos(np.radians(crease_deg))
        for a, b in (((slice(None), slice(1, None)), (slice(None), slice(None, -1))),
                     ((slice(1, None), slice(None)), (slice(None, -1), slice(None)))):
            dot = np.einsum("ijk,ijk->ij", normals[a], normals[b])
            known = (np.abs(normals[a]).sum(-1) > 0) & (np.abs(normals[b]).sum(-1) > 0)
            bend = known & (dot < cos_limit)
            crease[a] |= bend
            crease[b] |= bend
        labels[cv2.dilate(crease.astype(np.uint8), kernel) > 0] = CONTACT_LABEL
    labels[occlusion] = OCCLUSION_LABEL
    return labels


def colour_edges(rgb: np.ndarray, low: int = 40, high: int = 120) -> np.ndarray:
    """H x W bool Canny edges of the grey image (thresholds on 8-bit intensity gradients)."""
    grey = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
    return cv2.Canny(cv2.GaussianBlur(grey, (3, 3), 0), low, high) > 0


def soft_probability(edges: np.ndarray, width_px: int = 3) -> np.ndarray:
    """An edge map spread into a probability (float32): 1 on a 1-px edge line, falling off over about width_px."""
    sigma = width_px / 2.0
    spread = cv2.GaussianBlur(edges.astype(np.float32), (0, 0), sigma)
    return np.clip(spread * np.sqrt(2 * np.pi) * sigma, 0.0, 1.0)
