"""The tube fusion over several calibrated views (grasp.tubes.multiview) on synthetic sightings: a tilted tube's
top from three views where one view's depth is off by centimetres, an empty hole, a hidden view, a perturbed
hand-eye, and the choice of the next view."""

from __future__ import annotations

import numpy as np
import pytest

from calib.transforms import from_ur_pose, invert, make_transform
from grasp.depth.camera import Intrinsics
from grasp.tubes.multiview import Hole, TubeSighting, View, fuse_tube, predicted_covariance, sighting_of

K = Intrinsics(615.0, 615.0, 319.5, 239.5, 640, 480)
T_EE_CAM = make_transform(np.eye(3), (0.03, -0.06, 0.04))
HOLE = Hole(np.array([0.05, -0.45, 0.02]), 0.00925, (0.005, 0.0095), np.radians(8.0))
LENGTH_M, RADIUS_M = 0.10, 0.0075
AXIS = np.array([np.sin(np.radians(3.0)), 0.0, np.cos(np.radians(3.0))])  # leaning 3 deg along base x
TOP = HOLE.floor_centre_m + AXIS * LENGTH_M + [0.0, 0.001, 0.0]


def look_at(eye, target) -> np.ndarray:
    """T_base_cam of a camera at eye looking at target (OpenCV axes, image rows down toward base -z)."""
    z = np.asarray(target, float) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    return make_transform(np.column_stack([x, np.cross(z, x), z]), eye)


def view(name, azimuth_deg, elevation_deg=40.0, distance_m=0.35, T_ee_cam=T_EE_CAM, **sigmas) -> View:
    a, e = np.radians(azimuth_deg), np.radians(elevation_deg)
    eye = TOP + distance_m * np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
    T_base_cam = look_at(eye, TOP)
    return View(name, K, T_base_cam @ invert(T_ee_cam), T_ee_cam, **sigmas)


def views3(**sigmas):
    return [view("a", -90, **sigmas), view("b", -40, **sigmas), view("c", -140, **sigmas)]


def sightings(views, rng, **kwargs):
    return [sighting_of(v, TOP, AXIS, RADIUS_M, LENGTH_M, 0.04, rng=rng, **kwargs) for v in views]


def test_three_views_place_a_tilted_top_where_one_view_s_depth_is_centimetres_off():
    rng = np.random.default_rng(1)
    views = views3()
    seen = sightings(views, rng)
    # The first view's completed depth puts the glass top 25 mm too far along its line of sight (glass depth).
    ray = TOP - views[0].T_base_cam[:3, 3]
    wrong = TOP + 0.025 * ray / np.linalg.norm(ray) + rng.normal(0, 0.001, (20, 3))
    seen[0] = TubeSighting("a", seen[0].edge_px, seen[0].edge_side, seen[0].rim_px, wrong, 0.5, 0.5, 0.003)
    single = np.linalg.norm(wrong.mean(axis=0) - TOP)
    fused = fuse_tube(views, seen, HOLE, LENGTH_M)
    error = np.linalg.norm(fused.top_m - TOP)
    print(f"\nsingle view's depth off by {1000 * single:.1f} mm; fused top off by {1000 * error:.3f} mm, "
          f"tilt {np.degrees(fused.tilt_rad):.2f} deg, sigma {1e3 * fused.sigma_horizontal_m:.3f} / "
          f"{1e3 * fused.sigma_vertical_m:.3f} mm")
    assert single > 0.02
    assert error < 0.0005
    assert fused.present
    assert abs(np.degrees(fused.tilt_rad) - 3.0) < 0.5
    assert abs(fused.radius_m - RADIUS_M) < 0.0003


def test_an_outline_that_one_view_alone_shows_is_no_tube():
    rng = np.random.default_rng(2)
    views = views3()
    phantom = sightings(views[:1], rng)  # the other two views see nothing at this hole
    fused = fuse_tube(views, phantom, HOLE, LENGTH_M)
    assert fused is not None and not fused.present
    assert fuse_tube(views, [TubeSighting("b"), TubeSighting("c")], HOLE, LENGTH_M) is None


def test_a_view_whose_outline_belongs_to_a_neighbour_is_down_weighted():
    rng = np.random.default_rng(3)
    views = views3()
    seen = sightings(views, rng)
    neighbour = TOP + [0.0, 0.02, 0.015]  # the next hole's taller tube hides this one in view c
    seen[2] = sighting_of(views[2], neighbour, np.array([0.0, 0.0, 1.0]), RADIUS_M, LENGTH_M, 0.04, rng=rng)
    fused = fuse_tube(views, seen, HOLE, LENGTH_M)
    print(f"\nview weights {fused.view_weights}; top off by {1000 * np.linalg.norm(fused.top_m - TOP):.3f} mm")
    assert fused.view_weights["c"] < 0.3 < 0.7 < min(fused.view_weights["a"], fused.view_weights["b"])
    assert set(fused.view_weights) == {"a", "b", "c"}  # reported, not dropped
    assert np.linalg.norm(fused.top_m - TOP) < 0.001
    assert fused.present


@pytest.mark.parametrize("kind", ["larger sigma", "wrong hand-eye"])
def test_a_weak_or_stale_hand_eye_raises_the_sigma(kind):
    rng = np.random.default_rng(4)
    sigmas = dict(handeye_sigma_m=0.0003, handeye_sigma_rad=np.radians(0.03), robot_sigma_m=0.0001,
                  robot_sigma_rad=np.radians(0.01))
    good = views3(**sigmas)
    seen = sightings(good, rng)
    reference = fuse_tube(good, seen, HOLE, LENGTH_M)
    if kind == "larger sigma":
        weak = views3(**{**sigmas, "handeye_sigma_m": 0.0015, "handeye_sigma_rad": np.radians(0.15)})
    else:  # the mount moved since the calibration: the views are fused through the old T_ee_cam
        stale = T_EE_CAM @ from_ur_pose([0.0, 0.0, 0.0, 0.0, np.radians(0.4), 0.0])
        weak = [View(v.name, K, v.T_base_ee, stale, **sigmas) for v in good]
    fused = fuse_tube(weak, seen, HOLE, LENGTH_M)
    print(f"\n{kind}: sigma {1e3 * reference.sigma_horizontal_m:.3f} -> {1e3 * fused.sigma_horizontal_m:.3f} mm "
          f"horizontal; variance factor {reference.variance_factor:.2f} -> {fused.variance_factor:.2f}")
    assert fused.sigma_horizontal_m > 1.25 * reference.sigma_horizontal_m  # measured: 4.8x and 1.7x
    if kind == "wrong hand-eye":
        error = np.linalg.norm(fused.top_m - TOP)
        assert error < 3 * max(fused.sigma_horizontal_m, fused.sigma_vertical_m)  # the sigma covers the error


def test_the_next_view_chosen_by_its_predicted_sigma_shrinks_the_target_s_sigma():
    rng = np.random.default_rng(5)
    first = [view("a", -90, robot_sigma_m=0.0001, robot_sigma_rad=np.radians(0.01))]
    seen = sightings(first, rng)
    estimate = fuse_tube(first, seen, HOLE, LENGTH_M)
    candidates = [view("near", -85), view("side", -10), view("high", -90, elevation_deg=75.0)]
    predicted = {}
    for candidate in candidates:
        guess = sighting_of(candidate, estimate.top_m, estimate.axis, estimate.radius_m, LENGTH_M, 0.04)
        covariance = predicted_covariance(estimate, first + [candidate], seen + [guess], HOLE, LENGTH_M)
        predicted[candidate.name] = float(np.sqrt(np.linalg.eigvalsh(covariance[:3, :3]).max()))
    best = min(predicted, key=predicted.get)
    chosen = next(c for c in candidates if c.name == best)
    after = fuse_tube(first + [chosen], seen + sightings([chosen], rng), HOLE, LENGTH_M)
    before_sigma = float(np.sqrt(np.linalg.eigvalsh(estimate.covariance[:3, :3]).max()))
    after_sigma = float(np.sqrt(np.linalg.eigvalsh(after.covariance[:3, :3]).max()))
    print(f"\npredicted largest top sigma (mm): {({k: round(1e3 * v, 3) for k, v in predicted.items()})}; "
          f"{1e3 * before_sigma:.3f} -> {1e3 * after_sigma:.3f} with {best}")
    assert best != "near"
    assert predicted[best] < 0.7 * predicted["near"]
    assert after_sigma < 0.7 * before_sigma
    assert np.linalg.norm(after.top_m - TOP) < 0.0005
