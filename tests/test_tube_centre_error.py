"""Tube-centre error against the ground truth for raw depth, FDC and ours, on the sample scenes."""

from __future__ import annotations

import numpy as np

from conftest import REPO
from grasp.depth.evaluate import method_depth_sources
from grasp.tubes.evaluate import tube_centre_errors


def test_completion_finds_tubes_that_raw_depth_and_fdc_miss():
    results = tube_centre_errors(REPO / "data" / "tube_scenes", {
        "raw": lambda frame: frame.raw_depth, **method_depth_sources(["fdc", "ours-oracle"]),
        "truth": lambda frame: np.nan_to_num(frame.truth.depth)})
    for name, r in results.items():
        print(f"\n{name:12} refused {r['refused']}/{r['scenes']}  target median {r['target_median_mm']:.1f} mm  "
              f"forced median {r['forced_median_mm']:.1f} mm  recall {r['recall_pct']:.0f} %", end="")
    assert results["truth"]["recall_pct"] == 100.0 and results["truth"]["target_median_mm"] < 1.0
    assert results["ours-oracle"]["recall_pct"] > 2 * max(results["fdc"]["recall_pct"], results["raw"]["recall_pct"])
    assert results["ours-oracle"]["refused"] < results["raw"]["refused"]
    assert results["ours-oracle"]["target_median_mm"] < 10.0
