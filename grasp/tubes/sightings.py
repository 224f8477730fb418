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
MAX_EMPTY_GLASS = 0.1  # a seen lowest span with at most this share of glass shows an empty hole
MASK_GAP_M = 0.002
EDGE_STEP_M = 0.002
MAX_EDGE_SEARCH_PX = 80
RIM_SAMPLES = 32
MIN_BOUNDARY = 0.3  # a rim point needs this much boundary probability
BOUNDARY_DILATION_PX = 3
REACH_RADII = 1.6  # an edge further from the axis than this many of the largest radius is a neighbour's
CAP_REACH_M = 0.002  # a depth point this much beyond the largest radius from the axis is still the tube's (a cap)
TOP_END_SIGMA_M = 0.001  # a run end's 1-sigma (m)
RADIUS_SIGMA_M = 0.0005  # the radius's 1-sigma (m) as a view's top height sees it
TOP_AGREE_M = 0.003  # two views' tops this close agree
TOP_REFINE_M = 0.003  # the rim search's reach around the agreed top (m)
TOP_NEAR_END_M = 0.004  # the rim crossings count this near some view's silhouette end (m)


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
    """On each radial ray around a top centre (base, m), from 0.8 of the smallest radius to 1.2 of the largest,
    the middle of the boundary's band around its peak (the samples above half the peak's value), where the peak
    reaches MIN_BOUNDARY (px)."""
    ring, radii = _rim_ring(), _radii(hole)
    fractions = np.linspace(0.0, 1.0, 48)
    inner = project_points(view.intrinsics, T_cam_base, top + 0.8 * radii[0] * ring)
    outer = project_points(view.intrinsics, T_cam_base, top + 1.2 * radii[-1] * ring)
    lines = inner[:, None, :] + fractions[None, :, None] * (outer - inner)[:, None, :]
    values = _bilinear(boundary, lines.reshape(-1, 2)).reshape(RIM_SAMPLES, len(fractions))
    points = []
    for k in range(RIM_SAMPLES):
        peak = int(np.argmax(values[k]))
        if values[k, peak] < MIN_BOUNDARY or peak == 0 or peak == len(fractions) - 1:
            continue
        band = values[k] >= 0.5 * values[k, peak]
        low, high = peak, peak
        while low > 0 and band[low - 1]:
            low -= 1
        while high < len(fractions) - 1 and band[high + 1]:
            high += 1
        if low == 0 or high == len(fractions) - 1:
            continue
        weights = values[k, low:high + 1]
        fraction = float(weights @ fractions[low:high + 1] / weights.sum())
        points.append(inner[k] + fraction * (outer[k] - inner[k]))
    return np.array(points).reshape(-1, 2)


@dataclass
class _Look:
    """One view's look up an axis line: the heights above the hole's floor (m), their points (base, m) and
    pixels, which of them are opaque near the axis in the depth (a cap), the lowest span's indices, the index
    where the covered run ends, and whether that end is seen (not the search's end or the image's edge: a tube
    behind can carry a silhouette on out of the search)."""

    view: View
    T_cam_base: np.ndarray
    heights: np.ndarray
    axis: np.ndarray
    pixels: np.ndarray
    opaque: np.ndarray
    low: np.ndarray
    end: int
    seen_end: bool


def _depth_classes(view: View, depth_m, pixels, axis, direction, reach_m: float, min_z_m: float):
    """Per axis point (pixels (n, 2), axis points (n, 3) on the line of unit direction; base, m), from the
    depth (m; 0 = none) at its pixel: whether it is an opaque surface within reach_m of the axis line and higher
    than min_z_m (a part of the tube, such as its cap), and whether it is a surface in front of the axis by more
    than reach_m (something opaque hides the axis there)."""
    h, w = depth_m.shape
    u = np.clip(np.round(pixels[:, 0]).astype(int), 0, w - 1)
    v = np.clip(np.round(pixels[:, 1]).astype(int), 0, h - 1)
    z = np.nan_to_num(np.asarray(depth_m, dtype=np.float64)[v, u])
    K = view.intrinsics
    points_cam = np.column_stack([(pixels[:, 0] - K.cx) / K.fx * z, (pixels[:, 1] - K.cy) / K.fy * z, z])
    T = view.T_base_cam
    points = points_cam @ T[:3, :3].T + T[:3, 3]
    offset = points - axis
    off_axis = np.linalg.norm(offset - np.outer(offset @ direction, direction), axis=1)
    axis_z = (axis - T[:3, 3]) @ T[:3, 2]
    near = (z > 0) & (off_axis < reach_m) & (points[:, 2] > min_z_m)
    return near, (z > 0) & ~near & (z < axis_z - reach_m)


EMPTY = "empty"  # a look that sees the axis's lowest span, unhidden, without glass or a tube's opaque part


def _look(view: View, mask_f: np.ndarray, depth_m, hole: Hole, rack_top_z_m: float, foot, direction):
    """The view's look up the axis line from the rack's top face: EMPTY when it sees the lowest span free of
    glass (no tube can stand there), None when it cannot tell (the span hidden or only partly covered, or the
    axis behind the camera), else a _Look."""
    T_cam_base = invert(view.T_base_cam)
    heights = np.arange(rack_top_z_m - hole.floor_centre_m[2], MAX_HEIGHT_M, HEIGHT_STEP_M)
    axis = foot + (heights / direction[2])[:, None] * direction
    if np.any(T_cam_base[2, :3] @ axis.T + T_cam_base[2, 3] <= 0.0):
        return None
    pixels = project_points(view.intrinsics, T_cam_base, axis)
    glass = _bilinear(mask_f, pixels) >= 0.5
    opaque = hidden = np.zeros(len(axis), bool)
    if depth_m is not None:
        opaque, hidden = _depth_classes(view, depth_m, pixels, axis, direction,
                                        hole.radius_range_m[1] + CAP_REACH_M, rack_top_z_m + OCCUPIED_SPAN_M[0])
        opaque, hidden = opaque & ~glass, hidden & ~glass
    on = glass | opaque | hidden  # hidden by something opaque in front: neither ends nor starts a run
    above_top = heights - heights[0]
    low = np.flatnonzero((above_top > OCCUPIED_SPAN_M[0]) & (above_top < OCCUPIED_SPAN_M[1]))
    seen = low[~hidden[low]]
    if len(seen) < MIN_OCCUPIED * len(low):
        return None
    tube = (glass | opaque)[seen].mean()  # glass, or an opaque part of a tube (a cap seen from above)
    if tube < MIN_OCCUPIED:
        return EMPTY if tube <= MAX_EMPTY_GLASS else None
    gap = int(round(MASK_GAP_M / HEIGHT_STEP_M))
    end = int(low[-1])
    while end + 1 < len(on) and on[end + 1:end + 1 + gap].any():
        end += 1 + int(np.argmax(on[end + 1:end + 1 + gap]))
    h, w = mask_f.shape
    beyond = pixels[min(end + gap, len(pixels) - 1)]
    seen_end = end + gap < len(on) and 0 <= beyond[0] < w and 0 <= beyond[1] < h
    return _Look(view, T_cam_base, heights, axis, pixels, opaque, low, end, seen_end)


def _top_height(look: _Look, radius_m: float) -> tuple[float, float]:
    """The top's height above the floor (m) that this look's run end gives, and its 1-sigma (m). The run ends
    where the projected axis leaves the top's far rim (or the cap's), which is radius_m * cot(angle between the
    viewing ray and the axis) above the top."""
    point = look.axis[look.end]
    ray = point - look.view.T_base_cam[:3, 3]
    direction = look.axis[-1] - look.axis[0]
    cos = abs(ray @ direction) / (np.linalg.norm(ray) * np.linalg.norm(direction))
    cot = cos / max(np.sqrt(1.0 - cos ** 2), 1e-6)
    return float(look.heights[look.end] - radius_m * cot), float(np.hypot(TOP_END_SIGMA_M, RADIUS_SIGMA_M * cot))


def _lowest_agreed(heights: list[float]) -> float:
    """Of the views' top heights (m), the lowest that another view agrees with within TOP_AGREE_M (a tube
    behind can only lengthen a silhouette), else the lowest."""
    ordered = sorted(heights)
    for k, value in enumerate(ordered[:-1]):
        if ordered[k + 1] - value <= TOP_AGREE_M:
            return value
    return ordered[0]


def _edges(view: View, mask_f: np.ndarray, hole: Hole, look: _Look, top_index: int):
    """Side-edge points (n, 2 px) and their sides every EDGE_STEP_M up the axis, from its lowest span to the
    top."""
    h, w = mask_f.shape
    edges, sides = [], []
    stride = int(round(EDGE_STEP_M / HEIGHT_STEP_M))
    pixels, axis = look.pixels, look.axis
    for k in range(int(look.low[0]), min(top_index, len(pixels) - 1) - stride // 2, stride):
        along = pixels[min(k + 1, len(pixels) - 1)] - pixels[max(k - 1, 0)]
        across = np.array([-along[1], along[0]]) / max(np.linalg.norm(along), 1e-9)
        if across[0] < 0:
            across = -across  # +1: toward larger u
        depth = look.T_cam_base[2, :3] @ axis[k] + look.T_cam_base[2, 3]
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


def _refined_top(looks: dict, hole: Hole, top_index: int, reach_m: float) -> int:
    """The axis index within reach_m of top_index whose rim circle lies best on the views' boundaries
    together."""
    reach = int(round(reach_m / HEIGHT_STEP_M))
    any_look = next(iter(looks.values()))[1]
    candidates = np.arange(max(top_index - reach, 0), min(top_index + reach + 1, len(any_look.axis)))
    total = np.zeros(len(candidates))
    for _, look, boundary in looks.values():
        if boundary is not None:
            total += _rim_support(boundary, look.view, look.T_cam_base, look.axis[candidates], hole)
    return int(candidates[np.argmax(total)]) if total.any() else top_index


def _rim_crossings(looks: dict, radius_m: float) -> np.ndarray | None:
    """Per axis index, the boundary probability summed over the views at the rim's nearest and farthest points
    from each camera (where the projected axis crosses the rim's outline), over the heights from the lowest span
    up to the highest run end; None without boundaries. A neighbour's rim lies on one view's axis line, not on
    every view's at the same height."""
    total, any_look = None, next(iter(looks.values()))[1]
    top = max(look.end for _, look, _ in looks.values())
    for _, look, boundary in looks.values():
        if boundary is None:
            continue
        away = look.axis - look.view.T_base_cam[:3, 3]
        direction = look.axis[-1] - look.axis[0]
        direction /= np.linalg.norm(direction)
        away -= np.outer(away @ direction, direction)
        away /= np.linalg.norm(away, axis=1, keepdims=True)
        value = sum(_bilinear(boundary, project_points(look.view.intrinsics, look.T_cam_base,
                                                       look.axis + sign * radius_m * away)) for sign in (1.0, -1.0))
        total = value if total is None else total + value
    if total is None:
        return None
    total[:int(any_look.low[-1]) + 1] = 0.0
    total[top + int(round(MASK_GAP_M / HEIGHT_STEP_M)) + 1:] = 0.0
    return total


def _sightings_along(views, masks: dict, boundaries: dict, depths: dict, hole: Hole, rack_top_z_m: float, foot,
                     direction, radius_m: float, edge_sigma_px: float, rim_sigma_px: float) -> list[TubeSighting]:
    """Every view's sighting of the tube standing along the axis line (foot, unit direction; base, m) with
    one top for all views (see sightings_in_hole)."""
    looks, empty = {}, set()
    for view in views:
        mask_f = np.asarray(masks[view.name], dtype=np.float32)
        look = _look(view, mask_f, depths.get(view.name), hole, rack_top_z_m, foot, direction)
        if look is EMPTY:
            empty.add(view.name)
        elif look is not None:
            boundary = boundaries.get(view.name)
            looks[view.name] = (mask_f, look, None if boundary is None else _dilated(boundary))
    if not looks:
        return [TubeSighting(view.name, sees_empty=view.name in empty) for view in views]
    tops = {name: _top_height(look, radius_m) for name, (_, look, _) in looks.items() if look.seen_end}
    any_look = next(iter(looks.values()))[1]
    rims = _rim_crossings(looks, radius_m)
    if rims is not None:
        if tops:  # the top is where some view's silhouette ends (the one with nothing behind the tube)
            near_end = np.zeros(len(rims), bool)
            for height, _ in tops.values():
                near_end |= np.abs(any_look.heights - height) <= TOP_NEAR_END_M
            if (rims * near_end).any():
                rims = rims * near_end
        top_index = _refined_top(looks, hole, int(np.argmax(rims)), TOP_REFINE_M)
    elif tops:
        chosen = _lowest_agreed([height for height, _ in tops.values()])
        top_index = int(np.clip(np.searchsorted(any_look.heights, chosen), 0, len(any_look.heights) - 1))
        top_index = _refined_top(looks, hole, top_index, TOP_REFINE_M)
    else:  # no view sees where its silhouette ends: the rim circles alone say
        top_index = _refined_top(looks, hole, len(any_look.heights) // 2, MAX_HEIGHT_M)
    found = []
    for view in views:
        if view.name not in looks:
            found.append(TubeSighting(view.name, sees_empty=view.name in empty))
            continue
        mask_f, look, boundary = looks[view.name]
        edges, sides = _edges(view, mask_f, hole, look, min(top_index, look.end))
        if boundary is not None:
            rim = _rim_points_at(boundary, view, look.T_cam_base, look.axis[top_index], hole)
        else:
            rim = _rim_points(mask_f, edges, sides, look.pixels[look.end] - look.pixels[0])
        height, sigma = tops.get(view.name, (None, 1.0))
        found.append(TubeSighting(view.name, edges, sides, np.asarray(rim).reshape(-1, 2),
                                  edge_sigma_px=edge_sigma_px, rim_sigma_px=rim_sigma_px,
                                  top_height_m=None if height is None else float(hole.floor_centre_m[2] + height),
                                  top_height_sigma_m=sigma))
    return found


def sightings_in_hole(views, masks: dict, boundaries: dict, hole: Hole, rack_top_z_m: float, depths: dict | None = None,
                      axis_estimate=None, edge_sigma_px: float = 0.7,
                      rim_sigma_px: float = 1.0) -> list[TubeSighting]:
    """Every view's sighting of the tube in `hole`, with one top for all views. Each view follows the axis up
    from the rack's top face while it is covered: glass in its mask or, with its depth (m), an opaque surface
    near the axis (a cap). Where the covered run ends gives each view a top height. The chosen top is the lowest
    height two views agree on, since a tube behind can only lengthen a silhouette, refined to where the rim
    circles lie best on the views' boundaries. masks, boundaries and depths map view names to H x W images
    (boundaries and depths may leave views out). The axis is the hole's upright one, or axis_estimate's
    (foot, unit direction, radius; base, m) from an earlier fit."""
    depths = depths or {}
    if axis_estimate is None:
        foot, direction, radius = hole.floor_centre_m, np.array([0.0, 0.0, 1.0]), float(np.mean(hole.radius_range_m))
    else:
        foot, direction, radius = axis_estimate
    return _sightings_along(views, masks, boundaries, depths, hole, rack_top_z_m, np.asarray(foot, dtype=float),
                            np.asarray(direction, dtype=float), radius, edge_sigma_px, rim_sigma_px)


def sighting_from_cues(view: View, mask: np.ndarray, hole: Hole, rack_top_z_m: float,
                       boundary_probability: np.ndarray | None = None, depth_m: np.ndarray | None = None,
                       edge_sigma_px: float = 0.7, rim_sigma_px: float = 1.0) -> TubeSighting:
    """The sighting of the tube standing in `hole` that one view's cues show (rack_top_z_m: the height of the
    rack's top face in the base frame); an empty sighting when the hole looks empty or its silhouette has no end
    in the image. The single-view case of sightings_in_hole."""
    boundaries = {} if boundary_probability is None else {view.name: boundary_probability}
    depths = {} if depth_m is None else {view.name: depth_m}
    return sightings_in_hole([view], {view.name: mask}, boundaries, hole, rack_top_z_m, depths,
                             edge_sigma_px=edge_sigma_px, rim_sigma_px=rim_sigma_px)[0]
