"""ClearGrasp's metrics: scored pixels, nearest resize to 256x144, per-image then mean."""

from __future__ import annotations

import numpy as np
import pytest

from grasp.depth.metrics import image_metrics, mean_metrics


def test_known_errors():
    truth = np.full((288, 512), 1.0)
    mask = np.zeros(truth.shape, bool)
    mask[:, :256] = True
    prediction = np.full(truth.shape, 1.07)
    prediction[:, 256:] = 5.0  # outside the mask: never scored
    m = image_metrics(prediction, truth, mask)
    assert m["rmse"] == pytest.approx(0.07) and m["mae"] == pytest.approx(0.07) and m["rel"] == pytest.approx(0.07)
    assert (m["delta105"], m["delta110"], m["delta125"]) == (0.0, 100.0, 100.0)


def test_invalid_truth_is_skipped_and_missing_prediction_fails():
    truth = np.full((144, 256), 2.0)
    truth[:72] = np.nan
    prediction = np.full(truth.shape, 2.0)
    prediction[72:80] = 0.0
    m = image_metrics(prediction, truth, np.ones(truth.shape, bool))
    assert m["delta125"] == pytest.approx(100.0 * 64 / 72)
    assert image_metrics(prediction, truth, np.zeros(truth.shape, bool)) is None


def test_mean_over_images():
    a = {"rmse": 1.0, "rel": 0.1, "mae": 0.5, "delta105": 10.0, "delta110": 20.0, "delta125": 30.0}
    b = {key: 3 * value for key, value in a.items()}
    mean = mean_metrics([a, b])
    assert mean["rmse"] == 2.0 and mean["delta125"] == 60.0 and mean["images"] == 2
