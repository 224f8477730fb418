"""Tube-centre error against the ground truth of our synthetic scenes, for any depth source (raw, FDC, ours).

A ground-truth tube counts as visible when at least min_visible_fraction of its top disk's expected pixels are
seen. Per scene: the grasp target (the highest top with enough confidence, or a refusal) and the forced target
(the highest top found, whatever its confidence) are compared with the nearest visible tube; whether the target
is the highest visible tube (within 5 mm of its height) is counted; a visible tube is found when a confident top
lies within match_radius_m of its centre.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from calib.files import load_mapping
from grasp.depth.dataset import TUBES_SUFFIX, load_frame, open_dataset
from grasp.depth.frames import RgbdFrame
from grasp.tubes.cloud import TubeRefusal
from grasp.tubes.tops import TubeTopOptions, find_tube_tops, grasp_target


@dataclass(frozen=True)
class TrueTube:
    """A ground-truth tube: top centre (camera frame, m), radius (m), height above the table (m), visible."""

    centre_cam_m: np.ndarray
    radius_m: float
    height_m: float
    visible: bool


def read_true_tubes(path, frame: RgbdFrame, min_visible_fraction: float = 0.5) -> list[TrueTube]:
    """The tubes of a synthetic scene's -tubes.yaml, with visibility judged against the frame's intrinsics."""
    data = load_mapping(path, "tube ground truth")
    tubes = []
    for entry in data.get("tubes", []):
        centre = np.asarray(entry["top_centre_cam_m"], dtype=float)
        radius = float(entry["radius_m"])
        expected_px = np.pi * (radius * frame.intrinsics.fx / centre[2]) ** 2
        tubes.append(TrueTube(centre, radius, float(entry["top_height_m"]),
                              entry["visible_top_px"] >= min_visible_fraction * expected_px))
    return tubes


def score_scene(depth_m: np.ndarray, frame: RgbdFrame, truth: list[TrueTube], options: TubeTopOptions,
                match_radius_m: float = 0.01) -> dict:
    """One scene: target and forced-target errors (m, None if refused / nothing found), whether the target is the
    highest tube, visible and found counts, and the refusal message."""
    visible = [t for t in truth if t.visible]
    result = {"target_error_m": None, "forced_error_m": None, "highest": False, "visible": len(visible),
              "found": 0, "refused": None}
    if not visible:
        return result
    centres = np.array([t.centre_cam_m for t in visible])
    try:
        tops = find_tube_tops(depth_m, frame.intrinsics, options)
        if tops:
            result["forced_error_m"] = float(np.min(np.linalg.norm(centres - tops[0].centre_cam_m, axis=1)))
        target = grasp_target(tops, options.min_confidence)
    except TubeRefusal as refusal:
        result["refused"] = str(refusal)
        return result
    distances = np.linalg.norm(centres - target.centre_cam_m, axis=1)
    result["target_error_m"] = float(distances.min())
    highest = max(t.height_m for t in visible)
    result["highest"] = bool(visible[int(np.argmin(distances))].height_m >= highest - 0.005)
    confident = [t for t in tops if t.confidence >= options.min_confidence]
    to_truth = np.array([np.linalg.norm(centres - t.centre_cam_m, axis=1) for t in confident])
    result["found"] = int(np.sum(to_truth.min(axis=0) <= match_radius_m))
    return result


def tube_centre_errors(folder, sources: dict[str, Callable[[RgbdFrame], np.ndarray]],
                       options: TubeTopOptions = TubeTopOptions(), progress=None) -> dict[str, dict]:
    """Score each depth source on every scene of a synthetic folder: {source: {scenes, refused,
    target_median_mm, target_within_10mm_pct, highest_pct, forced_median_mm, recall_pct}}."""
    dataset = open_dataset(folder)
    per_source = {name: [] for name in sources}
    for files in dataset.frames:
        frame = load_frame(dataset, files)
        truth = read_true_tubes(dataset.folder / (files.prefix + TUBES_SUFFIX), frame)
        for name, source in sources.items():
            per_source[name].append(score_scene(source(frame), frame, truth, options))
        if progress:
            progress(files.prefix)
    return {name: _summary(scenes) for name, scenes in per_source.items()}


def _summary(scenes: list[dict]) -> dict:
    """Aggregate per-scene scores (millimetres and %)."""
    scored = [s for s in scenes if s["visible"]]
    targets = np.array([s["target_error_m"] for s in scored if s["target_error_m"] is not None]) * 1000
    forced = np.array([s["forced_error_m"] for s in scored if s["forced_error_m"] is not None]) * 1000
    visible = sum(s["visible"] for s in scored)
    count = max(1, len(scored))

    def median(values):
        """The median, NaN when there is nothing to take it of."""
        return float(np.median(values)) if values.size else float("nan")

    return {"scenes": len(scored), "refused": sum(s["refused"] is not None for s in scored),
            "target_median_mm": median(targets), "target_within_10mm_pct": 100.0 * np.sum(targets <= 10) / count,
            "highest_pct": 100.0 * sum(s["highest"] for s in scored) / count,
            "forced_median_mm": median(forced), "recall_pct": 100.0 * sum(s["found"] for s in scored) / max(1, visible)}
