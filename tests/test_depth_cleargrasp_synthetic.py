"""ClearGrasp's synthetic layout (subfolders, no sensor depth): read, intrinsics from the JSON, evaluated."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import shared_data
from grasp.depth.dataset import load_frame, open_dataset
from grasp.depth.evaluate import evaluate


def test_synthetic_layout_frames_and_scores():
    folder = shared_data("cleargrasp_synthetic_val_sample") / "square-plastic-bottle-val"
    dataset = open_dataset(folder)
    assert [f.prefix for f in dataset.frames] == ["000000000", "000000002", "000000004"]
    assert dataset.intrinsics.width_px == 1920 and dataset.intrinsics.fx == pytest.approx(960 / np.tan(1.2112585306167603 / 2))
    frame = load_frame(dataset, dataset.frames[0])
    mask = frame.truth.mask
    assert np.all(frame.raw_depth[mask] == 0) and np.all(frame.raw_depth[~mask] > 0)
    assert set(np.unique(frame.truth.outlines)) == {0, 1, 2}
    results = evaluate(folder, ("fdc", "ours-oracle"))
    assert results["ours-oracle"]["images"] == 3
    assert results["ours-oracle"]["rmse"] < results["fdc"]["rmse"]
    assert results["ours-oracle"]["delta105"] > results["fdc"]["delta105"]
