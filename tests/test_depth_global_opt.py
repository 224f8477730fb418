"""The global optimisation on exact synthetic geometry, and the system it builds."""

from __future__ import annotations

import numpy as np

from grasp.depth.camera import Intrinsics
from grasp.depth.geometry import normals_from_depth, pixel_rays
from grasp.depth.global_opt import build_system, occlusion_weight, optimise_depth

K = Intrinsics(200.0, 200.0, 79.5, 59.5, 160, 120)


def tilted_plane() -> tuple[np.ndarray, np.ndarray]:
    """Depth (m) of a plane tilted 30 deg about the x axis, 0.6 m ahead, and its normal (x right, y up, z to cam)."""
    normal = np.array([0.0, np.sin(np.radians(30)), np.cos(np.radians(30))])
    rays = pixel_rays(K)
    point = np.array([0.0, 0.0, -0.6])  # on the optical axis
    depth = (normal @ point) / (rays @ normal)
    return depth, np.broadcast_to(normal, depth.shape + (3,)).copy()


def test_a_hole_in_a_plane_is_filled_exactly():
    depth, normals = tilted_plane()
    holed = depth.copy()
    holed[30:90, 40:120] = 0.0
    for midpoint in (False, True):
        result = optimise_depth(holed, normals, np.ones(depth.shape), K, midpoint=midpoint)
        assert np.max(np.abs(result - depth)) < 1e-4


def test_normals_from_depth_recover_the_plane():
    depth, normals = tilted_plane()
    estimated = normals_from_depth(depth, K, smooth_px=0)
    inner = estimated[2:-2, 2:-2].reshape(-1, 3)
    assert np.min(inner @ normals[0, 0]) > 0.9999


def test_system_is_symmetric_with_a_positive_diagonal():
    depth, normals = tilted_plane()
    depth[10:20, 10:20] = 0.0
    N, g = build_system(depth, normals, occlusion_weight(np.zeros(depth.shape)), K)
    assert abs(N - N.T).max() < 1e-9 * abs(N).max()
    assert N.diagonal().min() > 0 and g.shape == (depth.size,)


def test_occlusion_weight_is_cleargrasps_cubed_complement():
    p = np.array([0.0, 0.5, 1.0])
    assert np.allclose(occlusion_weight(p), [0.999, 0.125, 0.001])


def test_a_depth_prior_holds_a_region_whose_normals_are_wrong():
    # A hole in the tilted plane, ringed by an occlusion boundary, whose normals face the camera (30 deg wrong):
    # they bend the region away from the plane; the prior (the plane's depth, as FDC would give it) holds it near,
    # and the observed pixels stay where they are. Weight 0 is the solver without a prior.
    depth, normals = tilted_plane()
    holed = depth.copy()
    holed[40:80, 60:100] = 0.0
    boundary = np.zeros(depth.shape)
    boundary[38:82, 58:102] = 1.0
    boundary[41:79, 61:99] = 0.0
    weight = occlusion_weight(boundary)
    inside = holed == 0
    wrong = normals.copy()
    wrong[inside] = [0.0, 0.0, 1.0]
    free = optimise_depth(holed, wrong, weight, K, midpoint=True)
    unweighted = optimise_depth(holed, wrong, weight, K, midpoint=True, prior_m=depth, prior_weight=0.0)
    anchored = optimise_depth(holed, wrong, weight, K, midpoint=True, prior_m=depth, prior_weight=30.0)
    free_error = np.median(np.abs(free - depth)[inside])
    anchored_error = np.median(np.abs(anchored - depth)[inside])
    assert free_error > 0.01 and anchored_error < 0.4 * free_error
    assert np.max(np.abs(anchored - depth)[~inside]) < 1e-6
    assert np.max(np.abs(free - unweighted)) < 1e-6  # the same solution, to the solver's tolerance (the prior only
    # changes where conjugate gradients starts)
