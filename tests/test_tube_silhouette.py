"""Tube tops from the glass's silhouettes over the rack's holes, on frames of the simulated cell seen from the pick's
viewing pose (the cell's own renderer and ground-truth cues; no processes)."""

from __future__ import annotations

import numpy as np
import pytest

from grasp.depth.cues import OracleCues
from grasp.depth.frames import RgbdFrame
from grasp.pick.layout import layout_from_world
from grasp.pick.planning import viewing_pose
from grasp.tubes.rack import RackPose
from grasp.tubes.silhouette import _sample
from grasp.tubes.tops import TubeTopOptions, find_tube_tops
from sim.cell.render import render_frame
from sim.cell.world import CAP_TOP_M, draw_world
from sim.tube_scenes import camera_intrinsics

SEEDS = (1, 2)


def cell_view(seed: int):
    """(frame, rack pose in the camera, true visible tops (camera frame) by hole, capped by hole) of a seeded
    cell seen through its true mount from straight above the rack (the re-look's viewing pose: some tubes stand
    right under the camera)."""
    world = draw_world(seed)
    layout = layout_from_world({"racks": [rack.describe() for rack in world.racks]})
    T_base_cam = viewing_pose(layout, world.T_ee_cam, tilt_rad=0.0) @ world.T_ee_cam
    intrinsics = camera_intrinsics((640, 480))
    rendered = render_frame(world, [(t, world.start_pose(t)) for t in world.tubes], T_base_cam, intrinsics,
                            np.random.default_rng(seed))
    T_cam_base = np.linalg.inv(T_base_cam)
    tops, capped = {}, {}
    for tube in world.tubes:
        rack, row, col = world.start_slots[tube.id]
        if rack == world.source.name:
            top = world.start_pose(tube) @ [0.0, 0.0, tube.length_m + (CAP_TOP_M if tube.capped else 0.0), 1.0]
            tops[(row, col)], capped[(row, col)] = (T_cam_base @ top)[:3], tube.capped
    pose = RackPose(T_cam_base @ layout.source.T_base_rack, layout.source.description(), 0)
    frame = RgbdFrame(f"cell-{seed}", rendered.rgb, rendered.depth_m, intrinsics, rendered.truth)
    return frame, pose, tops, capped


@pytest.fixture(scope="module")
def views():
    return [cell_view(seed) for seed in SEEDS]


def test_silhouettes_find_the_open_glass_tubes_that_depth_misses(views):
    for frame, pose, tops, capped in views:
        cues = OracleCues().cues_for(frame)
        depth = np.nan_to_num(frame.raw_depth)
        found = find_tube_tops(depth, frame.intrinsics, TubeTopOptions(), rack_pose=pose, cues=cues)
        depth_only = find_tube_tops(depth, frame.intrinsics, TubeTopOptions(), rack_pose=pose)
        trusted = [t for t in found if t.confidence >= 0.5]
        open_holes = [hole for hole in tops if not capped[hole]]
        from_silhouettes = [t for t in trusted if t.height_sigma_m is not None]
        assert from_silhouettes and all(t.hole in tops for t in from_silhouettes)  # none in an empty hole
        errors = [np.linalg.norm(t.centre_cam_m - tops[t.hole]) for t in from_silhouettes]
        assert np.median(errors) < 0.003 and np.percentile(errors, 90) < 0.01
        assert len(from_silhouettes) >= 0.7 * len(open_holes)
        # The sensor's depth sees the caps and little of the glass; the silhouettes add the glass.
        depth_found = {t.hole for t in depth_only if t.confidence >= 0.5}
        print(f"{frame.name}: {len(open_holes)} open tubes, {len(from_silhouettes)} from silhouettes, depth alone "
              f"{len(depth_found)} tops; silhouette errors median {1000 * np.median(errors):.1f} mm")
        assert len({t.hole for t in trusted} - depth_found) >= 0.6 * len(open_holes)


def test_a_tube_under_the_camera_has_an_uncertain_height_and_is_not_trusted(views):
    for frame, pose, tops, capped in views:
        found = find_tube_tops(np.nan_to_num(frame.raw_depth), frame.intrinsics, TubeTopOptions(), rack_pose=pose,
                               cues=OracleCues().cues_for(frame))
        silhouettes = [t for t in found if t.height_sigma_m is not None]
        # Off-axis distance (m) of each top from the optical axis: its parallax over a height change.
        off_axis = np.array([np.hypot(*t.centre_cam_m[:2]) for t in silhouettes])
        sigmas = np.array([t.height_sigma_m for t in silhouettes])
        assert sigmas[np.argmin(off_axis)] > 2 * sigmas[np.argmax(off_axis)]
        for top in silhouettes:
            if top.height_sigma_m > 0.006:
                assert top.confidence < 0.5


def test_sampling_more_points_than_a_remap_map_holds_gives_each_pixel():
    # cv2.remap's maps must stay under 32767 rows: 40,000 points (a full rack's axes) are laid out in rows.
    rng = np.random.default_rng(3)
    image = rng.random((480, 640)).astype(np.float32)
    pixels = np.column_stack([rng.integers(-20, 660, 40_000), rng.integers(-20, 500, 40_000)]).astype(float)
    inside = (pixels[:, 0] >= 0) & (pixels[:, 0] < 640) & (pixels[:, 1] >= 0) & (pixels[:, 1] < 480)
    expected = np.zeros(len(pixels), np.float32)
    expected[inside] = image[pixels[inside, 1].astype(int), pixels[inside, 0].astype(int)]
    assert np.array_equal(_sample(image, pixels.reshape(200, 200, 2)), expected.reshape(200, 200))
    assert _sample(image, np.zeros((0, 7, 2))).shape == (0, 7)
