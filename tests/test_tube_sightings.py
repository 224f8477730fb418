"""Sightings read from a view's mask (grasp.tubes.sightings) drawn from a known tilted cylinder, then fused
over three views: the top comes back within a millimetre; an empty hole gives an empty sighting."""

from __future__ import annotations

import cv2
import numpy as np

from calib.transforms import invert
from grasp.tubes.multiview import fuse_tube, project_points
from grasp.tubes.sightings import sighting_from_cues, sightings_in_hole
from test_tube_multiview import AXIS, HOLE, LENGTH_M, RADIUS_M, TOP, views3

RACK_TOP_Z_M = HOLE.floor_centre_m[2] + 0.045


def mask_of(view, top, axis, radius_m, length_m):
    """The transparency mask of a glass cylinder seen by the view (above the rack's top face)."""
    T_cam_base = invert(view.T_base_cam)
    e1 = np.cross(axis, [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    angles = np.linspace(0, 2 * np.pi, 360, endpoint=False)
    ring = radius_m * (np.outer(np.cos(angles), e1) + np.outer(np.sin(angles), e2))
    bottom_offset = (top[2] - RACK_TOP_Z_M) / axis[2]
    points = np.vstack([top + ring, top - bottom_offset * axis + ring])
    pixels = project_points(view.intrinsics, T_cam_base, points)
    scale = 8  # drawn at 8x and averaged down: a mask with sub-pixel edges, as a network's is
    hull = cv2.convexHull(np.round(pixels * scale).astype(np.int32))
    big = np.zeros((view.intrinsics.height_px * scale, view.intrinsics.width_px * scale), np.uint8)
    cv2.fillConvexPoly(big, hull, 255)
    mask = cv2.resize(big, (view.intrinsics.width_px, view.intrinsics.height_px), interpolation=cv2.INTER_AREA)
    return mask.astype(np.float32) / 255.0


def test_three_views_of_drawn_cues_place_the_top_within_a_millimetre():
    views = views3()
    sightings = []
    for view in views:
        sightings.append(sighting_from_cues(view, mask_of(view, TOP, AXIS, RADIUS_M, LENGTH_M), HOLE, RACK_TOP_Z_M))
    assert all(len(s.edge_px) >= 10 and len(s.rim_px) >= 4 for s in sightings), [s.count for s in sightings]
    assert {1.0, -1.0} <= set(sightings[0].edge_side)
    fused = fuse_tube(views, sightings, HOLE, LENGTH_M)
    error = np.linalg.norm(fused.top_m - TOP)
    print(f"\ntop off by {1000 * error:.3f} mm, tilt {np.degrees(fused.tilt_rad):.2f} deg, radius "
          f"{1000 * fused.radius_m:.2f} mm, sigma {1e3 * fused.sigma_horizontal_m:.3f} mm; "
          f"weights {fused.view_weights}")
    assert fused.present
    assert error < 0.001
    assert abs(np.degrees(fused.tilt_rad) - 3.0) < 1.0


def test_an_empty_hole_gives_an_empty_sighting():
    view = views3()[0]
    mask = mask_of(view, TOP + [0.04, 0.0, 0.0], np.array([0.0, 0.0, 1.0]), RADIUS_M, LENGTH_M)
    sighting = sighting_from_cues(view, mask, HOLE, RACK_TOP_Z_M)
    assert sighting.count == 0


def test_with_the_boundary_cue_the_top_is_where_a_rim_circle_lies_on_the_boundaries():
    views = views3()
    sightings = []
    for view in views:
        mask = mask_of(view, TOP, AXIS, RADIUS_M, LENGTH_M)
        # A tube behind this one continues the mask above its top; only the outline shows where the rim is.
        behind = mask_of(view, TOP + [0.0, 0.02, 0.03], np.array([0.0, 0.0, 1.0]), RADIUS_M, LENGTH_M)
        outline = cv2.morphologyEx((mask >= 0.5).astype(np.uint8), cv2.MORPH_GRADIENT, np.ones((3, 3), np.uint8))
        sightings.append(sighting_from_cues(view, np.maximum(mask, behind), HOLE, RACK_TOP_Z_M,
                                            boundary_probability=outline.astype(np.float32)))
    fused = fuse_tube(views, sightings, HOLE, LENGTH_M)
    error = np.linalg.norm(fused.top_m - TOP)
    print(f"\nwith a tube behind: top off by {1000 * error:.3f} mm; weights {fused.view_weights}")
    assert fused.present
    assert error < 0.002  # measured 1.34 mm: the rim circles are searched around the upright axis, 5 mm off here


def test_one_top_height_for_all_views_keeps_every_view_in_the_fit():
    views = views3()
    masks, boundaries = {}, {}
    for view in views:
        mask = mask_of(view, TOP, AXIS, RADIUS_M, LENGTH_M)
        behind = mask_of(view, TOP + [0.0, 0.02, 0.03], np.array([0.0, 0.0, 1.0]), RADIUS_M, LENGTH_M)
        outline = cv2.morphologyEx((mask >= 0.5).astype(np.uint8), cv2.MORPH_GRADIENT, np.ones((3, 3), np.uint8))
        masks[view.name], boundaries[view.name] = np.maximum(mask, behind), outline.astype(np.float32)
    fused = fuse_tube(views, sightings_in_hole(views, masks, boundaries, HOLE, RACK_TOP_Z_M), HOLE, LENGTH_M)
    error_mm = 1000 * np.linalg.norm(fused.top_m - TOP)
    print(f"\nshared height: top off by {error_mm:.3f} mm; weights {fused.view_weights}")
    assert min(fused.view_weights.values()) > 0.8  # measured 0.90-0.98 (view a alone chose another height: 0.62)
    assert np.linalg.norm(fused.top_m - TOP) < 0.002
