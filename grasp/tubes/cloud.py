"""The completed depth as an open3d point cloud in the camera frame (OpenCV axes: x right, y down, z forward; m),
with the plausibility checks that make the tube finder refuse rather than guess, and the support plane."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import open3d as o3d

from calib.errors import CheckFailed
from grasp.depth.camera import Intrinsics


class TubeRefusal(CheckFailed):
    """No grasp point is given: no tube is visible, or the depth cannot be trusted. The message says why."""


MIN_DENSE_FRACTION = 0.8
PLAUSIBLE_RANGE_M = (0.1, 3.0)
MIN_SUPPORT_FRACTION = 0.15
RANSAC_STEP = 8  # RANSAC sees every 8th point of the thinned cloud
REFITS = 2


@dataclass(frozen=True)
class SupportPlane:
    """The dominant plane (table or rack top): unit normal toward the camera side and offset, n.p + d = height."""

    normal: np.ndarray
    offset: float

    def heights(self, points: np.ndarray) -> np.ndarray:
        """Signed distance (m) of N x 3 camera-frame points above the plane."""
        return points @ self.normal + self.offset


def check_plausible(depth_m: np.ndarray) -> np.ndarray:
    """Refuse completed depth that is mostly missing or outside a D435's indoor range; return it with the few
    pixels outside that range (a completion's stray values) set to 0."""
    finite = np.nan_to_num(depth_m, nan=0.0, posinf=0.0, neginf=0.0)
    valid = (finite > 0) & np.isfinite(depth_m)
    in_range = valid & (finite >= PLAUSIBLE_RANGE_M[0]) & (finite <= PLAUSIBLE_RANGE_M[1])
    if valid.mean() < MIN_DENSE_FRACTION:
        raise TubeRefusal(f"implausible completed depth: only {100 * valid.mean():.1f} % of the pixels have depth "
                          f"(completion should leave at least {100 * MIN_DENSE_FRACTION:.0f} %)")
    if in_range.mean() < MIN_DENSE_FRACTION:
        low, high = np.percentile(finite[valid], [1, 99])
        raise TubeRefusal(f"implausible completed depth: 1-99 % of it spans {low:.3f} to {high:.3f} m, and only "
                          f"{100 * in_range.mean():.1f} % lies within {PLAUSIBLE_RANGE_M[0]} to "
                          f"{PLAUSIBLE_RANGE_M[1]} m")
    return np.where(in_range, finite, 0.0).astype(np.float32)


def depth_to_cloud(depth_m: np.ndarray, intrinsics: Intrinsics, voxel_m: float) -> o3d.geometry.PointCloud:
    """Back-project the valid depth with open3d and thin it to one point per voxel_m cube."""
    depth = np.ascontiguousarray(np.nan_to_num(depth_m, nan=0.0, posinf=0.0), dtype=np.float32)
    camera = o3d.camera.PinholeCameraIntrinsic(intrinsics.width_px, intrinsics.height_px, intrinsics.fx,
                                               intrinsics.fy, intrinsics.cx, intrinsics.cy)
    cloud = o3d.geometry.PointCloud.create_from_depth_image(o3d.geometry.Image(depth), camera, depth_scale=1.0,
                                                            depth_trunc=PLAUSIBLE_RANGE_M[1])
    return cloud.voxel_down_sample(voxel_m) if voxel_m > 0 else cloud


def fit_plane(points: np.ndarray, towards: np.ndarray) -> SupportPlane:
    """Least-squares plane through N x 3 points (m), its normal turned to the side of `towards`."""
    centre = points.mean(axis=0)
    centred = points - centre
    normal = np.linalg.eigh(centred.T @ centred)[1][:, 0]  # the direction of least spread
    if normal @ towards < 0:
        normal = -normal
    return SupportPlane(normal, float(-normal @ centre))


def support_plane(cloud: o3d.geometry.PointCloud, distance_m: float) -> SupportPlane:
    """The dominant plane, oriented so the camera is above it: RANSAC (seeded, so repeatable) on every
    RANSAC_STEP-th point, then refitted by least squares to all the points within distance_m of it, REFITS times
    (which lands on the same plane whichever points RANSAC saw)."""
    o3d.utility.random.seed(0)
    sample = cloud.uniform_down_sample(RANSAC_STEP) if len(cloud.points) >= 100 * RANSAC_STEP else cloud
    model, _ = sample.segment_plane(distance_threshold=distance_m, ransac_n=3, num_iterations=1000)
    normal = np.asarray(model[:3], dtype=float)
    plane = SupportPlane(normal / np.linalg.norm(normal), float(model[3]) / np.linalg.norm(normal))
    points = np.asarray(cloud.points)
    inliers = np.abs(plane.heights(points)) <= distance_m
    for _ in range(REFITS):
        plane = fit_plane(points[inliers], plane.normal)
        inliers = np.abs(plane.heights(points)) <= distance_m
    if inliers.sum() < MIN_SUPPORT_FRACTION * len(points):
        raise TubeRefusal(f"implausible completed depth: no support plane (the largest plane holds only "
                          f"{100 * inliers.sum() / max(1, len(points)):.1f} % of the points)")
    return plane if plane.offset >= 0 else SupportPlane(-plane.normal, -plane.offset)
