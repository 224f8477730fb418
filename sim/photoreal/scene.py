"""A randomised photoreal scene, drawn from a generator: in three of four scenes a rack of glass test tubes (open
rims with a bead, some capped, some holding clear or coloured liquid, some labelled, tilted in loose holes), in the
others generic glassware (beakers, bottles, flasks, vials); a textured table, a room environment map and ceiling
lights, and an eye-in-hand camera 0.22-0.5 m away looking down at the objects (0-40 deg from vertical).
extra_views draws more eye-in-hand poses about the same target, as the pick's look-at views around a rack.

The world frame has z up with the table top at z = 0. The rack frame has its origin at the centre of the rack's top
surface, z up, x along a row. Materials are named in the project's words (render.py turns them into Mitsuba's).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from calib.transforms import make_transform
from sim.handeye_cell import look_at_camera_pose
from sim.photoreal import glassware
from sim.photoreal.meshes import Mesh, box, flip, lathe, plate_with_holes, rectangle
from sim.photoreal.textures import environment_map, label_texture, table_texture

GLASS, LIQUID, OPAQUE = "glass", "liquid", "opaque"


@dataclass(frozen=True)
class Part:
    """One surface of the scene in the world frame: its mesh, material (dict with 'kind'), role (glass, liquid or
    opaque) and the index of the tube it belongs to (-1: none)."""

    name: str
    mesh: Mesh
    material: dict
    role: str
    tube: int = -1


@dataclass(frozen=True)
class TubeInfo:
    """A tube's ground truth in the world frame: top centre (m; rim plane, or the cap's top), unit axis (up), outer
    radius at the top (m; the cap's when capped), length (m), its hole (row, col), capped, holds liquid, the bottom
    of its glass on the axis (m; its lowest point when upright) and the outer radius of its glass body (m)."""

    top_centre: np.ndarray
    axis: np.ndarray
    radius: float
    length: float
    hole: tuple[int, int]
    capped: bool
    liquid: bool
    foot: np.ndarray
    body_radius: float


@dataclass(frozen=True)
class RackInfo:
    """The rack: pose of its frame in the world, hole pitch (m), rows, cols, hole radius (m), height (m), its box
    size (x, y, z in m), the depth of its holes below the top face (m) and the range of its tubes' outer radii
    (min, max in m)."""

    T_world_rack: np.ndarray
    pitch: float
    rows: int
    cols: int
    hole_radius: float
    height: float
    size: tuple[float, float, float]
    hole_depth: float
    tube_radius_range: tuple[float, float]


@dataclass(frozen=True)
class Lighting:
    """An environment map (equirectangular RGB, linear) with its scale, and rectangular ceiling lights
    (to_world 4x4, radiance RGB)."""

    environment: np.ndarray
    environment_scale: float
    lights: tuple = field(default_factory=tuple)


@dataclass(frozen=True)
class PhotorealScene:
    """Everything a frame needs: kind ('rack' or 'glassware'), parts, tubes, rack (None in glassware scenes),
    lighting, the camera pose T_world_cam (OpenCV axes) and the world point it looks at (m; None when not drawn
    by draw_scene)."""

    kind: str
    parts: tuple[Part, ...]
    tubes: tuple[TubeInfo, ...]
    rack: RackInfo | None
    lighting: Lighting
    T_world_cam: np.ndarray
    target: np.ndarray | None = None


def _axis_tilt(rng, max_tilt_rad: float) -> np.ndarray:
    """A rotation tilting z by up to max_tilt_rad in a random direction."""
    tilt, direction = rng.uniform(0, max_tilt_rad), rng.uniform(0, 2 * np.pi)
    return Rotation.from_rotvec(tilt * np.array([np.cos(direction), np.sin(direction), 0.0])).as_matrix()


def glass_material(rng) -> dict:
    """Smooth glass (IOR 1.5), or slightly rough in a third of the draws."""
    return {"kind": "glass", "ior": 1.5, "roughness": float(rng.choice([0.0, 0.0, rng.uniform(0.005, 0.04)]))}


def _liquid_material(rng) -> dict:
    """Water-like liquid (IOR 1.33), clear or tinted."""
    clear = rng.random() < 0.5
    tint = np.ones(3) * rng.uniform(0.9, 1.0) if clear else rng.uniform(0.15, 1.0, 3)
    return {"kind": "liquid", "ior": 1.33, "tint": tint.tolist()}


def plastic_material(rng, colour=None) -> dict:
    """Rough plastic of a random (or the given) colour."""
    return {"kind": "plastic", "colour": (rng.uniform(0.05, 0.9, 3) if colour is None else colour).tolist(),
            "roughness": float(rng.uniform(0.05, 0.4))}


def _tube_parts(rng, index: int, T_world_tube: np.ndarray, radius: float, length: float):
    """The glass, cap, liquid and label of one tube (tube frame: bottom at the origin, axis z), and its TubeInfo
    fields (top centre, radius at the top, capped, liquid)."""
    wall = rng.uniform(0.0006, 0.0012)
    parts = [Part(f"tube{index}", lathe(glassware.test_tube_profile(radius, length, wall), 48).transformed(
        T_world_tube), glass_material(rng), GLASS, index)]
    capped, liquid = bool(rng.random() < 0.25), bool(rng.random() < 0.35)
    top_z, top_radius = length, radius + 0.0004
    if capped:
        cap_height = rng.uniform(0.008, 0.018)
        cap_radius = radius + rng.uniform(0.0006, 0.0015)
        cap_bottom = length - cap_height + rng.uniform(0.002, 0.005)
        cap = lathe(glassware.cap_profile(cap_radius, cap_height), 48).transformed(
            T_world_tube @ make_transform(np.eye(3), [0, 0, cap_bottom]))
        parts.append(Part(f"cap{index}", cap, plastic_material(rng), OPAQUE, index))
        top_z, top_radius = cap_bottom + cap_height, cap_radius
    if liquid:
        level = length * rng.uniform(0.2, 0.7)
        column = lathe(glassware.liquid_profile(radius - wall - 0.0002, radius, level), 48)
        parts.append(Part(f"liquid{index}", column.transformed(T_world_tube), _liquid_material(rng), LIQUID, index))
    if rng.random() < 0.2:
        start, height = rng.uniform(0.3, 0.5) * length, rng.uniform(0.015, 0.03)
        profile = np.array([[radius + 0.0001, start + height], [radius + 0.0001, start]])
        sweep = rng.uniform(2.0, 4.5)
        turn = rng.uniform(0, 2 * np.pi)
        sleeve = lathe(profile, 24, closed=False, angle_range=(turn, turn + sweep))
        texture = label_texture(rng, 256, 96)
        parts.append(Part(f"label{index}", sleeve.transformed(T_world_tube),
                          {"kind": "diffuse", "texture": texture}, OPAQUE, index))
    top_world = T_world_tube @ np.array([0, 0, top_z, 1.0])
    return parts, top_world[:3], float(top_radius), capped, liquid


def _draw_rack(rng, parts: list, tubes: list) -> RackInfo:
    """A rack of tubes on the table (appends its parts and tubes)."""
    rows, cols = int(rng.integers(2, 6)), int(rng.integers(4, 11))
    pitch = rng.uniform(0.019, 0.026)
    max_radius = min(0.009, pitch / 2 - 0.0025)
    radius_range = (0.006, float(max_radius))  # the tubes' outer radii (m)
    hole_radius = rng.uniform(max_radius + 0.0008, min(max_radius + 0.002, pitch / 2 - 0.0015))
    height = rng.uniform(0.04, 0.07)
    hole_depth = height * rng.uniform(0.6, 0.9)
    margin = rng.uniform(0.006, 0.015)
    half = (cols * pitch / 2 + margin, rows * pitch / 2 + margin)
    T_world_rack = make_transform(Rotation.from_rotvec([0, 0, rng.uniform(-np.pi, np.pi)]).as_matrix(),
                                  [*rng.uniform(-0.04, 0.04, 2), height])
    centres = np.array([[(c - (cols - 1) / 2) * pitch, (r - (rows - 1) / 2) * pitch]
                        for r in range(rows) for c in range(cols)])
    rack_material = plastic_material(rng) if rng.random() < 0.7 else {"kind": "diffuse",
                                                              "colour": rng.uniform(0.05, 0.9, 3).tolist()}
    top = plate_with_holes(half, centres, hole_radius, pitch, 0.0)
    sides = box((half[0], half[1], height / 2), (0, 0, -height / 2))
    sides = Mesh(sides.vertices, sides.faces[np.abs(sides.normals[sides.faces[:, 0], 2]) < 0.5], sides.normals)
    parts.append(Part("rack-top", top.transformed(T_world_rack), rack_material, OPAQUE))
    parts.append(Part("rack-sides", sides.transformed(T_world_rack), rack_material, OPAQUE))
    dark = {"kind": "diffuse", "colour": (np.asarray(rack_material["colour"]) * 0.25).tolist()}
    hole_wall = flip(lathe(np.array([[hole_radius, -hole_depth], [hole_radius, 0.0]]), 24, closed=False))
    hole_floor = rectangle((hole_radius, hole_radius), -hole_depth)
    occupancy = rng.uniform(0.3, 0.9)
    for k, (x, y) in enumerate(centres):
        at = make_transform(np.eye(3), [x, y, 0.0])
        parts.append(Part(f"hole{k}", hole_wall.transformed(T_world_rack @ at), dark, OPAQUE))
        parts.append(Part(f"hole-floor{k}", hole_floor.transformed(T_world_rack @ at), dark, OPAQUE))
        if rng.random() > occupancy:
            continue
        radius = rng.uniform(*radius_range)
        length = rng.uniform(0.075, 0.15)
        max_tilt = np.arctan((hole_radius - radius) / hole_depth)
        R = _axis_tilt(rng, max_tilt)
        T_world_tube = T_world_rack @ make_transform(R, [x, y, -hole_depth + 0.0005])
        tube_parts, top, top_radius, capped, liquid = _tube_parts(rng, len(tubes), T_world_tube, radius, length)
        parts.extend(tube_parts)
        tubes.append(TubeInfo(top, T_world_tube[:3, 2].copy(), top_radius, length, (k // cols, k % cols), capped,
                              liquid, T_world_tube[:3, 3].copy(), float(radius)))
    return RackInfo(T_world_rack, float(pitch), rows, cols, float(hole_radius), float(height),
                    (float(2 * half[0]), float(2 * half[1]), float(height)), float(hole_depth),
                    radius_range)


def _draw_vessels(rng, parts: list, count: int, keep_out: float) -> list[np.ndarray]:
    """`count` open vessels standing on the table outside a disk of radius keep_out (m); returns their centres."""
    centres = []
    for k in range(count):
        kind = str(rng.choice(glassware.VESSEL_KINDS))
        outer = glassware.vessel_outer(kind, rng)
        wall = rng.uniform(0.001, 0.002)
        for _ in range(20):
            position = rng.uniform(-0.15, 0.15, 2)
            if np.linalg.norm(position) >= keep_out and all(np.linalg.norm(position - c) > 0.09 for c in centres):
                break
        centres.append(position)
        mesh = lathe(glassware.open_vessel_profile(outer, wall), 64).transformed(
            make_transform(np.eye(3), [*position, 0.0]))
        parts.append(Part(f"{kind}{k}", mesh, glass_material(rng), GLASS))
        if rng.random() < 0.3:
            level = outer[:, 1].max() * rng.uniform(0.2, 0.5)
            liquid = lathe(glassware.liquid_profile(outer[0, 0] - wall - 0.0003, wall, level), 64)
            parts.append(Part(f"{kind}{k}-liquid", liquid.transformed(make_transform(np.eye(3), [*position, 0.0])),
                              _liquid_material(rng), LIQUID))
    return centres


def _distractors(rng, parts: list, count: int, keep_out: float) -> None:
    """Opaque things on the table outside a disk of radius keep_out (m): boxes (cases, books), mugs, balls."""
    for k in range(count):
        angle, radius = rng.uniform(0, 2 * np.pi), rng.uniform(keep_out, keep_out + 0.2)
        position = radius * np.array([np.cos(angle), np.sin(angle)])
        yaw = Rotation.from_rotvec([0, 0, rng.uniform(0, np.pi)]).as_matrix()
        shape = rng.integers(3)
        if shape == 0:
            half = np.array([rng.uniform(0.02, 0.12), rng.uniform(0.02, 0.09), rng.uniform(0.005, 0.03)])
            mesh = box(half, (0, 0, half[2])).transformed(make_transform(yaw, [*position, 0.0]))
        elif shape == 1:
            outer = glassware.vessel_outer("beaker", rng)
            mesh = lathe(glassware.open_vessel_profile(outer, 0.004), 48).transformed(
                make_transform(yaw, [*position, 0.0]))
        else:
            r = rng.uniform(0.02, 0.045)
            arc = np.linspace(-np.pi / 2, np.pi / 2, 12)
            mesh = lathe(np.column_stack([r * np.cos(arc), r + r * np.sin(arc)]), 32).transformed(
                make_transform(yaw, [*position, 0.0]))
        material = plastic_material(rng) if rng.random() < 0.5 else {"kind": "diffuse", "texture": table_texture(rng, 128)}
        if "texture" in material and mesh.uv is None:
            material = {"kind": "diffuse", "colour": rng.uniform(0.05, 0.9, 3).tolist()}
        parts.append(Part(f"distractor{k}", mesh, material, OPAQUE))


def _draw_tabletop(rng, parts: list) -> np.ndarray:
    """Glassware standing or lying on its side among opaque things, and a wall behind; returns the target point."""
    centres = []
    for k in range(int(rng.integers(1, 5))):
        kind = str(rng.choice(glassware.VESSEL_KINDS))
        outer = glassware.vessel_outer(kind, rng)
        mesh = lathe(glassware.open_vessel_profile(outer, rng.uniform(0.001, 0.002)), 64)
        for _ in range(20):
            position = rng.uniform(-0.15, 0.15, 2)
            if all(np.linalg.norm(position - c) > 0.1 for c in centres):
                break
        centres.append(position)
        yaw = Rotation.from_rotvec([0, 0, rng.uniform(0, 2 * np.pi)]).as_matrix()
        if rng.random() < 0.45:
            lying = Rotation.from_rotvec([np.pi / 2, 0, 0]).as_matrix()
            lift = float(outer[:, 0].max())
            pose = make_transform(yaw @ lying, [*position, lift])
        else:
            pose = make_transform(yaw, [*position, 0.0])
        parts.append(Part(f"{kind}{k}", mesh.transformed(pose), glass_material(rng), GLASS))
    _distractors(rng, parts, int(rng.integers(1, 4)), keep_out=0.12)
    wall_distance = rng.uniform(0.4, 0.9)
    wall = rectangle((1.5, 0.6)).transformed(make_transform(
        Rotation.from_rotvec([np.pi / 2, 0, 0]).as_matrix(), [0.0, wall_distance, 0.6]))
    parts.append(Part("wall", wall, {"kind": "diffuse", "texture": table_texture(rng, 256)}, OPAQUE))
    return np.array([*np.mean(centres, axis=0), 0.03])


def room_lighting(rng) -> Lighting:
    """A room environment map and one or two rectangular ceiling lights."""
    lights = []
    for _ in range(rng.integers(1, 3)):
        size = rng.uniform(0.2, 0.8, 2)
        position = [*rng.uniform(-1.0, 1.0, 2), rng.uniform(1.2, 2.2)]
        to_world = make_transform(Rotation.from_rotvec([np.pi, 0, 0]).as_matrix() @ np.diag([*size / 2, 1.0]),
                                  position)
        lights.append((to_world, (np.ones(3) * rng.uniform(2.0, 12.0) * rng.uniform(0.85, 1.0, 3)).tolist()))
    return Lighting(environment_map(rng), float(rng.uniform(0.3, 1.5)), tuple(lights))


SCENE_MIX = (0.75, 0.25, 0.0)  # rack, upright glassware, tabletop (the first training set's mix)


def draw_scene(rng: np.random.Generator, mix=SCENE_MIX) -> PhotorealScene:
    """A random scene (see the module docstring); mix gives the odds of a rack, upright glassware and a tabletop
    (glassware standing and lying among opaque things, seen obliquely, a wall behind)."""
    parts: list[Part] = [Part("table", rectangle((0.75, 0.75)), {"kind": "diffuse", "texture": table_texture(rng)},
                              OPAQUE)]
    tubes: list[TubeInfo] = []
    draw = rng.random()
    rack = None
    if draw < mix[0]:
        rack = _draw_rack(rng, parts, tubes)
        if rng.random() < 0.4:
            _draw_vessels(rng, parts, int(rng.integers(1, 3)), keep_out=0.16)
        if rng.random() < 0.3:
            _distractors(rng, parts, int(rng.integers(1, 3)), keep_out=0.2)
        target = rack.T_world_rack[:3, 3] + [0, 0, 0.05]
        kind = "rack"
    elif draw < mix[0] + mix[1]:
        centres = _draw_vessels(rng, parts, int(rng.integers(1, 5)), keep_out=0.0)
        target = np.array([*np.mean(centres, axis=0), 0.04])
        kind = "glassware"
    else:
        target = _draw_tabletop(rng, parts)
        kind = "tabletop"
    if kind == "tabletop":
        distance, tilt = rng.uniform(0.28, 0.6), np.radians(rng.uniform(35, 70))
        azimuth = -np.pi / 2 + rng.uniform(-0.6, 0.6)  # looking toward the wall (+y)
    else:
        distance, tilt = rng.uniform(0.22, 0.5), np.radians(rng.uniform(0, 40))
        azimuth = rng.uniform(-np.pi, np.pi)
    target = target + rng.normal(0, 0.015, 3)
    roll = np.pi + rng.uniform(-0.3, 0.3) if kind == "tabletop" else rng.uniform(-np.pi, np.pi)  # wall up
    T_world_cam = _look_from(target, distance, tilt, azimuth, roll)
    return PhotorealScene(kind, tuple(parts), tuple(tubes), rack, room_lighting(rng), T_world_cam, target)


def _look_from(target: np.ndarray, distance: float, tilt: float, azimuth: float, roll: float) -> np.ndarray:
    """T_world_cam of a camera `distance` (m) from `target` (world, m), its position `tilt` (rad) from the vertical
    through the target at `azimuth` (rad, from world x toward y), looking at the target, rolled by `roll` (rad)."""
    eye = target + distance * np.array([np.sin(tilt) * np.cos(azimuth), np.sin(tilt) * np.sin(azimuth),
                                        np.cos(tilt)])
    return look_at_camera_pose(eye, target, roll)


VIEW_DISTANCE_M = (0.30, 0.40)
VIEW_TILT_DEG = (10.0, 40.0)
VIEW_AZIMUTH_GAP_DEG = 60.0
AZIMUTH_CANDIDATES = 64


def extra_views(rng: np.random.Generator, scene: PhotorealScene, count: int) -> list[np.ndarray]:
    """`count` more camera poses T_world_cam about the scene's target, as the pick chooses look-at views around a
    rack: 0.30-0.40 m away, 10-40 deg from vertical, any roll, and an azimuth at least 60 deg from those of the
    scene's own camera and every earlier extra view: the first of 64 drawn candidates that is, else the candidate
    farthest from them."""
    offset = scene.T_world_cam[:3, 3] - scene.target
    azimuths = [float(np.arctan2(offset[1], offset[0]))]
    poses = []
    for _ in range(count):
        distance, tilt = rng.uniform(*VIEW_DISTANCE_M), np.radians(rng.uniform(*VIEW_TILT_DEG))
        candidates = rng.uniform(-np.pi, np.pi, AZIMUTH_CANDIDATES)
        gaps = np.min(np.abs(np.angle(np.exp(1j * (candidates[:, None] - np.array(azimuths)[None])))), axis=1)
        wide = np.flatnonzero(gaps >= np.radians(VIEW_AZIMUTH_GAP_DEG))
        azimuth = float(candidates[wide[0]] if wide.size else candidates[np.argmax(gaps)])
        poses.append(_look_from(scene.target, distance, tilt, azimuth, rng.uniform(-np.pi, np.pi)))
        azimuths.append(azimuth)
    return poses
