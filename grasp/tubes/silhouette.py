"""Tube tops from the transparency mask over a located rack: the tubes whose glass no completion rebuilds.

A thin open tube seen from above is a few pixels of rim in depth, so depth-only search misses most of them; its
silhouette in the transparency mask, though, runs from the hole it stands in to its top. Each hole without a
top found in depth is tried as the foot of an upright tube (its axis along the rack's normal through the hole's
centre on the top face):
1. occupied when the mask covers the projected axis over most of the lowest OCCUPIED_SPAN_M above the top;
2. the silhouette is followed up the axis (the image point of the rim's far side) until the mask has ended for
   more than MASK_GAP_M;
3. the top is the height, up to there, whose rim circle (for each tube radius of the rack's range) lies best on
   the occlusion boundaries: the middle of the first plateau of the best support;
4. the height's 1-sigma is RIM_SIGMA_PX over the parallax (the image motion of the top per metre of height): a tube
   seen end-on, under the camera, has a well-placed centre and an uncertain height. A silhouette whose end is not
   seen (it runs to the search's top, out of the image, or on into another tube's) gets UNENDED_SIGMA_M: a tube
   stands there, its top is not known.
The score is the rim's boundary support times the occupancy times the probability, from that sigma, that the
height is within CLOSE_M; the finder's confidence map turns it into a confidence like any other top's.
"""

from __future__ import annotations

from math import erf, sqrt

import cv2
import numpy as np

from grasp.depth.camera import Intrinsics
from grasp.tubes.calibration import CLOSE_M
from grasp.tubes.rack import RackPose, plane_basis
from grasp.tubes.rim import project

HEIGHT_STEP_M = 0.0005
MAX_HEIGHT_M = 0.17  # above the rack's top
OCCUPIED_SPAN_M = (0.003, 0.02)
MIN_OCCUPIED = 0.6  # share of the lowest span the mask must cover
MASK_GAP_M = 0.002
MIN_TOP_HEIGHT_M = 0.015
RIM_SAMPLES = 32
RIM_SIGMA_PX = 1.0
BOUNDARY_DILATION_PX = 3
UNENDED_SIGMA_M = 0.05  # the height of a silhouette with no seen end: at least the run's, maybe far more
SAMPLE_ROW_PX = 1024


def _sample(image: np.ndarray, pixels: np.ndarray) -> np.ndarray:
    """Nearest-pixel values of a float32 image at (..., 2) pixel coordinates (0 outside). The coordinates go to
    cv2.remap as rows of SAMPLE_ROW_PX (padded outside the image), as its maps must stay under 32767 rows."""
    flat = pixels.reshape(-1, 2).astype(np.float32)
    count = len(flat)
    if not count:
        return np.zeros(pixels.shape[:-1], np.float32)
    padded = np.full((-(-count // SAMPLE_ROW_PX) * SAMPLE_ROW_PX, 2), -1.0, np.float32)
    padded[:count] = flat
    rows = padded.reshape(-1, SAMPLE_ROW_PX, 2)
    values = cv2.remap(image, rows[..., 0], rows[..., 1], cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT,
                       borderValue=0)
    return values.ravel()[:count].reshape(pixels.shape[:-1])


def _first_plateau_middle(support: np.ndarray) -> int:
    """Index in the middle of the first run of the best values of support."""
    best = support >= support.max()
    first = int(np.argmax(best))
    last = first
    while last + 1 < len(best) and best[last + 1]:
        last += 1
    return (first + last) // 2


def silhouette_tops(mask: np.ndarray, boundary_probability: np.ndarray, intrinsics: Intrinsics, pose: RackPose,
                    taken: set) -> list[dict]:
    """The tops standing in the rack's holes that are not in `taken` ((row, col) pairs), from the mask (H x W
    bool) and the occlusion-boundary probability (H x W in [0, 1]): a dict per top with centre_cam_m (m),
    radius_m, height_m (above the rack top), height_sigma_m, hole (row, col), score and points (the mask pixels
    on its axis)."""
    rack = pose.description
    normal = pose.T_cam_rack[:3, 2]
    mask_f = np.asarray(mask, dtype=np.float32)
    kernel = np.ones((BOUNDARY_DILATION_PX, BOUNDARY_DILATION_PX), np.uint8)
    boundary = cv2.dilate(np.asarray(boundary_probability, dtype=np.float32), kernel)
    heights = np.arange(0.0, MAX_HEIGHT_M, HEIGHT_STEP_M)
    low = (heights > OCCUPIED_SPAN_M[0]) & (heights < OCCUPIED_SPAN_M[1])
    radii = np.array([rack.tube_radius_m[0], np.mean(rack.tube_radius_m), rack.tube_radius_m[1]])
    angles = np.linspace(0, 2 * np.pi, RIM_SAMPLES, endpoint=False)
    ring = np.column_stack([np.cos(angles), np.sin(angles)]) @ plane_basis(normal)
    gap = int(round(MASK_GAP_M / HEIGHT_STEP_M))
    # Every open hole's axis at once: whether the mask covers it, then the far side of the occupied ones.
    open_holes = [index for index in range(rack.rows * rack.cols)
                  if (index // rack.cols, index % rack.cols) not in taken]
    axes = pose.holes_cam()[open_holes][:, None, :] + heights[None, :, None] * normal
    on_axes = _sample(mask_f, project(axes, intrinsics)) > 0
    occupancies = on_axes[:, low].mean(axis=1)
    occupied = np.flatnonzero(occupancies >= MIN_OCCUPIED)
    away = axes[occupied] / np.linalg.norm(axes[occupied], axis=-1, keepdims=True)
    away -= (away @ normal)[..., None] * normal
    away /= np.maximum(np.linalg.norm(away, axis=-1, keepdims=True), 1e-9)
    far_pixels_all = project(axes[occupied] + radii[1] * away, intrinsics)
    far_sides = _sample(mask_f, far_pixels_all) > 0
    tops = []
    for k, slot in enumerate(occupied):
        index, axis, on_axis, occupancy = open_holes[slot], axes[slot], on_axes[slot], float(occupancies[slot])
        hole = (index // rack.cols, index % rack.cols)
        far_pixels, far_side = far_pixels_all[k], far_sides[k]
        end, stop = _silhouette_end(far_side, heights, gap)
        # A silhouette that runs to the search's top or out of the image (or into another's) has no seen end.
        ended = stop is not None and bool(np.all(_inside(far_pixels[end + 1:stop + 1], mask_f.shape)))
        candidates = np.nonzero((heights >= MIN_TOP_HEIGHT_M) & (heights <= heights[end] + MASK_GAP_M))[0]
        if not len(candidates):
            continue
        rims = axis[candidates][:, None, None, :] + radii[None, :, None, None] * ring[None, None]
        support = _sample(boundary, project(rims, intrinsics)).mean(axis=2)  # candidates x radii
        best_radius = int(np.argmax(support.max(axis=0)))
        chosen = candidates[_first_plateau_middle(support[:, best_radius])]
        step = min(chosen, len(heights) - 2)  # the parallax over the height step at the top (or just below it)
        pixels = project(axis[step:step + 2], intrinsics)
        parallax_px_per_m = float(np.linalg.norm(pixels[1] - pixels[0])) / HEIGHT_STEP_M
        sigma = RIM_SIGMA_PX / max(parallax_px_per_m, 1e-6) if ended else UNENDED_SIGMA_M
        within = erf(CLOSE_M / (sigma * sqrt(2)))
        score = float(support[:, best_radius].max()) * occupancy * within
        tops.append({"centre_cam_m": axis[chosen], "radius_m": float(radii[best_radius]),
                     "height_m": float(heights[chosen]), "height_sigma_m": float(sigma), "hole": hole,
                     "score": score, "points": int(on_axis[:chosen + 1].sum())})
    return tops


def _silhouette_end(on: np.ndarray, heights: np.ndarray, gap: int) -> tuple[int, int | None]:
    """(index of the last sample of the silhouette's first run, misses of up to `gap` samples bridged, counted from
    the first sample above the lowest span's start; index of the miss that ended it, None when the samples ran out
    first)."""
    end, misses = 0, 0
    for i in np.nonzero(heights > OCCUPIED_SPAN_M[0])[0]:
        if on[i]:
            end, misses = i, 0
        else:
            misses += 1
            if misses > gap:
                return int(end), int(i)
    return int(end), None


def _inside(pixels: np.ndarray, shape) -> np.ndarray:
    """Whether each (..., 2) pixel coordinate lies in an image of `shape` (rows, cols)."""
    return ((pixels[..., 0] >= 0) & (pixels[..., 0] <= shape[1] - 1) & (pixels[..., 1] >= 0)
            & (pixels[..., 1] <= shape[0] - 1))
