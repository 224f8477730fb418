"""Intrinsics on the embedded simulated D435i sample boards, against their ground truth."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from calib.boards import DEFAULT_BOARD_FILE, load_board
from calib.intrinsics.pipeline import calibrate_from_images
from conftest import SAMPLE_BOARDS

SAMPLES = SAMPLE_BOARDS / "intrinsics"


@pytest.fixture(scope="module")
def truth():
    return yaml.safe_load((SAMPLES / "ground_truth.yaml").read_text())


@pytest.fixture(scope="module")
def sample_run():
    return calibrate_from_images(SAMPLES, load_board(DEFAULT_BOARD_FILE))


def test_sample_set_is_large_enough(truth):
    assert truth["image_size"] == [640, 480]
    assert len(truth["views"]) >= 20
    assert len(list(SAMPLES.glob("*.png"))) == len(truth["views"])


def test_recovers_ground_truth(sample_run, truth):
    K_true = np.array(truth["camera_matrix"])
    K = sample_run.result.camera_matrix
    errors = {name: abs(K[r, c] - K_true[r, c]) for name, (r, c) in
              {"fx": (0, 0), "fy": (1, 1), "cx": (0, 2), "cy": (1, 2)}.items()}
    print(f"sample boards: RMS {sample_run.result.rms_px:.4f} px, errors (px) {errors}")
    assert max(errors.values()) < 0.3
    assert sample_run.result.rms_px < 0.15
    assert len(sample_run.result.used) == len(truth["views"])


def test_detected_corners_match_rendered_truth(sample_run, truth):
    """Each view's refined corners sit on the true projections (in either of the board's symmetric orders)."""
    by_name = {v["name"]: np.array(v["corners_px"]) for v in truth["views"]}
    for view in sample_run.detection.views:
        true_px = by_name[view.name]
        direct = np.abs(view.image_points_px - true_px).max()
        turned = np.abs(view.image_points_px[::-1] - true_px).max()
        assert min(direct, turned) < 0.5, view.name


def test_no_weak_data_on_a_good_set(sample_run):
    assert sample_run.findings == []
