"""Synthetic glass-tube scenes: deterministic, in ClearGrasp's layout, with a D435's artefacts on glass."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import REPO
from grasp.depth.dataset import load_frame, open_dataset
from grasp.depth.evaluate import evaluate
from sim.tube_scenes import generate_tube_scenes

SCENES = REPO / "data" / "tube_scenes"


def test_scenes_are_deterministic_from_the_seed(tmp_path):
    first = generate_tube_scenes(tmp_path / "a", 2, seed=7, size_px=(160, 120))
    generate_tube_scenes(tmp_path / "b", 2, seed=7, size_px=(160, 120))
    generate_tube_scenes(tmp_path / "c", 1, seed=8, size_px=(160, 120))
    assert first == ["000000000", "000000001"]
    for path in (tmp_path / "a").iterdir():
        assert path.read_bytes() == (tmp_path / "b" / path.name).read_bytes(), path.name
    name = "000000000-opaque-depth-img.exr"
    assert (tmp_path / "a" / name).read_bytes() != (tmp_path / "c" / name).read_bytes()


@pytest.fixture(scope="module")
def frames():
    dataset = open_dataset(SCENES)
    return [load_frame(dataset, files) for files in dataset.frames]


def test_sample_scenes_hold_labels_and_sensor_artefacts(frames):
    assert len(frames) == 3
    for frame in frames:
        truth, raw, mask = frame.truth, frame.raw_depth, frame.truth.mask
        assert 0.002 < mask.mean() < 0.2
        assert np.all(np.isfinite(truth.depth)) and 0.15 < np.min(truth.depth) < np.max(truth.depth) < 1.5
        assert set(np.unique(truth.outlines)) <= {0, 1, 2} and np.any(truth.outlines == 1)
        assert np.allclose(np.linalg.norm(truth.normals, axis=2), 1.0, atol=2e-3)
        missing_on_glass = np.mean(raw[mask] == 0)
        through = (raw > 0) & mask
        deeper = np.mean(raw[through] > truth.depth[through] + 0.01)
        assert 0.2 < missing_on_glass < 0.9  # no depth on the steep walls
        assert deeper > 0.5  # mostly the background seen through the glass
        assert 0.005 < np.mean(raw[~mask] == 0) < 0.2  # the D435's own dropout elsewhere
        assert 0.0 < np.std((raw - truth.depth)[(~mask) & (raw > 0)]) < 0.01


def test_glass_shows_colour_edges(frames):
    from grasp.depth.boundaries import colour_edges

    import cv2

    for frame in frames:
        rim = cv2.dilate(frame.truth.mask.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
        rim &= ~(cv2.erode(frame.truth.mask.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0)
        edges = colour_edges(frame.rgb)
        assert edges[rim].mean() > 3 * edges[~rim].mean()


def test_completion_beats_fdc_and_raw_on_the_sample_scenes():
    results = evaluate(SCENES, ("raw", "fdc", "ours-oracle"))
    print("\n" + "\n".join(f"{name}: {m}" for name, m in results.items()))
    assert results["ours-oracle"]["images"] == 3
    assert results["ours-oracle"]["rmse"] < results["fdc"]["rmse"] < results["raw"]["rmse"]
    assert results["ours-oracle"]["delta105"] > results["fdc"]["delta105"] > results["raw"]["delta105"]


def test_three_channel_masks_read_like_one_channel_masks(tmp_path):
    import shutil

    import cv2

    for path in SCENES.iterdir():
        shutil.copy(path, tmp_path / path.name)
    for mask_path in tmp_path.glob("*-mask.png"):
        mask = cv2.imread(str(mask_path), cv2.IMREAD_UNCHANGED)
        cv2.imwrite(str(mask_path), np.dstack([mask, mask, np.zeros_like(mask)]))
    assert cv2.imread(str(next(tmp_path.glob("*-mask.png"))), cv2.IMREAD_UNCHANGED).ndim == 3
    assert evaluate(tmp_path, ("fdc",)) == evaluate(SCENES, ("fdc",))


def test_committed_sample_scenes_regenerate_byte_identically(tmp_path):
    generate_tube_scenes(tmp_path, 3, size_px=(320, 240))
    committed = sorted(p.name for p in SCENES.iterdir())
    assert committed == sorted(p.name for p in tmp_path.iterdir())
    for name in committed:
        assert (SCENES / name).read_bytes() == (tmp_path / name).read_bytes(), name
