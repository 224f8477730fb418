"""Tube tops in completed depth: the highest points above the support plane and the points in the same plane
near them; the centre of that plane is the grasp point in the camera frame.

Search: the points standing more than min_height_m above the support plane are candidates. Repeatedly, the
highest candidate seeds a top: the candidates within max_radius_m (measured in the support plane) and within
top_tolerance_m of the highest layer form its patch. A patch is a tube top when it is flat and parallel to the
support (plane fit), round (circle fit to its outline, radius in [min_radius_m, max_radius_m]) and stands alone
(the ring just outside it is at least drop_m lower). Accepted or not, the seed's column is then removed and the
search goes on. Confidence in [0, 1] is the product of coverage (points found / expected for the disk), flatness
and isolation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull, QhullError, cKDTree

from grasp.depth.camera import Intrinsics
from grasp.tubes.cloud import TubeRefusal, check_plausible, depth_to_cloud, support_plane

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
    min_isolation: float = 0.8
    min_confidence: float = 0.5
    max_seeds: int = 400


@dataclass(frozen=True)
class TubeTop:
    """A tube top: centre (camera frame, OpenCV axes, m), radius (m), height above the support plane (m),
    top-plane normal (camera frame, toward the camera side), confidence in [0, 1], and its point count."""

    centre_cam_m: np.ndarray
    radius_m: float
    height_m: float
    normal_cam: np.ndarray
    confidence: float
    points: int

    def as_dict(self) -> dict:
        """Plain numbers for YAML/JSON (metres)."""
        return {"centre_cam_m": [round(float(v), 5) for v in self.centre_cam_m], "radius_m": round(self.radius_m, 5),
                "height_m": round(self.height_m, 5), "normal_cam": [round(float(v), 4) for v in self.normal_cam],
                "confidence": round(self.confidence, 3), "points": self.points}


def fit_circle(points_2d: np.ndarray) -> tuple[np.ndarray, float, float]:
    """Least-squares (Kasa) circle through 2-D points: centre, radius, RMS radial residual (same units)."""
    A = np.column_stack([2 * points_2d, np.ones(len(points_2d))])
    b = np.sum(points_2d ** 2, axis=1)
    solution, *_ = np.linalg.lstsq(A, b, rcond=None)
    centre = solution[:2]
    radius = float(np.sqrt(max(solution[2] + centre @ centre, 0.0)))
    residual = float(np.sqrt(np.mean((np.linalg.norm(points_2d - centre, axis=1) - radius) ** 2)))
    return centre, radius, residual


def _plane_basis(normal: np.ndarray) -> np.ndarray:
    """Two unit vectors spanning the plane orthogonal to normal (2 x 3)."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(normal, helper)
    e1 /= np.linalg.norm(e1)
    return np.stack([e1, np.cross(normal, e1)])


class _Search:
    """The state of one search: the cloud in support-plane coordinates (2-D position, height)."""

    def __init__(self, points, plane, options: TubeTopOptions, intrinsics: Intrinsics):
        """Index the N x 3 camera-frame points (m) in the coordinates of the support plane."""
        self.points, self.plane, self.options, self.intrinsics = points, plane, options, intrinsics
        self.basis = _plane_basis(plane.normal)
        self.xy = points @ self.basis.T
        self.height = plane.heights(points)
        self.tree = cKDTree(self.xy)

    def within(self, centre_xy, radius: float) -> np.ndarray:
        """Indices of the points within radius (m, in the support plane) of centre_xy."""
        return np.asarray(self.tree.query_ball_point(centre_xy, radius), dtype=int)

    def top_at(self, seed: int, candidates: np.ndarray) -> TubeTop | None:
        """The tube top seeded by point `seed`, or None when its patch is not a tube top."""
        o = self.options
        near = self.within(self.xy[seed], o.max_radius_m)
        near = near[candidates[near]]
        layer = near[self.height[near] >= self.height[seed] - 2 * o.top_tolerance_m]
        if layer.size < o.min_points:
            return None
        top_height = float(np.median(self.height[layer]))
        patch = near[np.abs(self.height[near] - top_height) <= o.top_tolerance_m]
        if patch.size < o.min_points:
            return None
        centre_xy, radius, roundness, flat_rms, normal = self._shape(patch)
        if centre_xy is None or not o.min_radius_m <= radius <= o.max_radius_m or roundness > o.max_roundness:
            return None
        tilt = np.degrees(np.arccos(min(1.0, abs(normal @ self.plane.normal))))
        if tilt > o.max_tilt_deg:
            return None
        isolation = self._isolation(centre_xy, radius, top_height)
        if isolation is None:
            return None
        centre = centre_xy @ self.basis + (top_height - self.plane.offset) * self.plane.normal
        coverage = min(1.0, patch.size / self._expected_points(radius, centre[2]))
        confidence = coverage * isolation * max(0.0, 1.0 - flat_rms / o.top_tolerance_m)
        return TubeTop(centre, radius, top_height, normal if normal @ self.plane.normal > 0 else -normal,
                       float(confidence), int(patch.size))

    def _shape(self, patch: np.ndarray):
        """Circle of the patch outline (support-plane coordinates), its RMS residual relative to the radius, the
        flatness RMS (m) and the patch-plane normal."""
        pts = self.points[patch]
        centred = pts - pts.mean(axis=0)
        normal = np.linalg.svd(centred, full_matrices=False)[2][2]
        flat_rms = float(np.sqrt(np.mean((centred @ normal) ** 2)))
        xy = self.xy[patch]
        try:
            outline = xy[ConvexHull(xy).vertices]
        except QhullError:
            return None, 0.0, 1.0, flat_rms, normal
        if len(outline) < 5:
            return None, 0.0, 1.0, flat_rms, normal
        centre, radius, residual = fit_circle(outline)
        return centre, radius, residual / max(radius, 1e-9), flat_rms, normal

    def _isolation(self, centre_xy, radius, top_height) -> float | None:
        """Fraction of the ring just outside the top that is at least drop_m lower; None if the ring is unseen."""
        o = self.options
        disk = self.within(centre_xy, radius + 0.006)
        ring = disk[np.sum((self.xy[disk] - centre_xy) ** 2, axis=1) >= (radius + 0.002) ** 2]
        if ring.size < o.min_points:
            return None
        lower = float(np.mean(self.height[ring] < top_height - o.drop_m))
        return lower if lower >= o.min_isolation else None

    def _expected_points(self, radius, z) -> float:
        """Points a fully seen disk of `radius` at depth z gives after voxel thinning."""
        footprint = max(self.options.voxel_m, z / self.intrinsics.fx)
        return np.pi * radius ** 2 / footprint ** 2


def find_tube_tops(depth_m: np.ndarray, intrinsics: Intrinsics,
                   options: TubeTopOptions = TubeTopOptions()) -> list[TubeTop]:
    """Every tube top found in completed depth (metres), highest first. Refuses (TubeRefusal) when the depth is
    implausible or no tube stands above the support plane."""
    intrinsics.check_image(depth_m.shape)
    check_plausible(depth_m)
    cloud = depth_to_cloud(depth_m, intrinsics, options.voxel_m)
    plane = support_plane(cloud, options.plane_distance_m)
    search = _Search(np.asarray(cloud.points), plane, options, intrinsics)
    candidates = search.height > options.min_height_m
    if not candidates.any():
        raise TubeRefusal(f"no tube visible: nothing stands more than {1000 * options.min_height_m:.0f} mm above "
                          f"the support plane")
    tops = []
    for _ in range(options.max_seeds):
        if not candidates.any():
            break
        seed = int(np.flatnonzero(candidates)[np.argmax(search.height[candidates])])
        top = search.top_at(seed, candidates)
        if top is not None:
            tops.append(top)
            candidates[search.within(top.centre_cam_m @ search.basis.T, top.radius_m + 0.004)] = False
        else:
            candidates[search.within(search.xy[seed], 0.002)] = False
        candidates[seed] = False
    return sorted(tops, key=lambda t: -t.height_m)


def grasp_target(tops: list[TubeTop], min_confidence: float = TubeTopOptions.min_confidence) -> TubeTop:
    """The highest tube top with at least min_confidence; refuses when there is none."""
    if not tops:
        raise TubeRefusal("no tube visible: no tube top was found above the support plane")
    confident = [t for t in tops if t.confidence >= min_confidence]
    if not confident:
        best = max(t.confidence for t in tops)
        raise TubeRefusal(f"no tube top is trustworthy: best confidence {best:.2f} < {min_confidence:.2f}")
    return max(confident, key=lambda t: t.height_m)
