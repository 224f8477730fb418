"""Synthetic scenes of a rack of glass test tubes on a table, seen by the cell's D435i, in ClearGrasp's layout.

A scene is ray-cast analytically: the table (plane z = 0 of the world), a rack (a box on the table) and vertical
tubes standing in it (cylinders closed at the top by a flush transparent cap, so a tube top is a disk). The
camera looks down at the rack from poses like the eye-in-hand camera's (0.28-0.5 m away, 5-35 deg from vertical).

Each scene gives the ground truth (depth of the opaque scene, normals, transparent mask, occlusion/contact
outlines, the tube tops in the camera frame) and what a D435 would measure:
- on the glass: no depth on the steep walls, the depth of the background seen through the tube, a few noisy
  surface returns, and noisy silhouettes;
- elsewhere: depth noise growing with z^2 (1 mm quantisation), random dropout blobs and speckle, flying or missing
  pixels at depth edges, and the stereo shadow (no depth) beside near objects.
The colour image shows the glass as a refracted, darkened view of the background with bright Fresnel rims and
specular streaks, so colour edges mark the tubes. Everything is deterministic from (seed, scene index).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from calib.errors import InputError
from calib.files import atomic_write_text, dump_yaml, load_mapping, write_file_set
from calib.transforms import invert
from grasp.depth.boundaries import outline_labels
from grasp.depth.camera import Intrinsics, cleargrasp_intrinsics_text
from grasp.depth.dataset import (INTRINSICS_FILE, MASK_SUFFIX, NORMALS_SUFFIX, OUTLINES_SUFFIX, RAW_DEPTH_SUFFIX,
                                 RGB_SUFFIXES, TRUE_DEPTH_SUFFIX, TUBES_SUFFIX)
from grasp.depth.images import exr_bytes, jpeg_bytes, read_mask, rgb_png_bytes
from sim import raycast
from sim.camera_model import d435i_color_camera
from sim.raycast import (RACK, TABLE, TUBE_SIDE, TUBE_TOP, Hits, Look, box_hit, camera_rays, cylinder_hit, disk_hit,
                         keep_nearer, plane_hit, render_rgb, sensor_depth)
from sim.handeye_cell import look_at_camera_pose

DEFAULT_SEED = 20261215


@dataclass(frozen=True)
class Tube:
    """A vertical tube in the world frame: axis at (x, y) m, outer radius (m), top height above the table (m)."""

    x: float
    y: float
    radius: float
    top: float


@dataclass(frozen=True)
class TubeScene:
    """The geometry of one scene: rack box (centre x, y, half sizes, height, yaw; m, rad), tubes, camera pose,
    colours and lighting."""

    rack_centre: tuple[float, float]
    rack_half_size: tuple[float, float]
    rack_height: float
    rack_yaw: float
    tubes: tuple[Tube, ...]
    T_world_cam: np.ndarray
    table_colour: np.ndarray
    rack_colour: np.ndarray
    light_dir: np.ndarray
    texture_phase: np.ndarray

    @property
    def look(self) -> Look:
        """The scene's colours and lighting for the shading of sim.raycast."""
        return Look(self.table_colour, self.rack_colour, self.light_dir, self.texture_phase)


def camera_intrinsics(size_px: tuple[int, int] = (640, 480)) -> Intrinsics:
    """The cell's D435i colour intrinsics (rectified pinhole), scaled to size_px = (width, height)."""
    K = d435i_color_camera().K
    return Intrinsics(K[0, 0], K[1, 1], K[0, 2], K[1, 2], 640, 480).scaled(*size_px)


def draw_scene(rng: np.random.Generator) -> TubeScene:
    """Draw a random rack of tubes and a camera pose looking at it."""
    rows, cols = int(rng.integers(1, 4)), int(rng.integers(3, 7))
    pitch = rng.uniform(0.022, 0.027)
    rack_height = rng.uniform(0.04, 0.07)
    yaw = rng.uniform(-np.pi, np.pi)
    centre = rng.uniform(-0.03, 0.03, 2)
    R = Rotation.from_rotvec([0, 0, yaw]).as_matrix()[:2, :2]
    tubes = []
    for i in range(rows):
        for j in range(cols):
            if rng.random() < 0.25:
                continue
            local = np.array([(j - (cols - 1) / 2) * pitch, (i - (rows - 1) / 2) * pitch])
            x, y = centre + R @ local
            tubes.append(Tube(float(x), float(y), float(rng.uniform(0.0065, 0.0085)),
                              float(rack_height + rng.uniform(0.03, 0.08))))
    if not tubes:
        tubes.append(Tube(float(centre[0]), float(centre[1]), 0.0075, float(rack_height + 0.05)))
    half = (cols * pitch / 2 + 0.01, rows * pitch / 2 + 0.01)
    distance = rng.uniform(0.28, 0.50)
    tilt, azimuth = np.radians(rng.uniform(5, 35)), rng.uniform(-np.pi, np.pi)
    target = np.array([*centre, rack_height + 0.03]) + rng.normal(0, 0.01, 3)
    eye = target + distance * np.array([np.sin(tilt) * np.cos(azimuth), np.sin(tilt) * np.sin(azimuth), np.cos(tilt)])
    T_world_cam = look_at_camera_pose(eye, target, rng.uniform(-np.pi, np.pi))
    light = np.array([rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), 1.0])
    return TubeScene((float(centre[0]), float(centre[1])), half, float(rack_height), float(yaw), tuple(tubes),
                     T_world_cam, rng.uniform(120, 220, 3), rng.uniform(20, 230, 3), light / np.linalg.norm(light),
                     rng.uniform(0, 2 * np.pi, 4))


def render_hits(scene: TubeScene, intrinsics: Intrinsics, with_tubes: bool = True) -> Hits:
    """Ray-cast the scene: the first hit of every pixel (the tubes left out when with_tubes is False)."""
    origin, d = camera_rays(scene.T_world_cam, intrinsics)
    shape = d.shape[:2]
    best = Hits.empty(shape)
    keep_nearer(best, plane_hit(origin, d, 0.0), TABLE, np.array([0.0, 0.0, 1.0]), -1, origin, d)
    R = Rotation.from_rotvec([0, 0, scene.rack_yaw]).as_matrix()
    centre = np.array([*scene.rack_centre, scene.rack_height / 2])
    half = np.array([*scene.rack_half_size, scene.rack_height / 2])
    t_box, n_box = box_hit(R, centre, half, origin, d)
    keep_nearer(best, t_box, RACK, n_box, -1, origin, d)
    if not with_tubes:
        return best
    for index, tube in enumerate(scene.tubes):
        o_local = origin - np.array([tube.x, tube.y, 0.0])
        t_side, radial = cylinder_hit(o_local, d, tube.radius, scene.rack_height, tube.top)
        keep_nearer(best, t_side, TUBE_SIDE, radial, index, origin, d)
        t_top = disk_hit(o_local, d, tube.top, tube.radius)
        keep_nearer(best, t_top, TUBE_TOP, np.array([0.0, 0.0, 1.0]), index, origin, d)
    return best


def camera_normals(scene: TubeScene, world_normals: np.ndarray) -> np.ndarray:
    """World normals in ClearGrasp's camera frame (x right, y up, z toward the camera)."""
    return raycast.camera_normals(scene.T_world_cam, world_normals)


def tube_truth(scene: TubeScene, hits: Hits) -> list[dict]:
    """The tubes in the camera frame (OpenCV axes): top centre (m), radius (m), top height above the table (m),
    and how many pixels of the top disk are visible."""
    T_cam_world = invert(scene.T_world_cam)
    entries = []
    for index, tube in enumerate(scene.tubes):
        centre_cam = T_cam_world @ np.array([tube.x, tube.y, tube.top, 1.0])
        top_px = int(np.sum((hits.tube == index) & (hits.kind == TUBE_TOP)))
        entries.append({"top_centre_cam_m": [round(float(v), 6) for v in centre_cam[:3]],
                        "radius_m": round(tube.radius, 6), "top_height_m": round(tube.top, 6),
                        "visible_top_px": top_px})
    return entries


def write_scene(out_dir: Path, index: int, seed: int, size_px=(640, 480)) -> str:
    """Render scene `index` of `seed` and write its ClearGrasp-layout files into out_dir as one set
    (calib.files.write_file_set, P-tubes.yaml renamed last); returns the prefix."""
    rng = np.random.default_rng([seed, index])
    intrinsics = camera_intrinsics(size_px)
    scene = draw_scene(rng)
    hits = render_hits(scene, intrinsics)
    background = render_hits(scene, intrinsics, with_tubes=False)
    normals = camera_normals(scene, hits.normal)
    truth_depth = np.where(np.isfinite(hits.depth), hits.depth, np.nan).astype(np.float32)
    mask = hits.tube >= 0
    prefix = scene_prefix(index)
    outline_width_px = 3 if size_px[0] >= 480 else 1  # about 4 px wide at 640x480, 2 px below
    record = {"seed": seed, "index": index, "tubes": tube_truth(scene, hits),
              "T_world_cam": [[round(float(v), 9) for v in row] for row in scene.T_world_cam]}
    write_file_set({
        out_dir / (prefix + RGB_SUFFIXES[0]): jpeg_bytes(render_rgb(scene.look, scene.T_world_cam, hits, background,
                                                                    normals, intrinsics, rng)),
        out_dir / (prefix + RAW_DEPTH_SUFFIX): exr_bytes(sensor_depth(hits, background, normals, intrinsics, rng)),
        out_dir / (prefix + TRUE_DEPTH_SUFFIX): exr_bytes(truth_depth),
        out_dir / (prefix + NORMALS_SUFFIX): exr_bytes(normals),
        out_dir / (prefix + MASK_SUFFIX): rgb_png_bytes((mask * 255).astype(np.uint8)),
        out_dir / (prefix + OUTLINES_SUFFIX): rgb_png_bytes(outline_labels(truth_depth, normals, outline_width_px)),
        out_dir / (prefix + TUBES_SUFFIX): dump_yaml(record).encode("utf-8"),
    })
    return prefix


def scene_prefix(index: int) -> str:
    """The file prefix of scene `index`."""
    return f"{index:09d}"


def pending_scenes(out_dir: Path, count: int, seed: int, size_px) -> list[int]:
    """Indices below `count` whose scene is not in out_dir yet (no P-tubes.yaml). InputError when a scene there is
    of another seed or image size: the folder holds (part of) another data set."""
    for tubes in sorted(out_dir.glob("*" + TUBES_SUFFIX)):
        seed_there = load_mapping(tubes, "scene record").get("seed")
        height, width = read_mask(tubes.with_name(tubes.name.removesuffix(TUBES_SUFFIX) + MASK_SUFFIX)).shape
        if seed_there != seed or (width, height) != tuple(size_px):
            raise InputError(f"--out: holds scenes of another data set ({tubes.name}: seed {seed_there}, "
                             f"{width}x{height} px); give --force to overwrite it", out_dir)
    return [index for index in range(count) if not (out_dir / (scene_prefix(index) + TUBES_SUFFIX)).exists()]


def generate_tube_scenes(out_dir, count: int, seed: int = DEFAULT_SEED, size_px=(640, 480),
                         resume: bool = True) -> list[str]:
    """Write `count` scenes (deterministic from seed) into out_dir, then camera_intrinsics.yaml, which marks the set
    complete; returns the prefixes written now. With resume the scenes already there are kept (an interrupted run
    goes on where it stopped; InputError when they belong to another seed or size, see pending_scenes); without,
    every scene is written again."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    todo = pending_scenes(out_dir, count, seed, size_px) if resume else range(count)
    (out_dir / INTRINSICS_FILE).unlink(missing_ok=True)  # the set is incomplete until its scenes are all there
    written = [write_scene(out_dir, index, seed, size_px) for index in todo]
    atomic_write_text(out_dir / INTRINSICS_FILE, cleargrasp_intrinsics_text(camera_intrinsics(size_px), "D435i"))
    return written
