"""Benchmark: the learned cues.

1. Speed on 2 cores: cue-network inference per 320x240 frame (onnxruntime, 2 threads) and the whole completion
   (cues + FDC + global optimisation at 320x240), beside the geometric cues of the same frames as the in-process
   reference. Goals: inference <= 100 ms, whole completion <= 250 ms.
2. Quality on the 4 real ClearGrasp D435 frames: RMSE / delta1.05 of FDC, ours with geometric, learned and oracle
   cues, and the transparent-mask IoU of the geometric and learned cues per frame.
3. --update-card writes these numbers into the shipped model's card (data/models/cues.card.yaml).
4. --choose-prior DIR: the study that chose LearnedCues.depth_prior_weight: RMSE / delta1.05 of the learned-cue
   completion for each weight on frames 100-139 of the held-out renders in DIR (seed 9001; frames no evaluation
   uses), the lowest RMSE chosen, ties (within 0.5 mm) going to the higher delta1.05.
Run: .venv/bin/python bench/learned_cues.py [--repeats 7] [--model data/models/cues.onnx] [--update-card]
     [--choose-prior ../renders/heldout]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path


REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))
SHARED = REPO.parent / "shared" / "data"

from dataclasses import replace  # noqa: E402

from calib.files import atomic_write_text, dump_yaml  # noqa: E402
from grasp.depth.cues import GeometricCues  # noqa: E402
from grasp.depth.dataset import load_frame, open_dataset  # noqa: E402
from grasp.depth.evaluate import evaluate  # noqa: E402
from grasp.depth.learned_cues import DEFAULT_MODEL, LearnedCues  # noqa: E402
from grasp.depth.metrics import image_metrics, mask_iou, mean_metrics  # noqa: E402
from grasp.depth.pipeline import complete, resize_nearest  # noqa: E402
from grasp.learning.card import card_path, read_model_card  # noqa: E402


def median_seconds(function, repeats: int) -> float:
    """Median wall time (s) of repeated calls."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def speed(model: Path, repeats: int) -> dict:
    """Inference and whole-completion times on the real frames resized to 320x240-class frames."""
    dataset = open_dataset(SHARED / "cleargrasp_real_val_d435")
    frame = load_frame(dataset, dataset.frames[0])
    size = (320, 180)
    rgb = resize_nearest(frame.rgb, size)
    raw = resize_nearest(frame.raw_depth, size)
    small = type(frame)(frame.name, rgb, raw, frame.intrinsics.scaled(*size))
    learned, geometric = LearnedCues(model, network_width_px=320), GeometricCues()
    learned.cues_for(small)
    cues = learned.cues_for(small)
    inference = median_seconds(lambda: learned.cues_for(small), repeats)
    reference = median_seconds(lambda: geometric.cues_for(small), repeats)
    whole = median_seconds(lambda: complete(rgb, raw, small.intrinsics, learned.cues_for(small)), repeats)
    print(f"learned cues at 320x180: {1000 * inference:.1f} ms per frame (goal <= 100 ms); geometric cues "
          f"{1000 * reference:.1f} ms (ratio {inference / reference:.2f}); whole completion {1000 * whole:.1f} ms "
          f"(goal <= 250 ms); mask {int(cues.mask.sum())} px")
    return {"inference_ms": round(1000 * inference, 1), "whole_completion_ms": round(1000 * whole, 1),
            "geometric_cues_ms": round(1000 * reference, 1)}


def quality(model: Path) -> dict:
    """Table rows and per-frame mask IoU on the real ClearGrasp frames."""
    folder = SHARED / "cleargrasp_real_val_d435"
    dataset = open_dataset(folder)
    learned, geometric = LearnedCues(model), GeometricCues()
    ious = {}
    for files in dataset.frames:
        frame = load_frame(dataset, files)
        ious[files.prefix] = {"geometric": round(mask_iou(geometric.cues_for(frame).mask, frame.truth.mask), 3),
                              "learned": round(mask_iou(learned.cues_for(frame).mask, frame.truth.mask), 3)}
        print(f"  {files.prefix}: mask IoU geometric {ious[files.prefix]['geometric']:.3f}, learned "
              f"{ious[files.prefix]['learned']:.3f}")
    names = ("fdc", "ours-geometric", "ours-learned", "ours-oracle")
    table = evaluate(folder, names, learned_model=model)
    for name in names:
        print(f"  {name:16} RMSE {table[name]['rmse']:.3f} m  delta1.05 {table[name]['delta105']:.1f} %")
    return {"real_cleargrasp_d435": {name: {"rmse_m": round(table[name]["rmse"], 4),
                                             "delta105_pct": round(table[name]["delta105"], 2)} for name in names},
            "mask_iou_real": ious}


PRIOR_WEIGHTS = (0.0, 1.0, 3.0, 10.0, 30.0, 100.0)
SELECTION_FRAMES = slice(100, 140)
RMSE_TIE_M = 0.0005


def choose_prior(model: Path, folder: Path) -> float:
    """Print the learned-cue completion's RMSE / delta1.05 per depth-prior weight on the selection frames of the
    held-out renders, and return the weight chosen (see the module docstring)."""
    dataset = open_dataset(folder)
    scores = {weight: [] for weight in PRIOR_WEIGHTS}
    learned = LearnedCues(model)
    for files in dataset.frames[SELECTION_FRAMES]:
        frame = load_frame(dataset, files)
        if frame.truth is None or not frame.truth.mask.any():
            continue
        cues = learned.cues_for(frame)
        for weight in PRIOR_WEIGHTS:
            depth = complete(frame.rgb, frame.raw_depth, frame.intrinsics, replace(cues, depth_prior_weight=weight))
            metrics = image_metrics(depth, frame.truth.depth, frame.truth.mask)
            if metrics is not None:
                scores[weight].append(metrics)
    table = {weight: mean_metrics(values) for weight, values in scores.items()}
    best_rmse = min(row["rmse"] for row in table.values())
    chosen = max((w for w, row in table.items() if row["rmse"] <= best_rmse + RMSE_TIE_M),
                 key=lambda w: table[w]["delta105"])
    print(f"depth-prior weight on {table[chosen]['images']} selection frames of {folder} (frames "
          f"{SELECTION_FRAMES.start}-{SELECTION_FRAMES.stop - 1}):")
    for weight, row in table.items():
        mark = "  <- chosen" if weight == chosen else ""
        print(f"  weight {weight:6.1f}: RMSE {row['rmse']:.4f} m  delta1.05 {row['delta105']:.1f} %{mark}")
    return chosen


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--model", type=Path, default=DEFAULT_MODEL)
    parser.add_argument("--update-card", action="store_true")
    parser.add_argument("--choose-prior", type=Path, metavar="DIR", help="held-out renders to choose the depth "
                        "prior's weight on")
    args = parser.parse_args()
    if args.choose_prior:
        if not args.choose_prior.is_dir():
            print(f"{args.choose_prior}: no such folder of held-out renders", file=sys.stderr)
            return 2
        choose_prior(args.model, args.choose_prior)
        return 0
    if not (SHARED / "cleargrasp_real_val_d435").is_dir():
        print(f"{SHARED / 'cleargrasp_real_val_d435'} is absent: nothing to measure", file=sys.stderr)
        return 2
    metrics = {"speed": speed(args.model, args.repeats), **quality(args.model)}
    if args.update_card:
        card = read_model_card(args.model)
        card["metrics"] = {**card.get("metrics", {}), **metrics}
        atomic_write_text(card_path(args.model), dump_yaml(card))
        print(f"updated {card_path(args.model)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
