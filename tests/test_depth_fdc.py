"""FDC: hole filling toward the nearest surface, each step switchable, on metric indoor depth."""

from __future__ import annotations

import numpy as np
import pytest

from grasp.depth.fdc import ABLATIONS, FdcOptions, diamond_kernel, fdc_complete


def step_scene() -> np.ndarray:
    """A near box (0.5 m) on a far table (0.9 m), with a hole straddling its edge."""
    depth = np.full((120, 160), 0.9, np.float32)
    depth[30:90, 40:80] = 0.5
    depth[50:60, 70:90] = 0.0  # a 10 x 20 px hole: half over the box, half over the table
    return depth


def test_fills_every_hole_and_keeps_measurements():
    depth = step_scene()
    out = fdc_complete(depth)
    assert out.dtype == np.float32 and np.all(out > 0)
    far = np.zeros(depth.shape, bool)
    far[:20, :] = True
    assert np.allclose(out[far], 0.9, atol=1e-4)


def test_inversion_fills_with_the_nearest_surface():
    depth = step_scene()
    hole = depth == 0
    with_inversion = fdc_complete(depth)
    without = fdc_complete(depth, FdcOptions().without("I"))
    assert np.median(with_inversion[hole]) == pytest.approx(0.5, abs=0.01)
    assert np.median(without[hole]) == pytest.approx(0.9, abs=0.01)


def test_large_hole_fill_can_be_switched_off():
    depth = np.full((200, 200), 0.8, np.float32)
    depth[50:150, 50:150] = 0.0  # 100 x 100 px: beyond the small-hole kernels
    assert np.all(fdc_complete(depth) > 0)
    partial = fdc_complete(depth, FdcOptions().without("Lhf"))
    assert np.sum(partial == 0) > 5000


def test_small_hole_steps_fill_compact_holes():
    depth = np.full((60, 60), 0.6, np.float32)
    depth[20:27, 20:27] = 0.0
    bare = FdcOptions(dilate=False, small_hole_close=False, small_hole_fill=False, large_hole_fill=False)
    assert np.sum(fdc_complete(depth, bare) == 0) == 49
    assert np.all(fdc_complete(depth, FdcOptions(dilate=False, small_hole_close=False, large_hole_fill=False)) > 0)


def test_nan_is_missing_and_ablation_names_match_the_paper():
    depth = step_scene()
    depth[0:5, 0:5] = np.nan
    out = fdc_complete(depth)
    assert np.all(np.isfinite(out)) and out[2, 2] == pytest.approx(0.9, abs=1e-3)
    assert set(ABLATIONS) == {"I", "Shc", "Shf", "Lhf"}
    assert diamond_kernel(5).sum() == 13
