"""Tube tops in completed depth: the highest points above the support plane and the points in the same plane
near them; the centre of that plane is the grasp point in the camera frame.

Search: the points standing more than min_height_m above the support plane are candidates. Repeatedly, the
highest candidate seeds a top: the candidates within max_radius_m (measured in the support plane) and within
top_tolerance_m of the highest layer form its patch. A patch is a tube top when it is flat and parallel to the
support (plane fit), round (circle fit to its outline, radius in [min_radius_m, max_radius_m]) and stands alone
(the ring just outside it is at least drop_m lower). Accepted or not, the seed's column is then removed and the
search goes on. The score in [0, 1] is the product of coverage (the share of the circle's directions in which the
patch reaches its rim, so a capped disk and an open rim's annulus count alike), flatness and isolation.

With a rack description (grasp.tubes.rack) the support plane is the rack's top, the radius bounds are the rack's
tube radii, and a top must stand over a hole of the rack's grid (within the tilt its hole allows). With the colour
image, each top's centre is estimated a second time from its rim (grasp.tubes.rim); the score then also carries
the agreement of the two estimates. With a rack and the frame's cues (transparency mask, occlusion boundaries),
the holes left without a top are searched for the silhouettes of glass tubes that the depth does not rebuild
(grasp.tubes.silhouette); such a top carries the 1-sigma of its height. The confidence is the score mapped through a calibration fitted on rendered
scenes (grasp.tubes.calibration): it estimates the probability that the centre is within 3 mm of the truth.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np
from scipy.spatial import cKDTree

from grasp.depth.camera import Intrinsics
from grasp.depth.cues import Cues
from grasp.tubes.calibration import load_confidence_map
from grasp.tubes.cloud import TubeRefusal, check_plausible, depth_to_cloud, support_plane
from grasp.tubes.rack import RackDescription, RackPose, locate_rack, plane_basis
from grasp.tubes.rim import edge_strength, rim_estimate
from grasp.tubes.silhouette import silhouette_tops

__all__ = ["TubeRefusal", "TubeTop", "TubeTopOptions", "find_tube_tops", "grasp_target"]


@dataclass(frozen=True)
class TubeTopOptions:
    """Sizes in metres: voxel for thinning the cloud, RANSAC distance of the support plane, tube geometry."""

    voxel_m: float = 0.0015
    plane_distance_m: float = 0.004
    min_height_m: float = 0.02
    top_tolerance_m: float = 0.003
    min_radius_m: float = 0.003
    max_radius_m: float = 0.015
    drop_m: float = 0.01
    max_tilt_deg: float = 20.0
    min_points: int = 10
    max_roundness: float = 0.12
    min_isolation: float = 0.5
    min_confidence: float = 0.5
    max_seeds: int = 400
    coverage_bins: int = 24
    rim_agreement_m: float = 0.003
    rim_min_sharpness: float = 1.3


@dataclass(frozen=True)
class TubeTop:
    """A tube top: centre (camera frame, OpenCV axes, m), radius (m), height above the support plane (m),
    top-plane normal (camera frame, toward the camera side), confidence in [0, 1] (the estimated probability that
    the centre is within 3 mm), its point count, its hole (row, col) in the rack, the distance (m) between its depth
    and colour estimates, the raw score the confidence is mapped from, and the 1-sigma (m) of its height when it
    was found from a silhouette (None: from depth)."""

    centre_cam_m: np.ndarray
    radius_m: float
    height_m: float
    normal_cam: np.ndarray
    confidence: float
    points: int
    hole: tuple[int, int] | None = None
    rim_shift_m: float | None = None
    score: float | None = None
    height_sigma_m: float | None = None

    def as_dict(self) -> dict:
        """Plain numbers for YAML/JSON (metres); the hole (row, col) of the rack and the distance between the depth
        and the colour estimates of the centre when known."""
        out = {"centre_cam_m": [round(float(v), 5) for v in self.centre_cam_m], "radius_m": round(self.radius_m, 5),
               "height_m": round(self.height_m, 5), "normal_cam": [round(float(v), 4) for v in self.normal_cam],
               "confidence": round(self.confidence, 3), "points": self.points}
        if self.hole is not None:
            out["hole"] = list(self.hole)
        if self.rim_shift_m is not None:
            out["rim_shift_m"] = round(self.rim_shift_m, 5)
        if self.height_sigma_m is not None:
            out["height_sigma_m"] = round(self.height_sigma_m, 5)
        return out


def fit_circle(points_2d: np.ndarray) -> tuple[np.ndarray, float, float]:
    """Least-squares (Kasa) circle through 2-D points: centre, radius, RMS radial residual (same units). About the
    points' mean the normal equations split into a 2 x 2 system for the centre, solved in closed form; collinear
    points give radius 0."""
    mean = points_2d.mean(axis=0)
    x, y = (points_2d - mean).T
    squares = x * x + y * y
    sxx, sxy, syy = float(x @ x), float(x @ y), float(y @ y)
    bx, by = 0.5 * float(x @ squares), 0.5 * float(y @ squares)
    det = sxx * syy - sxy * sxy
    if det <= 0:
        return mean, 0.0, np.inf
    cx, cy = (bx * syy - by * sxy) / det, (sxx * by - sxy * bx) / det
    radius = float(np.sqrt(max(float(squares.mean()) + cx * cx + cy * cy, 0.0)))
    residual = float(np.sqrt(np.mean((np.hypot(x - cx, y - cy) - radius) ** 2)))
    return mean + np.array([cx, cy]), radius, residual


def _hull_corners(xy: np.ndarray) -> np.ndarray:
    """Indices of the corners of the convex hull of N x 2 points, in order: OpenCV's hull (of the points about
    their mean, in float32) without the points it keeps on the hull's straight edges."""
    index = cv2.convexHull((xy - xy.mean(axis=0)).astype(np.float32), returnPoints=False).ravel()
    hull = xy[index]
    edges = np.diff(hull, axis=0, append=hull[:1])  # edge i runs from corner i to corner i + 1
    before, after = edges[np.arange(len(edges)) - 1], edges
    cross = before[:, 0] * after[:, 1] - before[:, 1] * after[:, 0]
    return index[np.abs(cross) > COLLINEAR_SINE * np.hypot(*before.T) * np.hypot(*after.T)]


def _percentile(values: np.ndarray, q: float) -> float:
    """The q-th percentile of a 1-D array, interpolated linearly between neighbours as np.percentile's default."""
    position = q / 100 * (len(values) - 1)
    low = int(position)
    high = min(low + 1, len(values) - 1)
    below, above = np.partition(values, (low, high))[[low, high]]
    return float(below + (above - below) * (position - low))


class _Search:
    """The state of one search: the cloud in support-plane coordinates (2-D position, height), and the candidates
    (the points more than min_height_m above the plane) indexed apart, since most look-ups want only them."""

    def __init__(self, points, plane, options: TubeTopOptions, intrinsics: Intrinsics):
        """Index the N x 3 camera-frame points (m) in the coordinates of the support plane."""
        self.points, self.plane, self.options, self.intrinsics = points, plane, options, intrinsics
        self.basis = plane_basis(plane.normal)
        self.xy = points @ self.basis.T
        self.height = plane.heights(points)
        self.candidates = np.flatnonzero(self.height > options.min_height_m)
        # Unbalanced trees without shrunk node boxes: built in a third of the time, queried no slower.
        self.tree = cKDTree(self.xy, balanced_tree=False, compact_nodes=False)
        self.candidate_tree = cKDTree(self.xy[self.candidates], balanced_tree=False, compact_nodes=False)

    def within(self, centre_xy, radius: float) -> np.ndarray:
        """Indices (ascending) of the points within radius (m, in the support plane) of centre_xy."""
        return np.asarray(self.tree.query_ball_point(centre_xy, radius, return_sorted=True), dtype=int)

    def candidates_within(self, centre_xy, radius: float) -> np.ndarray:
        """Indices (ascending) of the candidates within radius (m, in the support plane) of centre_xy."""
        found = self.candidate_tree.query_ball_point(centre_xy, radius, return_sorted=True)
        return self.candidates[np.asarray(found, dtype=int)]

    def top_at(self, seed: int, candidates: np.ndarray) -> TubeTop | None:
        """The tube top seeded by point `seed`, or None when its patch is not a tube top."""
        o = self.options
        near = self.candidates_within(self.xy[seed], o.max_radius_m)
        near = near[candidates[near]]
        layer = near[self.height[near] >= self.height[seed] - 2 * o.top_tolerance_m]
        if layer.size < o.min_points:
            return None
        top_height = _percentile(self.height[layer], TOP_PERCENTILE)
        patch = near[np.abs(self.height[near] - top_height) <= o.top_tolerance_m]
        if patch.size < o.min_points:
            return None
        centre_xy, radius, roundness, flat_rms, normal = self._shape(patch)
        if centre_xy is not None:  # once more around the circle found, which the seed may sit at the edge of
            around = self.candidates_within(centre_xy, min(radius, o.max_radius_m) + 0.002)
            around = around[candidates[around] & (np.abs(self.height[around] - top_height) <= o.top_tolerance_m)]
            if around.size >= o.min_points and not np.array_equal(around, patch):  # (the same patch: the same fit)
                patch = around
                centre_xy, radius, roundness, flat_rms, normal = self._shape(patch)
        if centre_xy is None or not o.min_radius_m <= radius <= o.max_radius_m or roundness > o.max_roundness:
            return None
        tilt = np.degrees(np.arccos(min(1.0, abs(normal @ self.plane.normal))))
        if tilt > o.max_tilt_deg or self._covered(centre_xy, radius, top_height):
            return None
        isolation = self._isolation(centre_xy, radius, top_height)
        if isolation < o.min_isolation:
            return None
        centre = centre_xy @ self.basis + (top_height - self.plane.offset) * self.plane.normal
        coverage = self._coverage(patch, centre_xy, radius)
        score = float(coverage * isolation * max(0.0, 1.0 - flat_rms / o.top_tolerance_m))
        return TubeTop(centre, radius, top_height, normal if normal @ self.plane.normal > 0 else -normal,
                       score, int(patch.size), score=score)

    def _shape(self, patch: np.ndarray):
        """Circle of the patch outline (support-plane coordinates), its RMS residual relative to the radius, the
        flatness RMS (m) and the patch-plane normal."""
        pts = self.points[patch]
        centred = pts - pts.mean(axis=0)
        variance, axes = np.linalg.eigh(centred.T @ centred)  # ascending: the normal is the least-spread axis
        normal = axes[:, 0]
        if variance[1] < MIN_PATCH_SPREAD ** 2 * variance[2]:  # a thin arc of a rim: its own plane is not defined
            normal = self.plane.normal
        flat_rms = float(np.sqrt(np.mean((centred @ normal) ** 2)))
        xy = self.xy[patch]
        outline = xy[_hull_corners(xy)]
        if len(outline) < 5:
            return None, 0.0, 1.0, flat_rms, normal
        centre, radius, residual = fit_circle(outline)
        return centre, radius, residual / max(radius, 1e-9), flat_rms, normal

    def _isolation(self, centre_xy, radius, top_height) -> float:
        """Fraction of the ring just outside the top that is at least drop_m lower (UNSEEN_ISOLATION when too
        little of the ring is seen to tell)."""
        o = self.options
        disk = self.within(centre_xy, radius + 0.006)
        ring = disk[np.sum((self.xy[disk] - centre_xy) ** 2, axis=1) >= (radius + 0.002) ** 2]
        if ring.size < o.min_points:
            return UNSEEN_ISOLATION
        return float(np.mean(self.height[ring] < top_height - o.drop_m))

    def _covered(self, centre_xy, radius, top_height) -> bool:
        """Whether something stands above the top inside its circle (then it is a slice of a taller object); only
        candidates can, as the top itself is one."""
        inside = self.candidates_within(centre_xy, max(radius - 0.001, 0.001))
        return int(np.sum(self.height[inside] > top_height + self.options.top_tolerance_m + 0.001)) >= MIN_COVER_POINTS

    def _coverage(self, patch: np.ndarray, centre_xy: np.ndarray, radius: float) -> float:
        """Share of the directions around the centre (coverage_bins sectors) in which the patch reaches the outer
        half of the top's radius."""
        offsets = self.xy[patch] - centre_xy
        outer = offsets[np.hypot(offsets[:, 0], offsets[:, 1]) >= 0.5 * radius]
        sectors = np.floor((np.arctan2(outer[:, 1], outer[:, 0]) + np.pi) / (2 * np.pi) * self.options.coverage_bins)
        return float(np.unique(np.clip(sectors, 0, self.options.coverage_bins - 1)).size / self.options.coverage_bins)


def find_tube_tops(depth_m: np.ndarray, intrinsics: Intrinsics, options: TubeTopOptions = TubeTopOptions(),
                   rack: RackDescription | None = None, rgb: np.ndarray | None = None,
                   cues: Cues | None = None, rack_pose: RackPose | None = None) -> list[TubeTop]:
    """Every tube top found in completed depth (metres), highest first. With a rack description the tops are
    searched over the rack's holes, and with the frame's cues (their mask and occlusion boundaries, the depth's
    size) also the silhouettes over the holes left empty; with the colour image (RGB uint8, the depth's size)
    each centre found in depth is checked against its rim. A known rack pose (e.g. the cell layout's, through the
    calibrated chain) places the rack instead of the search in depth. Refuses (TubeRefusal) when the depth is
    implausible or no tube is found standing above the support plane."""
    intrinsics.check_image(depth_m.shape)
    depth_m = check_plausible(depth_m)
    if cues is not None and (rack is not None or rack_pose is not None):
        # The glass is searched as silhouettes; its completed depth would only seed false tops above the caps.
        glass = cv2.dilate(cues.mask.astype(np.uint8), np.ones((GLASS_MARGIN_PX, GLASS_MARGIN_PX), np.uint8)) > 0
        depth_m = np.where(glass, 0.0, depth_m)
    cloud = depth_to_cloud(depth_m, intrinsics, options.voxel_m)
    points = np.asarray(cloud.points)
    pose = rack_pose
    if pose is None:
        plane = support_plane(cloud, options.plane_distance_m)
        if rack is not None:
            pose = locate_rack(points, rack, plane, 1.0 / _footprint_m(options, intrinsics, points) ** 2)
    if pose is not None:
        rack = pose.description
        plane = pose.plane
        options = replace(options, min_height_m=min(options.min_height_m, RACK_MIN_HEIGHT_M),
                          min_radius_m=rack.tube_radius_m[0] - RADIUS_SLACK_M,
                          max_radius_m=rack.tube_radius_m[1] + RADIUS_SLACK_M)
    search = _Search(points, plane, options, intrinsics)
    if not search.candidates.size and (cues is None or pose is None):
        raise TubeRefusal(_nothing_stands(options, pose))
    edges = edge_strength(rgb) if rgb is not None else None
    tops = []
    candidates = np.zeros(len(points), bool)
    candidates[search.candidates] = True
    # The seeds in the order the search takes them: highest first (ties: the lower index), skipping those removed.
    order = iter(search.candidates[np.lexsort((search.candidates, -search.height[search.candidates]))])
    for _ in range(options.max_seeds):
        seed = next((int(i) for i in order if candidates[i]), None)
        if seed is None:
            break
        top = search.top_at(seed, candidates)
        if top is not None and pose is not None:
            top = _over_a_hole(top, pose)
        if top is not None:
            if edges is not None:
                top = _checked_by_rim(top, edges, intrinsics, options)
            tops.append(top)
            candidates[search.candidates_within(top.centre_cam_m @ search.basis.T, top.radius_m + 0.004)] = False
        else:
            candidates[search.candidates_within(search.xy[seed], 0.002)] = False
        candidates[seed] = False
    if cues is not None and pose is not None:
        # A hole keeps its top from depth when that top is trustworthy; an untrustworthy one gives way to the
        # hole's silhouette.
        taken = {t.hole for t in tops if CONFIDENCE(t.score) >= options.min_confidence}
        seen = [TubeTop(found["centre_cam_m"], found["radius_m"], found["height_m"], pose.plane.normal,
                        found["score"], found["points"], found["hole"], score=found["score"],
                        height_sigma_m=found["height_sigma_m"])
                for found in silhouette_tops(cues.mask, cues.boundary_probability, intrinsics, pose, taken)]
        replaced = {t.hole for t in seen}
        tops = [t for t in tops if t.hole is None or t.hole not in replaced] + seen
        if not tops and not candidates.any():
            raise TubeRefusal(_nothing_stands(options, pose))
    return sorted((replace(t, confidence=CONFIDENCE(t.score)) for t in tops), key=lambda t: -t.height_m)


def _nothing_stands(options: TubeTopOptions, pose: RackPose | None) -> str:
    """The refusal when no point stands high enough above the support (and no silhouette was found)."""
    return (f"no tube visible: nothing stands more than {1000 * options.min_height_m:.0f} mm above the "
            f"{'rack top' if pose else 'support plane'}")


CONFIDENCE = load_confidence_map()
COLLINEAR_SINE = 1e-9  # a hull point whose edges turn by less than this (sine) is on an edge
MIN_PATCH_SPREAD = 0.3  # second over first singular value of a patch whose own plane is trusted
UNSEEN_ISOLATION = 0.5
MIN_COVER_POINTS = 3
TOP_PERCENTILE = 80  # of the highest layer's heights: an open rim's lip, not the inside seen through it
RACK_MIN_HEIGHT_M = 0.008  # a tube top stands at least this far above the rack's top
RADIUS_SLACK_M = 0.0015
GLASS_MARGIN_PX = 5  # the transparency mask's dilation left out of the depth search with silhouettes  # the fitted radius of a top may miss the rack's tube radii by this much


def _footprint_m(options: TubeTopOptions, intrinsics: Intrinsics, points: np.ndarray) -> float:
    """The spacing (m) of the thinned cloud at its median distance."""
    return max(options.voxel_m, float(np.median(points[:, 2])) / intrinsics.fx)


def _over_a_hole(top: TubeTop, pose: RackPose) -> TubeTop | None:
    """The top with its hole (row, col) when it stands over a hole of the rack's grid (within the tilt the hole
    allows, or one pitch beyond the grid's edge, since the grid may be placed a hole off), else None."""
    rack = pose.description
    local = (top.centre_cam_m - pose.T_cam_rack[:3, 3]) @ pose.T_cam_rack[:3, :2]
    grid = local / rack.pitch_m + np.array([(rack.cols - 1) / 2, (rack.rows - 1) / 2])
    node = np.round(grid)
    if np.any(node < -1) or node[0] > rack.cols or node[1] > rack.rows:
        return None
    reach = (rack.hole_radius_m - min(top.radius_m, rack.hole_radius_m) + RADIUS_SLACK_M
             + top.height_m * np.tan(np.radians(rack.max_tilt_deg)))
    if np.linalg.norm((grid - node) * rack.pitch_m) > reach:
        return None
    return replace(top, hole=(int(node[1]), int(node[0])))


def _checked_by_rim(top: TubeTop, edges: np.ndarray, intrinsics: Intrinsics, options: TubeTopOptions) -> TubeTop:
    """The top with its centre averaged with the colour (rim) estimate when the image shows a sharp rim, and its
    score scaled by how well the two estimates agree (halved when no sharp rim is seen)."""
    rim = rim_estimate(edges, intrinsics, top.centre_cam_m, top.normal_cam, top.radius_m)
    shift = float(np.linalg.norm(rim.centre_cam_m - top.centre_cam_m))
    if rim.sharpness < options.rim_min_sharpness:
        return replace(top, score=top.score * 0.5)
    agreement = float(np.exp(-0.5 * (shift / options.rim_agreement_m) ** 2))
    centre = 0.5 * (top.centre_cam_m + rim.centre_cam_m)
    return replace(top, centre_cam_m=centre, score=top.score * agreement, rim_shift_m=shift)


def grasp_target(tops: list[TubeTop], min_confidence: float = TubeTopOptions.min_confidence) -> TubeTop:
    """The highest tube top with at least min_confidence; refuses when there is none."""
    if not tops:
        raise TubeRefusal("no tube visible: no tube top was found above the support plane")
    confident = [t for t in tops if t.confidence >= min_confidence]
    if not confident:
        best = max(t.confidence for t in tops)
        raise TubeRefusal(f"no tube top is trustworthy: best confidence {best:.2f} < {min_confidence:.2f}")
    return max(confident, key=lambda t: t.height_m)
