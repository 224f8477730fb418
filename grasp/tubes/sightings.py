"""What one view shows of the tube in one hole, read from its transparency mask: a TubeSighting for
grasp.tubes.multiview.

From the transparency mask (H x W bool, or a probability in [0, 1]) of a view whose camera pose is known
(T_base_cam through the calibrated chain), for a hole of the rack in the base frame:
1. the hole's upright axis is followed up from the rack's top face; the hole is occupied when the mask covers
   most of its lowest OCCUPIED_SPAN_M, and the silhouette runs up to where the mask has ended for MASK_GAP_M;
2. every EDGE_STEP_M along that run, the mask's two side edges are found across the projected axis (the last
   pixel inside before the mask ends, refined to the half-way crossing of the bilinear mask): left and right
   side-edge points;
3. the projected axis (the middle of the two edges' lines) is followed up to where the mask ends; the mask's
   outline around that end is the far half of the rim (the near half lies inside the silhouette): rim points.
Pixel units are named _px, lengths are metres, poses are 4x4 T_base_x.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from calib.transforms import invert
from grasp.tubes.multiview import Hole, TubeSighting, View, project_points

HEIGHT_STEP_M = 0.0005
MAX_HEIGHT_M = 0.17  # above the hole's floor
OCCUPIED_SPAN_M = (0.003, 0.02)  # above the rack's top face
MIN_OCCUPIED = 0.6
MASK_GAP_M = 0.002
EDGE_STEP_M = 0.002
MAX_EDGE_SEARCH_PX = 80
RIM_SAMPLES = 32
MIN_BOUNDARY = 0.3  # a rim point needs this much boundary probability
BOUNDARY_DILATION_PX = 3
MIN_TOP_ABOVE_RACK_M = 0.015
REACH_RADII = 1.6  # an edge further from the axis than this many of the largest radius is a neighbour's


def _bilinear(image: np.ndarray, pixels: np.ndarray) -> np.ndarray:
    """Image values at sub-pixel positions (n, 2: u, v); 0 outside."""
    maps = np.asarray(pixels, dtype=np.float32).reshape(-1, 1, 2)
    return cv2.remap(np.asarray(image, dtype=np.float32), maps[..., 0], maps[..., 1], cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_CONSTANT, borderValue=0.0).ravel()


def _edge_along(mask_f: np.ndarray, start, direction, reach_px: float = MAX_EDGE_SEARCH_PX) -> np.ndarray | None:
    """The mask's edge on the ray from start (px) along direction (unit, px): where the bilinear mask first
    falls through 0.5; None when it does not within reach_px (the glass runs on into a neighbour's)."""
    steps = np.arange(0.0, reach_px, 0.25)
    values = _bilinear(mask_f, start[None] + steps[:, None] * direction[None])
    below = np.flatnonzero(values < 0.5)
    if not len(below) or below[0] == 0:
        return None
    k = below[0]
    a, b = values[k - 1], values[k]
    t = steps[k - 1] + (a - 0.5) / max(a - b, 1e-6) * (steps[k] - steps[k - 1])
    return start + t * direction


def _rim_points(mask_f: np.ndarray, edges: np.ndarray, sides: np.ndarray, up_px: np.ndarray) -> np.ndarray:
    """Points of the mask's outline around the silhouette's far end: the projected axis is the middle of the two
    side edges' lines, followed up (along up_px) to where the mask ends; the outline within a half width of that
    end, and not below it by more than a third of one, is the far half of the rim."""
    if (sides > 0).sum() < 2 or (sides < 0).sum() < 2:
        return np.zeros((0, 2))
    lines = [cv2.fitLine(edges[sides == side].astype(np.float32), cv2.DIST_L2, 0, 0.01, 0.01).ravel()
             for side in (1, -1)]
    up = up_px / max(np.linalg.norm(up_px), 1e-9)
    directions = [line[:2] * np.sign(line[:2] @ up) for line in lines]
    direction = (directions[0] + directions[1]) / np.linalg.norm(directions[0] + directions[1])
    point = (lines[0][2:] + lines[1][2:]) / 2
    normal = np.array([-direction[1], direction[0]])
    half_width = abs((lines[0][2:] - lines[1][2:]) @ normal) / 2
    highest = edges[np.argmax(edges @ direction)]
    start = point + ((highest - point) @ direction) * direction
    end = _edge_along(mask_f, start, direction)
    if end is None:
        return np.zeros((0, 2))
    contours, _ = cv2.findContours((mask_f >= 0.5).astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    outline = np.vstack([c.reshape(-1, 2) for c in contours]).astype(float) if contours else np.zeros((0, 2))
    offset = outline - end
    near = (np.linalg.norm(offset, axis=1) < 1.2 * half_width) & (offset @ direction > -0.35 * half_width)
    return outline[near]


def _rim_ring() -> np.ndarray:
    angles = np.linspace(0, 2 * np.pi, RIM_SAMPLES, endpoint=False)
    return np.column_stack([np.cos(angles), np.sin(angles), np.zeros(RIM_SAMPLES)])


def _radii(hole: Hole) -> np.ndarray:
    return np.array([hole.radius_range_m[0], np.mean(hole.radius_range_m), hole.radius_range_m[1]])


def _rim_support(boundary: np.ndarray, view: View, T_cam_base, axis, hole: Hole) -> np.ndarray:
    """For every height of the axis (n, 3; base), how well the rim circle there (best of the hole's smallest,
    middle and largest radius) lies on the dilated occlusion boundaries (mean probability on RIM_SAMPLES points)."""
    circles = axis[:, None, None, :] + _radii(hole)[None, :, None, None] * _rim_ring()[None, None]
    support = _bilinear(boundary, project_points(view.intrinsics, T_cam_base, circles.reshape(-1, 3)))
    return support.reshape(len(axis), 3, RIM_SAMPLES).mean(axis=2).max(axis=1)


def _rim_points_at(boundary: np.ndarray, view: View, T_cam_base, top, hole: Hole) -> np.ndarray:
    """The boundary's peak on each radial ray around a top centre (base, m), from 0.8 of the smallest radius to
    1.2 of the largest, where it reaches MIN_BOUNDARY (px)."""
    ring, radii = _rim_ring(), _radii(hole)
    fractions = np.linspace(0.0, 1.0, 32)
    inner = project_points(view.intrinsics, T_cam_base, top + 0.8 * radii[0] * ring)
    outer = project_points(view.intrinsics, T_cam_base, top + 1.2 * radii[-1] * ring)
    lines = inner[:, None, :] + fractions[None, :, None] * (outer - inner)[:, None, :]
    values = _bilinear(boundary, lines.reshape(-1, 2)).reshape(RIM_SAMPLES, len(fractions))
    peaks = np.argmax(values, axis=1)
    keep = (values[np.arange(RIM_SAMPLES), peaks] >= MIN_BOUNDARY) & (peaks > 0) & (peaks < len(fractions) - 1)
    return lines[np.arange(RIM_SAMPLES), peaks][keep]


@dataclass
class _Column:
    """One view's look up a hole's axis: the axis heights (base, m), their pixels, where the mask covers them,
    the lowest span's indices and the silhouette's end index."""

    T_cam_base: np.ndarray
    axis: np.ndarray
    pixels: np.ndarray
    low: np.ndarray
    end: int


def _column(view: View, mask_f: np.ndarray, hole: Hole, rack_top_z_m: float) -> _Column | None:
    """The view's look up the hole's upright axis from the rack's top face; None when the hole looks empty, is
    behind the camera, or its silhouette runs on out of the search (no seen end)."""
    T_cam_base = invert(view.T_base_cam)
    heights = np.arange(rack_top_z_m - hole.floor_centre_m[2], MAX_HEIGHT_M, HEIGHT_STEP_M)
    axis = hole.floor_centre_m + heights[:, None] * np.array([0.0, 0.0, 1.0])
    if np.any(T_cam_base[2, :3] @ axis.T + T_cam_base[2, 3] <= 0.0):
        return None
    pixels = project_points(view.intrinsics, T_cam_base, axis)
    on = _bilinear(mask_f, pixels) >= 0.5
    above_top = heights - heights[0]
    low = np.flatnonzero((above_top > OCCUPIED_SPAN_M[0]) & (above_top < OCCUPIED_SPAN_M[1]))
    if on[low].mean() < MIN_OCCUPIED:
        return None
    gap = int(round(MASK_GAP_M / HEIGHT_STEP_M))
    end = int(low[-1])
    while end + 1 < len(on) and on[end + 1:end + 1 + gap].any():
        end += 1 + int(np.argmax(on[end + 1:end + 1 + gap]))
    if end + gap >= len(on):
        return None
    return _Column(T_cam_base, axis, pixels, low, end)


def _edges(view: View, mask_f: np.ndarray, hole: Hole, column: _Column, top_index: int):
    """Side-edge points (n, 2 px) and their sides every EDGE_STEP_M up the axis, from its lowest span to the
    top."""
    h, w = mask_f.shape
    edges, sides = [], []
    stride = int(round(EDGE_STEP_M / HEIGHT_STEP_M))
    pixels, axis = column.pixels, column.axis
    for k in range(int(column.low[0]), top_index - stride // 2, stride):
        along = pixels[min(k + 1, len(pixels) - 1)] - pixels[max(k - 1, 0)]
        across = np.array([-along[1], along[0]]) / max(np.linalg.norm(along), 1e-9)
        if across[0] < 0:
            across = -across  # +1: toward larger u
        depth = column.T_cam_base[2, :3] @ axis[k] + column.T_cam_base[2, 3]
        reach = REACH_RADII * hole.radius_range_m[1] * view.intrinsics.fx / depth
        for side in (1, -1):
            point = _edge_along(mask_f, pixels[k], side * across, reach)
            if point is not None and 0 <= point[0] < w and 0 <= point[1] < h:
                edges.append(point)
                sides.append(side)
    return np.array(edges).reshape(-1, 2), np.array(sides, dtype=float)


def _dilated(boundary_probability) -> np.ndarray:
    kernel = np.ones((BOUNDARY_DILATION_PX, BOUNDARY_DILATION_PX), np.uint8)
    return cv2.dilate(np.asarray(boundary_probability, dtype=np.float32), kernel)


def _candidates(column: _Column) -> np.ndarray:
    """Axis indices a top may be at: MIN_TOP_ABOVE_RACK_M above the rack's top face up to the silhouette's end."""
    gap = int(round(MASK_GAP_M / HEIGHT_STEP_M))
    first = int(round(MIN_TOP_ABOVE_RACK_M / HEIGHT_STEP_M))
    return np.arange(first, min(column.end + gap + 1, len(column.axis)))


def _sighting(view: View, mask_f, hole: Hole, column: _Column, top_index: int, boundary, edge_sigma_px: float,
              rim_sigma_px: float) -> TubeSighting:
    edges, sides = _edges(view, mask_f, hole, column, top_index)
    if boundary is not None:
        rim = _rim_points_at(boundary, view, column.T_cam_base, column.axis[top_index], hole)
    else:
        rim = _rim_points(mask_f, edges, sides, column.pixels[column.end] - column.pixels[0])
    return TubeSighting(view.name, edges, sides, np.asarray(rim).reshape(-1, 2), edge_sigma_px=edge_sigma_px,
                        rim_sigma_px=rim_sigma_px)


def sightings_in_hole(views, masks: dict, boundaries: dict, hole: Hole, rack_top_z_m: float,
                      edge_sigma_px: float = 0.7, rim_sigma_px: float = 1.0) -> list[TubeSighting]:
    """Every view's sighting of the tube in `hole` with one top height for all of them: the height whose rim
    circles lie best on the views' boundaries together (summed over the views that see the hole occupied), so
    that a neighbour's rim that one view takes for this tube's is outvoted. masks and boundaries map view names
    to H x W images."""
    looks = {}
    for view in views:
        mask_f = np.asarray(masks[view.name], dtype=np.float32)
        column = _column(view, mask_f, hole, rack_top_z_m)
        if column is not None:
            looks[view.name] = (view, mask_f, column, _dilated(boundaries[view.name]))
    if not looks:
        return [TubeSighting(view.name) for view in views]
    length = len(next(iter(looks.values()))[2].axis)
    total = np.zeros(length)
    for view, _, column, boundary in looks.values():
        candidates = _candidates(column)
        total[candidates] += _rim_support(boundary, view, column.T_cam_base, column.axis[candidates], hole)
    top_index = int(np.argmax(total))
    found = []
    for view in views:
        if view.name not in looks:
            found.append(TubeSighting(view.name))
            continue
        _, mask_f, column, boundary = looks[view.name]
        found.append(_sighting(view, mask_f, hole, column, top_index, boundary, edge_sigma_px, rim_sigma_px))
    return found


def sighting_from_cues(view: View, mask: np.ndarray, hole: Hole, rack_top_z_m: float,
                       boundary_probability: np.ndarray | None = None, edge_sigma_px: float = 0.7,
                       rim_sigma_px: float = 1.0) -> TubeSighting:
    """The side-edge and rim points of the tube standing in `hole` as this view's cues show it (rack_top_z_m:
    the height of the rack's top face in the base frame); an empty sighting when the hole looks empty or its
    silhouette has no end in the image. With the occlusion-boundary probability (H x W in [0, 1]) the top is
    where a rim circle lies best on the boundaries up to the silhouette's end (a tube behind can continue the
    mask past this one's top), and the rim points are the boundary's peaks around it; `sightings_in_hole` makes
    that choice over several views at once."""
    mask_f = np.asarray(mask, dtype=np.float32)
    column = _column(view, mask_f, hole, rack_top_z_m)
    if column is None:
        return TubeSighting(view.name)
    boundary, top_index = None, column.end
    if boundary_probability is not None:
        boundary = _dilated(boundary_probability)
        candidates = _candidates(column)
        top_index = int(candidates[np.argmax(_rim_support(boundary, view, column.T_cam_base,
                                                          column.axis[candidates], hole))])
    return _sighting(view, mask_f, hole, column, top_index, boundary, edge_sigma_px, rim_sigma_px)
