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

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from calib.files import atomic_write_text, dump_yaml
from calib.transforms import invert
from grasp.depth.boundaries import depth_jumps, outline_labels
from grasp.depth.camera import Intrinsics, cleargrasp_intrinsics_text
from grasp.depth.dataset import (INTRINSICS_FILE, MASK_SUFFIX, NORMALS_SUFFIX, OUTLINES_SUFFIX, RAW_DEPTH_SUFFIX,
                                 RGB_SUFFIXES, TRUE_DEPTH_SUFFIX, TUBES_SUFFIX)
from grasp.depth.images import write_exr, write_jpeg, write_png
from sim.camera_model import d435i_color_camera
from sim.handeye_cell import look_at_camera_pose

DEFAULT_SEED = 20261215
STEREO_BASELINE_M = 0.050  # D435 depth imagers; the shadow is in pixels of the colour-aligned depth
SENSOR_NOISE_M_PER_M2 = 0.0025  # depth noise sigma ~ 2.5 mm at 1 m, ~0.6 mm at 0.5 m
TABLE, RACK, TUBE_SIDE, TUBE_TOP = 1, 2, 3, 4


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


@dataclass(frozen=True)
class Hits:
    """The first surface each pixel's ray meets: z-depth (m, inf = none), surface kind, tube index (-1 = none),
    world point and world normal."""

    depth: np.ndarray
    kind: np.ndarray
    tube: np.ndarray
    point: np.ndarray
    normal: np.ndarray


def _camera_rays(scene: TubeScene, intrinsics: Intrinsics):
    """World origin and per-pixel world directions scaled so that the ray parameter is the z-depth (m)."""
    u, v = np.meshgrid(np.arange(intrinsics.width_px), np.arange(intrinsics.height_px))
    rays = np.stack([(u - intrinsics.cx) / intrinsics.fx, (v - intrinsics.cy) / intrinsics.fy, np.ones(u.shape)], -1)
    return scene.T_world_cam[:3, 3], rays @ scene.T_world_cam[:3, :3].T


def _keep_nearer(best: Hits, t, kind: int, normal, tube=-1, origin=None, directions=None) -> Hits:
    """Merge a candidate hit (t per pixel, inf = miss) into the nearest-so-far."""
    nearer = t < best.depth
    depth = np.where(nearer, t, best.depth)
    kinds = np.where(nearer, kind, best.kind)
    tubes = np.where(nearer, tube, best.tube)
    normals = np.where(nearer[..., None], normal, best.normal)
    points = np.where(nearer[..., None], origin + t[..., None] * directions, best.point)
    return Hits(depth, kinds, tubes, points, normals)


def _box_hit(scene: TubeScene, origin, directions):
    """Ray parameter and world normal of the rack box (axis-aligned in the rack's yawed frame)."""
    R = Rotation.from_rotvec([0, 0, scene.rack_yaw]).as_matrix()
    centre = np.array([*scene.rack_centre, scene.rack_height / 2])
    half = np.array([*scene.rack_half_size, scene.rack_height / 2])
    o = R.T @ (origin - centre)
    d = directions @ R
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (-half - o) / d, (half - o) / d
    t_near = np.minimum(t1, t2)
    t_enter = t_near.max(axis=-1)
    t_exit = np.maximum(t1, t2).min(axis=-1)
    hit = (t_enter <= t_exit) & (t_enter > 0)
    axis = t_near.argmax(axis=-1)
    local_normal = np.zeros(directions.shape)
    np.put_along_axis(local_normal, axis[..., None], -np.sign(np.take_along_axis(d, axis[..., None], -1)), -1)
    return np.where(hit, t_enter, np.inf), local_normal @ R.T


def render_hits(scene: TubeScene, intrinsics: Intrinsics, with_tubes: bool = True) -> Hits:
    """Ray-cast the scene: the first hit of every pixel (the tubes left out when with_tubes is False)."""
    origin, d = _camera_rays(scene, intrinsics)
    shape = d.shape[:2]
    best = Hits(np.full(shape, np.inf), np.zeros(shape, int), np.full(shape, -1), np.zeros(d.shape), np.zeros(d.shape))
    with np.errstate(divide="ignore", invalid="ignore"):
        t_table = np.where(d[..., 2] < 0, -origin[2] / d[..., 2], np.inf)
    best = _keep_nearer(best, t_table, TABLE, np.array([0.0, 0.0, 1.0]), -1, origin, d)
    t_box, n_box = _box_hit(scene, origin, d)
    best = _keep_nearer(best, t_box, RACK, n_box, -1, origin, d)
    if not with_tubes:
        return best
    for index, tube in enumerate(scene.tubes):
        rel = origin[:2] - np.array([tube.x, tube.y])
        a = d[..., 0] ** 2 + d[..., 1] ** 2
        b = 2 * (rel[0] * d[..., 0] + rel[1] * d[..., 1])
        c = rel @ rel - tube.radius ** 2
        disc = b * b - 4 * a * c
        with np.errstate(invalid="ignore", divide="ignore"):
            t_side = (-b - np.sqrt(disc)) / (2 * a)
        z_side = origin[2] + t_side * d[..., 2]
        side_ok = (disc > 0) & (t_side > 0) & (z_side >= scene.rack_height) & (z_side <= tube.top)
        point = origin + t_side[..., None] * d
        radial = np.concatenate([(point[..., :2] - [tube.x, tube.y]) / tube.radius, np.zeros(shape + (1,))], -1)
        best = _keep_nearer(best, np.where(side_ok, t_side, np.inf), TUBE_SIDE, radial, index, origin, d)
        with np.errstate(divide="ignore", invalid="ignore"):
            t_top = (tube.top - origin[2]) / d[..., 2]
        top_xy = origin[:2] + t_top[..., None] * d[..., :2]
        top_ok = (t_top > 0) & (np.sum((top_xy - [tube.x, tube.y]) ** 2, -1) <= tube.radius ** 2)
        best = _keep_nearer(best, np.where(top_ok, t_top, np.inf), TUBE_TOP, np.array([0.0, 0.0, 1.0]), index,
                            origin, d)
    return best


def camera_normals(scene: TubeScene, world_normals: np.ndarray) -> np.ndarray:
    """World normals in ClearGrasp's camera frame (x right, y up, z toward the camera)."""
    n_cv = world_normals @ scene.T_world_cam[:3, :3]
    return (n_cv * np.array([1.0, -1.0, -1.0])).astype(np.float32)


def _smooth_field(rng, shape, sigma_px: float) -> np.ndarray:
    """A spatially correlated random field with values spread uniformly in [0, 1]."""
    field = cv2.GaussianBlur(rng.standard_normal(shape).astype(np.float32), (0, 0), sigma_px)
    ranks = np.argsort(np.argsort(field.ravel()))
    return (ranks / (field.size - 1)).reshape(shape).astype(np.float32)


def _shade(scene: TubeScene, hits: Hits) -> np.ndarray:
    """Colour of the opaque (tube-less) scene: textured table and coloured rack under a directional light."""
    x, y = hits.point[..., 0], hits.point[..., 1]
    p = scene.texture_phase
    grain = 0.5 + 0.25 * np.sin(90 * x + 7 * np.sin(40 * y + p[0]) + p[1]) + 0.25 * np.sin(230 * y + p[2])
    colour = np.where((hits.kind == RACK)[..., None], scene.rack_colour,
                      scene.table_colour * (0.8 + 0.25 * grain[..., None]))
    lambert = np.clip(hits.normal @ scene.light_dir, 0, 1)
    return colour * (0.35 + 0.65 * lambert[..., None])


def render_rgb(scene: TubeScene, hits: Hits, background: Hits, normals_cg: np.ndarray, intrinsics: Intrinsics,
               rng: np.random.Generator) -> np.ndarray:
    """The colour image (RGB uint8): the opaque scene, and glass as a refracted view of it with Fresnel rims."""
    behind = _shade(scene, background)
    glass = hits.tube >= 0
    h, w = glass.shape
    u, v = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    shift = 0.012 * intrinsics.fx
    map_u = (u - shift * normals_cg[..., 0]).astype(np.float32)
    map_v = (v + shift * normals_cg[..., 1]).astype(np.float32)
    refracted = cv2.remap(behind.astype(np.float32), map_u, map_v, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    facing = np.clip(normals_cg[..., 2], 0, 1)
    fresnel = (1 - facing) ** 3
    view = np.array([0.0, 0.0, 1.0])
    light_cg = camera_normals(scene, scene.light_dir[None, None, :])[0, 0]
    reflect = 2 * (normals_cg @ light_cg)[..., None] * normals_cg - light_cg
    specular = np.clip(reflect @ view, 0, 1) ** 30
    glass_colour = 0.78 * refracted + 0.1 * 200 + 210 * fresnel[..., None] + 255 * specular[..., None]
    image = np.where(glass[..., None], glass_colour, behind)
    image = image + rng.normal(0, 2.0, image.shape)
    return np.clip(image, 0, 255).astype(np.uint8)


def sensor_depth(hits: Hits, background: Hits, normals_cg: np.ndarray, intrinsics: Intrinsics,
                 rng: np.random.Generator) -> np.ndarray:
    """What a D435 measures (metres, 0 = no depth) for the scene of `hits`; `background` is the same scene without
    the glass tubes (which barely block the infrared projector, so they cast no stereo shadow)."""
    truth = hits.depth
    shape = truth.shape
    glass = hits.tube >= 0
    noise_sigma = SENSOR_NOISE_M_PER_M2 * truth ** 2
    correlated = cv2.GaussianBlur(rng.standard_normal(shape).astype(np.float32), (0, 0), 2.0) * 2.0
    depth = truth + noise_sigma * (0.6 * correlated + 0.4 * rng.standard_normal(shape))
    # Glass: steep walls return nothing; elsewhere mostly the background seen through, some noisy surface returns.
    facing = np.abs(normals_cg[..., 2])
    field = _smooth_field(rng, shape, 1.5)
    seen_through = background.depth + 0.002 * rng.standard_normal(shape)
    surface = truth + 0.004 * rng.standard_normal(shape)
    glass_depth = np.where(field < 0.7, seen_through, np.where(field > 0.9, surface, 0.0))
    glass_depth = np.where((facing < 0.45) & (rng.random(shape) < 0.85), 0.0, glass_depth)
    depth = np.where(glass, glass_depth, depth)
    # Noisy silhouettes and depth edges: missing or flying pixels.
    edges = cv2.dilate(depth_jumps(truth).astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    pick = rng.random(shape)
    finite = np.where(np.isfinite(truth), truth, 0).astype(np.float32)
    near, far = cv2.erode(finite, np.ones((3, 3), np.uint8)), cv2.dilate(finite, np.ones((3, 3), np.uint8))
    flying = near + (far - near) * rng.random(shape)
    depth = np.where(edges & (pick < 0.45), 0.0, np.where(edges & (pick > 0.8), flying, depth))
    # Random dropout blobs and speckle.
    depth = np.where((_smooth_field(rng, shape, 3.0) > 0.975) | (rng.random(shape) < 0.004), 0.0, depth)
    depth = np.where(_stereo_shadow(background.depth, intrinsics.fx * STEREO_BASELINE_M), 0.0, depth)
    return (np.round(np.nan_to_num(depth, posinf=0.0) * 1000.0) / 1000.0).astype(np.float32)


def _stereo_shadow(depth: np.ndarray, focal_baseline_px_m: float) -> np.ndarray:
    """Pixels the D435's right imager cannot see: background just left of a nearer surface (the disparity gap
    focal_baseline * (1/z_near - 1/z_far) exceeds the pixel distance)."""
    shadow = np.zeros(depth.shape, dtype=bool)
    inverse = 1.0 / depth
    max_shift_px = int(np.ceil(focal_baseline_px_m * (1 / 0.2 - 1 / 2.0)))
    for k in range(1, min(max_shift_px, depth.shape[1] - 1) + 1):
        disparity_gap = focal_baseline_px_m * (inverse[:, k:] - inverse[:, :-k])
        shadow[:, :-k] |= disparity_gap > k
    return shadow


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
    """Render scene `index` of `seed` and write its ClearGrasp-layout files into out_dir; returns the prefix."""
    rng = np.random.default_rng([seed, index])
    intrinsics = camera_intrinsics(size_px)
    scene = draw_scene(rng)
    hits = render_hits(scene, intrinsics)
    background = render_hits(scene, intrinsics, with_tubes=False)
    normals = camera_normals(scene, hits.normal)
    truth_depth = np.where(np.isfinite(hits.depth), hits.depth, np.nan).astype(np.float32)
    mask = hits.tube >= 0
    prefix = f"{index:09d}"
    write_jpeg(out_dir / (prefix + RGB_SUFFIXES[0]), render_rgb(scene, hits, background, normals, intrinsics, rng))
    write_exr(out_dir / (prefix + RAW_DEPTH_SUFFIX), sensor_depth(hits, background, normals, intrinsics, rng))
    write_exr(out_dir / (prefix + TRUE_DEPTH_SUFFIX), truth_depth)
    write_exr(out_dir / (prefix + NORMALS_SUFFIX), normals)
    write_png(out_dir / (prefix + MASK_SUFFIX), (mask * 255).astype(np.uint8))
    outline_width_px = 3 if size_px[0] >= 480 else 1  # about 4 px wide at 640x480, 2 px below
    write_png(out_dir / (prefix + OUTLINES_SUFFIX), outline_labels(truth_depth, normals, outline_width_px))
    record = {"seed": seed, "index": index, "tubes": tube_truth(scene, hits),
              "T_world_cam": [[round(float(v), 9) for v in row] for row in scene.T_world_cam]}
    atomic_write_text(out_dir / (prefix + TUBES_SUFFIX), dump_yaml(record))
    return prefix


def generate_tube_scenes(out_dir, count: int, seed: int = DEFAULT_SEED, size_px=(640, 480)) -> list[str]:
    """Write `count` scenes (deterministic from seed) and camera_intrinsics.yaml into out_dir; returns prefixes."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out_dir / INTRINSICS_FILE, cleargrasp_intrinsics_text(camera_intrinsics(size_px), "D435i"))
    return [write_scene(out_dir, index, seed, size_px) for index in range(count)]
