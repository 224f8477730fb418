"""Ground truth of a photoreal scene by ray casting its meshes (open3d's Embree ray caster), one ray through each
pixel centre of the pinhole camera:

- opaque depth: z-depth (m) of the first surface, the glass included (ClearGrasp's "opaque" depth: the scene as if
  the glass were painted), NaN where the ray leaves the scene;
- normals of that surface in ClearGrasp's camera frame (x right, y up, z toward the camera), facing the camera;
- the transparent mask: glass or liquid first;
- the background depth: the first opaque surface with the glass and liquid removed (what a D435 sees through it);
- the tube tops in the camera frame, with how many pixels of each top are seen.
The D435's raw depth is then made by the project's sensor model (sim.tube_scenes.sensor_depth). scene_truth gives a
rack scene's ground truth in the world frame, the same for all its views.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib.transforms import invert
from grasp.depth.camera import Intrinsics
from sim.photoreal.scene import GLASS, LIQUID, PhotorealScene

TOP_BAND_M = 0.0015  # pixels within this distance below a tube's top plane count as its top


@dataclass(frozen=True)
class RayHits:
    """Per-pixel first hits: z-depth (m, inf = none), part index (-1 = none), camera-frame point (m) and normal
    (OpenCV camera axes, facing the camera). Fields named as sim.tube_scenes.Hits so its sensor model applies:
    `tube` is >= 0 on transparent surfaces."""

    depth: np.ndarray
    part: np.ndarray
    tube: np.ndarray
    point: np.ndarray
    normal: np.ndarray


def _pixel_rays(intrinsics: Intrinsics) -> np.ndarray:
    """Camera-frame ray directions with unit z (H x W x 3)."""
    u, v = np.meshgrid(np.arange(intrinsics.width_px), np.arange(intrinsics.height_px))
    return np.stack([(u - intrinsics.cx) / intrinsics.fx, (v - intrinsics.cy) / intrinsics.fy,
                     np.ones(u.shape)], -1)


def cast(scene: PhotorealScene, intrinsics: Intrinsics, with_transparent: bool = True) -> RayHits:
    """Ray-cast the scene's parts (without glass and liquid when with_transparent is False)."""
    import open3d as o3d

    T_cam_world = invert(scene.T_world_cam)
    raycaster = o3d.t.geometry.RaycastingScene()
    ids = {}
    for index, part in enumerate(scene.parts):
        if not with_transparent and part.role in (GLASS, LIQUID):
            continue
        vertices = part.mesh.vertices @ T_cam_world[:3, :3].T + T_cam_world[:3, 3]
        geometry_id = raycaster.add_triangles(o3d.core.Tensor(vertices.astype(np.float32)),
                                              o3d.core.Tensor(part.mesh.faces.astype(np.uint32)))
        ids[geometry_id] = index
    rays_z1 = _pixel_rays(intrinsics)
    length = np.linalg.norm(rays_z1, axis=-1, keepdims=True)
    directions = rays_z1 / length
    rays = np.concatenate([np.zeros_like(directions), directions], -1).astype(np.float32)
    answer = raycaster.cast_rays(o3d.core.Tensor(rays))
    t_hit = answer["t_hit"].numpy()
    geometry = answer["geometry_ids"].numpy().astype(np.int64)
    normals = answer["primitive_normals"].numpy().astype(float)
    hit = np.isfinite(t_hit)
    lookup = np.full(max(ids, default=0) + 2, -1)
    for geometry_id, index in ids.items():
        lookup[geometry_id] = index
    part = np.where(hit, lookup[np.where(hit, geometry, -1)], -1)
    depth = np.where(hit, t_hit / length[..., 0], np.inf)
    facing = np.sign(np.einsum("ijk,ijk->ij", normals, directions))
    normals = -normals * np.where(facing == 0, 1, facing)[..., None]
    transparent = np.array([p.role in (GLASS, LIQUID) for p in scene.parts] + [False])
    tube = np.where(transparent[part], np.maximum(np.array([p.tube for p in scene.parts] + [-1])[part], 0), -1)
    point = rays_z1 * np.where(hit, depth, 0.0)[..., None]
    return RayHits(depth, part, tube, point, np.where(hit[..., None], normals, 0.0))


def cleargrasp_normals(hits: RayHits) -> np.ndarray:
    """Normals in ClearGrasp's camera frame (x right, y up, z toward the camera), float32."""
    return (hits.normal * np.array([1.0, -1.0, -1.0])).astype(np.float32)


def matrix_record(T: np.ndarray) -> list[list[float]]:
    """A 4x4 transform as nested lists rounded to 1e-9 (for the YAML records)."""
    return [[round(float(v), 9) for v in row] for row in T]


def vector_record(v: np.ndarray) -> list[float]:
    """A vector as a list rounded to 1e-6 (metres: a micrometre)."""
    return [round(float(x), 6) for x in v]


def tube_truth(scene: PhotorealScene, hits: RayHits) -> list[dict]:
    """Each tube in the camera frame: top centre (m), axis (unit, up), top radius (m), length (m), hole, capped,
    liquid, and the number of pixels of its top seen (first hit on that tube within TOP_BAND_M of the top)."""
    T_cam_world = invert(scene.T_world_cam)
    part_tube = np.array([p.tube for p in scene.parts] + [-1])[hits.part]
    entries = []
    for index, tube in enumerate(scene.tubes):
        centre = T_cam_world[:3, :3] @ tube.top_centre + T_cam_world[:3, 3]
        axis = T_cam_world[:3, :3] @ tube.axis
        below_top = (centre - hits.point) @ axis
        seen = (part_tube == index) & (below_top >= -1e-4) & (below_top <= TOP_BAND_M)
        entries.append({"top_centre_cam_m": vector_record(centre),
                        "axis_cam": vector_record(axis), "radius_m": round(tube.radius, 6),
                        "length_m": round(tube.length, 6), "hole": list(tube.hole), "capped": tube.capped,
                        "liquid": tube.liquid, "visible_top_px": int(seen.sum())})
    return entries


def rack_truth(scene: PhotorealScene) -> dict | None:
    """The rack in the camera frame (T_cam_rack and its grid), or None in a glassware scene."""
    if scene.rack is None:
        return None
    rack = scene.rack
    T_cam_rack = invert(scene.T_world_cam) @ rack.T_world_rack
    return {"T_cam_rack": matrix_record(T_cam_rack), "pitch_m": round(rack.pitch, 6),
            "rows": rack.rows, "cols": rack.cols, "hole_radius_m": round(rack.hole_radius, 6),
            "height_m": round(rack.height, 6)}


def scene_truth(scene: PhotorealScene) -> dict:
    """A rack scene in the world frame (z up, the table at z = 0; the robot base frame of the cell):
    `rack` in the schema of a layout file's rack (grasp.pick.layout: T_base_rack places the centre of the top face,
    size_m, depth_m of the holes, rows, cols, pitch_m, hole_radius_m, tube_radius_range_m), `tubes` (each with its
    hole [row, col], top_centre_m (the visible top: the rim plane, or a cap's top), foot_m (the bottom of its
    glass on the axis), unit axis, radius_m of the glass body, top_radius_m, length_m, capped, liquid) and the
    `empty_holes` [row, col]."""
    rack = scene.rack
    layout = {"T_base_rack": matrix_record(rack.T_world_rack), "size_m": vector_record(rack.size),
              "depth_m": round(rack.hole_depth, 6), "rows": rack.rows, "cols": rack.cols,
              "pitch_m": round(rack.pitch, 6), "hole_radius_m": round(rack.hole_radius, 6),
              "tube_radius_range_m": vector_record(rack.tube_radius_range)}
    tubes = [{"hole": list(tube.hole), "top_centre_m": vector_record(tube.top_centre),
              "foot_m": vector_record(tube.foot), "axis": vector_record(tube.axis),
              "radius_m": round(tube.body_radius, 6), "top_radius_m": round(tube.radius, 6),
              "length_m": round(tube.length, 6), "capped": tube.capped, "liquid": tube.liquid}
             for tube in scene.tubes]
    taken = {tube.hole for tube in scene.tubes}
    empty = [[r, c] for r in range(rack.rows) for c in range(rack.cols) if (r, c) not in taken]
    return {"rack": layout, "tubes": tubes, "empty_holes": empty}
