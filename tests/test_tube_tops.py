"""Tube tops from depth: every visible tube on ground truth, refusals on flat or implausible depth, the CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import REPO, run_cli
from grasp.depth.dataset import TUBES_SUFFIX, load_frame, open_dataset
from grasp.depth.geometry import pixel_rays
from grasp.depth.images import write_exr
from grasp.tubes import TubeRefusal, find_tube_tops, grasp_target
from grasp.tubes.evaluate import read_true_tubes

SCENES = REPO / "data" / "tube_scenes"


@pytest.fixture(scope="module")
def scenes():
    dataset = open_dataset(SCENES)
    frames = [load_frame(dataset, files) for files in dataset.frames]
    return [(frame, read_true_tubes(SCENES / (frame.name + TUBES_SUFFIX), frame)) for frame in frames]


def test_ground_truth_depth_gives_every_visible_tube(scenes):
    for frame, truth in scenes:
        tops = find_tube_tops(np.nan_to_num(frame.truth.depth), frame.intrinsics)
        visible = [t for t in truth if t.visible]
        assert len(visible) >= 2
        for tube in visible:
            errors = [np.linalg.norm(top.centre_cam_m - tube.centre_cam_m) for top in tops]
            best = tops[int(np.argmin(errors))]
            assert min(errors) < 0.0015
            assert best.radius_m == pytest.approx(tube.radius_m, abs=0.0015)
            assert best.confidence > 0.5
        target = grasp_target(tops)
        highest = max(visible, key=lambda t: t.height_m)
        assert np.linalg.norm(target.centre_cam_m - highest.centre_cam_m) < 0.0015


def flat_table(frame) -> np.ndarray:
    """Depth of a table plane 0.45 m below the camera, tilted 20 deg, at the frame's intrinsics."""
    normal = np.array([0.0, np.sin(np.radians(20)), np.cos(np.radians(20))])
    return (normal @ [0, 0, -0.45] / (pixel_rays(frame.intrinsics) @ normal)).astype(np.float32)


def test_refuses_when_no_tube_is_visible(scenes):
    frame = scenes[0][0]
    with pytest.raises(TubeRefusal, match="no tube visible"):
        find_tube_tops(flat_table(frame), frame.intrinsics)


def test_refuses_implausible_depth(scenes):
    frame = scenes[0][0]
    holey = np.nan_to_num(frame.truth.depth).copy()
    holey[::2] = 0.0
    with pytest.raises(TubeRefusal, match="implausible completed depth"):
        find_tube_tops(holey, frame.intrinsics)
    with pytest.raises(TubeRefusal, match="implausible completed depth"):
        find_tube_tops(np.full_like(holey, 4.0), frame.intrinsics)
    with pytest.raises(TubeRefusal, match="no tube visible"):
        grasp_target([])


def test_tube_top_command(scenes, tmp_path):
    frame, truth = scenes[1]
    depth = SCENES / f"{frame.name}-opaque-depth-img.exr"
    proc = run_cli("tube-top", "--depth", depth, "--intrinsics", SCENES / "camera_intrinsics.yaml", "--json",
                   script="grasp", timeout=120)
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    highest = max((t for t in truth if t.visible), key=lambda t: t.height_m)
    assert np.linalg.norm(np.array(report["grasp_target"]["centre_cam_m"]) - highest.centre_cam_m) < 0.0015
    assert len(report["tubes"]) >= sum(t.visible for t in truth)
    flat = tmp_path / "flat.exr"
    write_exr(flat, flat_table(frame), half=False)
    refused = run_cli("tube-top", "--depth", flat, "--intrinsics", SCENES / "camera_intrinsics.yaml",
                      script="grasp", timeout=120)
    assert refused.returncode == 1 and "Traceback" not in refused.stderr
    assert "no tube visible" in refused.stderr
