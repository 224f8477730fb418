"""Benchmark: fewer path-tracing samples with Open Image Denoise against the default 48 spp, judged by the learned
cues.

Renders the same held-out rack scenes (`grasp render-scenes`, seed 9100, racks only, 320x240; never the training
seed nor the held-out set of seed 9001) at each setting (spp, denoised or not). The scenes, the camera's look and
the raw depth are identical across settings (they come from the frame's generator), only the path-traced colour
differs. Per setting: render seconds per frame (median, the whole frame: ground truth, path tracing, denoising,
writing), then on each frame the shipped cue network (LearnedCues, colour only): the mask IoU against the true
mask (grasp.depth.metrics.mask_iou), the learned-cue completion's RMSE and delta1.05 inside the mask
(grasp.depth.evaluate's ours-learned, grasp.depth.metrics.image_metrics) and the tube finder on that depth with the
cues' silhouettes and the scene's rack (grasp.tubes.evaluate.score_scene): recall of the visible tubes and the
top-centre errors of the tubes found (quartiles). Differences against 48 spp are paired per frame: mean +- 2
standard errors; 96 spp shows how far the metrics move when the default's noise halves.

Frames already rendered in --out are kept (render-scenes resumes), with the times recorded when they were made.
Run: .venv/bin/python bench/denoise_spp.py [--out ../renders/denoise-spp] [--scenes 10]
     [--settings 48,96,16,8,16d,8d,4d]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from bench.machine_load import load_average  # noqa: E402
from calib.files import atomic_write_text, dump_yaml, load_mapping  # noqa: E402
from grasp.depth.dataset import TUBES_SUFFIX, load_frame, open_dataset  # noqa: E402
from grasp.depth.evaluate import method_depth_sources  # noqa: E402
from grasp.depth.metrics import image_metrics, mask_iou  # noqa: E402
from grasp.tubes.evaluate import read_scene_truth, score_scene  # noqa: E402
from grasp.tubes.tops import TubeTopOptions  # noqa: E402
from sim.photoreal.dataset import RACKS_ONLY, render_scenes  # noqa: E402

SEED = 9100
SIZE_PX = (320, 240)
BASELINE = "48"
TIMES_FILE = "render-seconds.yaml"


def parse_setting(text: str) -> tuple[int, bool]:
    """'16' -> (16, False), '16d' -> (16, True): samples per pixel, denoised."""
    return int(text.rstrip("d")), text.endswith("d")


def render(out: Path, setting: str, scenes: int) -> list[float]:
    """Render the scenes of one setting into out/SETTING (keeping frames already there); the render seconds of each
    frame, as recorded when it was made."""
    spp, denoise = parse_setting(setting)
    folder = out / setting
    times_path = folder / TIMES_FILE
    times = load_mapping(times_path, "render times") if times_path.is_file() else {}
    last = [time.perf_counter()]

    def progress(prefix):
        now = time.perf_counter()
        times[prefix] = round(now - last[0], 3)
        last[0] = now
        atomic_write_text(times_path, dump_yaml(times))
        print(f"  {setting}: {prefix} {times[prefix]:.1f} s", flush=True)

    render_scenes(folder, scenes, SEED, jobs=1, size_px=SIZE_PX, spp=spp, progress=progress, mix=RACKS_ONLY,
                  denoise=denoise)
    return [times[prefix] for prefix in sorted(times)[:scenes]]


def frame_scores(folder: Path, scenes: int) -> dict[str, np.ndarray]:
    """Per frame: mask IoU, completion RMSE (mm) and delta1.05 (%), tube recall (%), found tubes' errors (mm)."""
    dataset = open_dataset(folder, written_marker=TUBES_SUFFIX)
    source = method_depth_sources(["ours-learned"], with_cues=True)["ours-learned"]
    rows = {"iou": [], "rmse_mm": [], "delta105": [], "recall": [], "errors_mm": []}
    for files in dataset.frames[:scenes]:
        frame = load_frame(dataset, files)
        truth = read_scene_truth(dataset.folder / (files.prefix + TUBES_SUFFIX), frame)
        depth, cues = source(frame)
        rows["iou"].append(mask_iou(cues.mask, frame.truth.mask))
        metrics = image_metrics(depth, frame.truth.depth, frame.truth.mask)
        rows["rmse_mm"].append(1000 * metrics["rmse"] if metrics else np.nan)
        rows["delta105"].append(metrics["delta105"] if metrics else np.nan)
        scored = score_scene(depth, frame, truth.tubes, TubeTopOptions(), rack=truth.rack, cues=cues)
        rows["recall"].append(100.0 * scored["found"] / scored["visible"] if scored["visible"] else np.nan)
        rows["errors_mm"].extend(1000 * e for e in scored["errors_m"])
    return {key: np.array(values, dtype=float) for key, values in rows.items()}


def paired(values: np.ndarray, baseline: np.ndarray) -> str:
    """Mean per-frame difference from the baseline +- 2 standard errors (frames where both are defined)."""
    both = np.isfinite(values) & np.isfinite(baseline)
    d = values[both] - baseline[both]
    if d.size < 2:
        return "n/a"
    return f"{d.mean():+.3f}+-{2 * d.std(ddof=1) / np.sqrt(d.size):.3f}"


def quartiles(values: np.ndarray) -> str:
    """'q1 / median / q3' of the values, or n/a."""
    return " / ".join(f"{q:.2f}" for q in np.percentile(values, [25, 50, 75])) if values.size else "n/a"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=REPO.parent / "renders" / "denoise-spp")
    parser.add_argument("--scenes", type=int, default=10)
    parser.add_argument("--settings", default="48,96,16,8,16d,8d,4d",
                        help="comma-separated spp, a trailing d for denoised; 48 (the default) is the baseline")
    args = parser.parse_args()
    settings = args.settings.split(",")
    if BASELINE not in settings or not all(s.rstrip("d").isdigit() for s in settings) or args.scenes < 2:
        print("--settings must be spp values (a trailing d: denoised) including 48, --scenes at least 2",
              file=sys.stderr)
        return 2
    started, load_at_start = time.process_time(), load_average()
    times = {setting: render(args.out, setting, args.scenes) for setting in settings}
    scores = {setting: frame_scores(args.out / setting, args.scenes) for setting in settings}
    base, base_time = scores[BASELINE], float(np.median(times[BASELINE]))
    commit = subprocess.run(["git", "describe", "--always", "--dirty"], cwd=REPO, capture_output=True,
                            text=True).stdout.strip()
    print(f"\ncommand: {' '.join(sys.argv)}\ncommit {commit}, load {load_at_start} at the start, {load_average()} at "
          f"the end (1/5/15 min), {args.scenes} rack "
          f"scenes of seed {SEED} at {SIZE_PX[0]}x{SIZE_PX[1]}, learned cues (shipped model); differences from "
          f"{BASELINE} spp paired per frame, mean +- 2 SE")
    header = (f"{'setting':12}{'s/frame':>8}{'time/48':>8}{'mask IoU':>9}{'dIoU':>15}{'RMSE mm':>8}{'dRMSE':>15}"
              f"{'d1.05 %':>8}{'recall %':>9}{'drecall':>16}{'found':>6}{'error mm, quartiles':>21}")
    print(header)
    for setting in settings:
        s, seconds = scores[setting], float(np.median(times[setting]))
        spp, denoise = parse_setting(setting)
        print(f"{f'{spp} spp' + (' + OIDN' if denoise else ''):12}{seconds:8.2f}{seconds / base_time:8.2f}"
              f"{np.nanmean(s['iou']):9.3f}{paired(s['iou'], base['iou']):>15}{np.nanmean(s['rmse_mm']):8.1f}"
              f"{paired(s['rmse_mm'], base['rmse_mm']):>15}{np.nanmean(s['delta105']):8.1f}"
              f"{np.nanmean(s['recall']):9.1f}{paired(s['recall'], base['recall']):>16}{s['errors_mm'].size:6d}"
              f"{quartiles(s['errors_mm']):>21}")
    print(f"CPU time of this run: {time.process_time() - started:.0f} s (this process; frames already in "
          f"{args.out} were not re-rendered)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
