"""Tube-top errors against the ground truth of rendered scenes, for any depth source (raw, FDC, completed).

Reads both scene kinds' P-tubes.yaml: sim/tube_scenes.py's (top_centre_cam_m, radius_m, top_height_m,
visible_top_px) and the photoreal renderer's (also axis_cam, capped, hole, and the rack with T_cam_rack, pitch,
rows, cols and hole radius; glassware scenes have no rack and no tubes). A tube is visible when at least
min_visible_fraction of the pixels its top should give are seen: the disk for a capped (or flush-capped synthetic)
top, one pixel around the rim for an open one.

Per scene the finder runs with the scene's rack description and the colour image (unless switched off). A visible
tube is found when a confident top (confidence >= min_confidence) lies within match_radius_m of its top centre; its
error is the distance to the nearest such top. The grasp target (the highest confident top) is compared with the
nearest visible tube, and "highest" counts whether it is the highest visible tube (within 5 mm). Every top the
finder gives, confident or not, is paired with the distance to the nearest true top: the calibration curve bins
those pairs by confidence.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from calib.files import load_mapping
from grasp.depth.camera import Intrinsics
from grasp.depth.dataset import TUBES_SUFFIX, load_frame, open_dataset
from grasp.depth.frames import RgbdFrame
from grasp.tubes.calibration import CLOSE_M
from grasp.tubes.cloud import TubeRefusal
from grasp.tubes.rack import RackDescription
from grasp.tubes.tops import TubeTopOptions, find_tube_tops, grasp_target

CONFIDENCE_BINS = (0.0, 0.2, 0.4, 0.6, 0.8, 1.0001)


@dataclass(frozen=True)
class TrueTube:
    """A ground-truth tube: top centre (camera frame, m), radius (m), height of its top above the table or rack
    top (m), whether its top is visible."""

    centre_cam_m: np.ndarray
    radius_m: float
    height_m: float
    visible: bool


@dataclass(frozen=True)
class SceneTruth:
    """A scene's tubes and its rack description (None: no rack)."""

    tubes: list[TrueTube]
    rack: RackDescription | None


def read_scene_truth(path, frame: RgbdFrame, min_visible_fraction: float = 0.5) -> SceneTruth:
    """The tubes and rack of a scene's P-tubes.yaml, with visibility judged against the frame's intrinsics."""
    return scene_truth(load_mapping(path, "tube ground truth"), frame.intrinsics, min_visible_fraction, str(path))


def scene_truth(data: dict, intrinsics: Intrinsics, min_visible_fraction: float = 0.5,
                where: str = "tube ground truth") -> SceneTruth:
    """The tubes and rack of a P-tubes.yaml mapping, with visibility judged against the intrinsics."""
    rack_entry = data.get("rack")
    rack = RackDescription.from_mapping(rack_entry, where) if rack_entry else None
    T_cam_rack = np.asarray(rack_entry["T_cam_rack"], dtype=float) if rack_entry else None
    tubes = []
    for entry in data.get("tubes", []):
        centre = np.asarray(entry["top_centre_cam_m"], dtype=float)
        radius = float(entry["radius_m"])
        radius_px = radius * intrinsics.fx / centre[2]
        open_rim = entry.get("capped") is False
        expected_px = 2 * np.pi * radius_px if open_rim else np.pi * radius_px ** 2
        if "top_height_m" in entry:
            height = float(entry["top_height_m"])
        else:
            height = float((centre - T_cam_rack[:3, 3]) @ T_cam_rack[:3, 2]) if T_cam_rack is not None else 0.0
        tubes.append(TrueTube(centre, radius, height, entry["visible_top_px"] >= min_visible_fraction * expected_px))
    return SceneTruth(tubes, rack)


def read_true_tubes(path, frame: RgbdFrame, min_visible_fraction: float = 0.5) -> list[TrueTube]:
    """The tubes of a scene's P-tubes.yaml (see read_scene_truth)."""
    return read_scene_truth(path, frame, min_visible_fraction).tubes


def score_scene(depth_m: np.ndarray, frame: RgbdFrame, truth: list[TrueTube], options: TubeTopOptions,
                match_radius_m: float = 0.01, rack: RackDescription | None = None, use_rgb: bool = False,
                cues=None) -> dict:
    """One scene: target and forced-target errors (m, None if refused / nothing found), whether the target is the
    highest tube, visible and found counts, the found tubes' errors (m), (confidence, error) of every top, and
    the refusal message."""
    visible = [t for t in truth if t.visible]
    result = {"target_error_m": None, "forced_error_m": None, "highest": False, "visible": len(visible),
              "found": 0, "errors_m": [], "calibration": [], "refused": None}
    try:
        tops = find_tube_tops(depth_m, frame.intrinsics, options, rack, frame.rgb if use_rgb else None, cues)
    except TubeRefusal as refusal:
        result["refused"] = str(refusal)
        return result
    if truth:
        every = np.array([t.centre_cam_m for t in truth])
        result["calibration"] = [(t.confidence, float(np.min(np.linalg.norm(every - t.centre_cam_m, axis=1))),
                                  t.score) for t in tops]
    if not visible:
        return result
    centres = np.array([t.centre_cam_m for t in visible])
    if tops:
        result["forced_error_m"] = float(np.min(np.linalg.norm(centres - tops[0].centre_cam_m, axis=1)))
    try:
        target = grasp_target(tops, options.min_confidence)
    except TubeRefusal as refusal:
        result["refused"] = str(refusal)
        return result
    distances = np.linalg.norm(centres - target.centre_cam_m, axis=1)
    result["target_error_m"] = float(distances.min())
    highest = max(t.height_m for t in visible)
    result["highest"] = bool(visible[int(np.argmin(distances))].height_m >= highest - 0.005)
    confident = np.array([t.centre_cam_m for t in tops if t.confidence >= options.min_confidence])
    nearest = np.min(np.linalg.norm(centres[:, None] - confident[None], axis=2), axis=1)
    result["errors_m"] = [float(e) for e in nearest[nearest <= match_radius_m]]
    result["found"] = len(result["errors_m"])
    return result


def tube_centre_errors(folder, sources: dict[str, Callable[[RgbdFrame], np.ndarray]],
                       options: TubeTopOptions = TubeTopOptions(), progress=None, use_rack: bool = True,
                       use_rgb: bool = False, limit: int | None = None) -> dict[str, dict]:
    """Score each depth source on the scenes of a folder (the first `limit`): {source: summary} (see _summary);
    with use_rack the finder gets each scene's rack description, with use_rgb its colour image. A source gives
    the depth, or (depth, cues) to have the finder also search the cues' silhouettes."""
    dataset = open_dataset(folder)
    per_source = {name: [] for name in sources}
    for files in dataset.frames[:limit]:
        frame = load_frame(dataset, files)
        truth = read_scene_truth(dataset.folder / (files.prefix + TUBES_SUFFIX), frame)
        for name, source in sources.items():
            given = source(frame)
            depth, cues = given if isinstance(given, tuple) else (given, None)
            per_source[name].append(score_scene(depth, frame, truth.tubes, options,
                                                rack=truth.rack if use_rack else None, use_rgb=use_rgb, cues=cues))
        if progress:
            progress(files.prefix)
    return {name: _summary(scenes) for name, scenes in per_source.items()}


def calibration_curve(pairs: list[tuple[float, float]], bins=CONFIDENCE_BINS) -> list[dict]:
    """(confidence, error m, ...) tuples binned by confidence: per bin its range, count, median error (mm) and the
    share of tops within CLOSE_M of the truth (%)."""
    pairs = np.array([p[:2] for p in pairs], dtype=float).reshape(-1, 2)
    curve = []
    for low, high in zip(bins[:-1], bins[1:]):
        errors = pairs[(pairs[:, 0] >= low) & (pairs[:, 0] < high), 1] * 1000
        curve.append({"confidence": (low, min(high, 1.0)), "tops": int(errors.size),
                      "median_mm": float(np.median(errors)) if errors.size else float("nan"),
                      "within_3mm_pct": 100.0 * float(np.mean(errors <= 1000 * CLOSE_M)) if errors.size
                      else float("nan")})
    return curve


def _summary(scenes: list[dict]) -> dict:
    """Aggregate per-scene scores (millimetres and %): scenes with visible tubes, those refused, recall, median
    and 95th percentile of the found tubes' errors, the target's median error, within 10 mm and highest shares,
    the forced target's median, the calibration curve and every top's (confidence, error m, raw score)."""
    scored = [s for s in scenes if s["visible"]]
    targets = np.array([s["target_error_m"] for s in scored if s["target_error_m"] is not None]) * 1000
    forced = np.array([s["forced_error_m"] for s in scored if s["forced_error_m"] is not None]) * 1000
    errors = np.array([e for s in scored for e in s["errors_m"]]) * 1000
    visible = sum(s["visible"] for s in scored)
    count = max(1, len(scored))

    def percentile(values, q):
        """A percentile, NaN when there is nothing to take it of."""
        return float(np.percentile(values, q)) if values.size else float("nan")

    return {"scenes": len(scored), "refused": sum(s["refused"] is not None for s in scored), "visible": visible,
            "recall_pct": 100.0 * sum(s["found"] for s in scored) / max(1, visible),
            "median_mm": percentile(errors, 50), "p95_mm": percentile(errors, 95),
            "target_median_mm": percentile(targets, 50), "target_within_10mm_pct": 100.0 * np.sum(targets <= 10) / count,
            "highest_pct": 100.0 * sum(s["highest"] for s in scored) / count, "forced_median_mm": percentile(forced, 50),
            "calibration": calibration_curve([p for s in scenes for p in s["calibration"]]),
            "tops": [p for s in scenes for p in s["calibration"]]}


def format_tube_table(results: dict[str, dict]) -> str:
    """The per-source summary as a text table (mm and %)."""
    lines = [f"{'depth':22}{'scenes':>7}{'refused':>8}{'visible':>8}{'recall %':>9}{'median mm':>10}{'p95 mm':>8}"
             f"{'target mm':>10}{'highest %':>10}"]
    for name, r in results.items():
        lines.append(f"{name:22}{r['scenes']:7d}{r['refused']:8d}{r['visible']:8d}{r['recall_pct']:9.1f}"
                     f"{r['median_mm']:10.1f}{r['p95_mm']:8.1f}{r['target_median_mm']:10.1f}{r['highest_pct']:10.1f}")
    return "\n".join(lines)


def format_calibration(results: dict[str, dict]) -> str:
    """The calibration curves as a text table: per source and confidence bin, tops, median error, share within
    3 mm."""
    lines = [f"{'depth':22}{'confidence':>12}{'tops':>6}{'median mm':>10}{'<=3 mm %':>9}"]
    for name, r in results.items():
        for row in r["calibration"]:
            low, high = row["confidence"]
            lines.append(f"{name:22}{f'{low:.1f}-{high:.1f}':>12}{row['tops']:6d}{row['median_mm']:10.1f}"
                         f"{row['within_3mm_pct']:9.1f}")
    return "\n".join(lines)
