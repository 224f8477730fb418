"""Per-source sigma scales of the multi-view fusion (grasp.tubes.sigma_scale): the fit recovers a known scale, the
coverage of honest ellipsoids is their probability, the shipped file was fitted on tuning scenes, and the fusion
applies the scale of its views' cue source and view count."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chi2

from calib.transforms import invert
from grasp.depth.cues import OracleCues
from grasp.depth.frames import RgbdFrame
from grasp.pick.layout import layout_from_mapping
from grasp.pick.more_views import look_at
from grasp.tubes.locate import ViewCues, locate_hole
from grasp.tubes.multiview import View
from grasp.tubes.sigma_scale import (SIGMA_SCALE_FILE, coverage, fit_sigma_scale, load_sigma_scales,
                                     mahalanobis_squared, scale_for)
from sim.cell.render import render_frame
from sim.cell.world import draw_world
from sim.tube_scenes import camera_intrinsics


def test_the_fit_recovers_the_scale_of_over_confident_covariances():
    rng = np.random.default_rng(0)
    covariance = np.diag([0.3e-3, 0.5e-3, 0.8e-3]) ** 2
    errors = 2.5 * rng.multivariate_normal(np.zeros(3), covariance, 4000)  # 2.5x what the covariance says
    d2 = [mahalanobis_squared(e, covariance) for e in errors]
    assert fit_sigma_scale(d2) == pytest.approx(2.5, rel=0.05)
    honest = [d / 2.5 ** 2 for d in d2]
    inside = coverage(honest)
    assert inside[0.5] == pytest.approx(50, abs=3) and inside[0.9] == pytest.approx(90, abs=2)
    assert coverage(d2)[0.9] < 50
    assert fit_sigma_scale([]) == 1.0 and mahalanobis_squared([1e-3, 0, 0], np.zeros((3, 3))) == np.inf


def test_the_scale_is_looked_up_by_source_and_view_count():
    scales = {"learned": [4.0, 3.0, 2.0]}
    assert scale_for(scales, "learned", 1) == 4.0 and scale_for(scales, "learned", 3) == 2.0
    assert scale_for(scales, "learned", 4) == 2.0, "beyond the fitted counts the last one holds"
    assert scale_for(scales, "oracle", 2) == 1.0 and scale_for(scales, "", 2) == 1.0


def test_the_shipped_scales_were_fitted_on_tuning_scenes():
    if not SIGMA_SCALE_FILE.is_file():
        pytest.fail(f"the shipped sigma scales {SIGMA_SCALE_FILE} are missing")
    scales = load_sigma_scales()
    assert {"learned", "geometric", "oracle"} <= set(scales)
    assert all(np.isfinite(k) and k > 0 for ks in scales.values() for k in ks)
    import yaml

    record = yaml.safe_load(SIGMA_SCALE_FILE.read_text())
    assert "multiview-tune" in record["fitted_on"]["folder"] and "--fit-sigma" in record["command"]


def test_the_fusion_scales_the_covariance_of_its_views_source():
    world = draw_world(7)
    rack = layout_from_mapping({r.name: r.describe() for r in world.racks}).source
    intrinsics = camera_intrinsics((320, 240))
    poses = [(tube, world.start_pose(tube)) for tube in world.tubes]
    centre = world.source.T_base_rack[:3, 3]
    rng = np.random.default_rng(7)
    cues = []
    for name, azimuth in (("a", -60.0), ("b", -120.0)):
        a, e = np.radians(azimuth), np.radians(65.0)
        T_base_cam = look_at(centre + 0.38 * np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)]),
                             centre)
        frame = render_frame(world, poses, T_base_cam, intrinsics, rng)
        oracle = OracleCues().cues_for(RgbdFrame(name, frame.rgb, frame.depth_m, intrinsics, frame.truth))
        cues.append(ViewCues.of(View(name, intrinsics, T_base_cam @ invert(world.T_ee_cam), world.T_ee_cam), oracle,
                                frame.depth_m))
    assert {c.source for c in cues} == {"oracle"}
    row, col = world.start_slots[world.tubes[0].id][1:]
    own = locate_hole(cues, rack, row, col, sigma_scales={}).estimate
    assert own is not None
    widened = locate_hole(cues, rack, row, col, sigma_scales={"oracle": [5.0, 3.0]}).estimate
    assert np.allclose(widened.covariance, 9.0 * own.covariance)
    assert widened.sigma_horizontal_m == pytest.approx(3.0 * own.sigma_horizontal_m)
    assert np.allclose(widened.top_m, own.top_m), "the scale changes the sigma, never the top"
    assert chi2.ppf(0.5, 3) == pytest.approx(2.366, abs=1e-3)
