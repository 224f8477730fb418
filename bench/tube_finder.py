"""Benchmark: the tube finder on held-out photoreal rack scenes (grasp render-scenes, seed 9001).

For each depth source (ground-truth depth; ours with learned, oracle and geometric cues; FDC alone; ours with
learned and oracle cues again with the finder also searching their silhouettes) the finder runs with the scene's
rack description: recall of the visible tubes, median and 95th percentile of the found tubes' top-centre errors,
refused scenes; then the calibration curve (confidence against the observed error) and the finder's time per
frame against the rack-less search in the same process. Last, the single-view bound of the silhouettes: each true
top placed from its exact pixel and its hole's axis alone (the axis's tilt across the view is seen, its tilt
along the view is not): the best the silhouettes of one frame can do without correct depth of the glass.
With --fit DIR it instead fits the confidence map (grasp.tubes.calibration) on the training renders in DIR and
writes data/tube_finder/confidence.yaml.

With --views K it instead measures the multi-view fusion (grasp.tubes.evaluate_views) on multi-view rack scenes
(`grasp render-scenes --views K`) for 1..K views and each cue source, with the hand-eye error our own pipeline
reaches injected: a calibration solved by calib's hand-eye pipeline from rendered views of the mount gives the
1-sigma, and each scene's fusion gets a mount perturbed by a draw from it.

Run: .venv/bin/python bench/tube_finder.py [--scenes ../renders/heldout] [--count 100] [--fit ../renders/train]
     .venv/bin/python bench/tube_finder.py --views 4 --scenes ../renders/heldout-views [--sources learned,oracle]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from bench.machine_load import load_average  # noqa: E402
from calib.files import atomic_write_text, dump_yaml, load_mapping, utc_now_iso  # noqa: E402
from grasp.depth.dataset import TUBES_SUFFIX, load_frame, open_dataset  # noqa: E402
from grasp.depth.evaluate import method_depth_sources  # noqa: E402
from grasp.tubes import calibration  # noqa: E402
from grasp.tubes.evaluate import format_calibration, format_tube_table, read_scene_truth, tube_centre_errors  # noqa: E402
from grasp.tubes.rack import RackPose  # noqa: E402
from grasp.tubes.tops import TubeTopOptions, find_tube_tops  # noqa: E402

COMPLETED = ["ours-learned", "ours-oracle", "ours-geometric", "fdc"]
SILHOUETTES = ["ours-learned", "ours-oracle"]


def depth_sources(names=COMPLETED, silhouettes=SILHOUETTES) -> dict:
    """{label: frame -> depth}: the ground truth and the named completion methods, and those methods again with
    the finder also searching their cues' silhouettes."""
    with_cues = method_depth_sources(silhouettes, with_cues=True)
    return {"ground truth": lambda frame: np.nan_to_num(frame.truth.depth), **method_depth_sources(names),
            **{f"{name} + silhouettes": source for name, source in with_cues.items()}}


def fit(folder: Path, count: int) -> None:
    """Fit the confidence map on the first `count` scenes of a training folder and write it."""
    start = time.perf_counter()
    results = tube_centre_errors(folder, depth_sources(), limit=count)
    tops = [t for r in results.values() for t in r["tops"]]
    fitted = calibration.fit_confidence([t[2] for t in tops], [t[1] for t in tops])
    record = {"a": round(fitted.a, 5), "b": round(fitted.b, 5), "close_m": calibration.CLOSE_M,
              "fitted_on": {"folder": os.path.relpath(folder, REPO), "scenes": count, "sources": list(results),
                            "tops": len(tops)},
              "command": f"bench/tube_finder.py --fit {os.path.relpath(folder, REPO)} --fit-count {count}",
              "created": utc_now_iso()}
    atomic_write_text(calibration.CONFIDENCE_FILE, dump_yaml(record))
    print(f"fitted the confidence map on {len(tops)} tops of {count} scenes in {time.perf_counter() - start:.0f} s: "
          f"a {fitted.a:.3f}, b {fitted.b:.3f} -> {calibration.CONFIDENCE_FILE.relative_to(REPO)}")


def bench_time(folder: Path, count: int) -> None:
    """The finder's time per frame on ground-truth depth, with the rack against the rack-less search."""
    dataset = open_dataset(folder)
    frames = []
    for files in dataset.frames[:count]:
        frame = load_frame(dataset, files)
        rack = read_scene_truth(dataset.folder / (files.prefix + TUBES_SUFFIX), frame).rack
        if rack is not None:
            frames.append((frame, rack))
    timings = {"rack": 0.0, "rack-less (reference)": 0.0}
    for frame, rack in frames:
        depth = np.nan_to_num(frame.truth.depth)
        for label, given in (("rack", rack), ("rack-less (reference)", None)):
            start = time.process_time()
            find_tube_tops(depth, frame.intrinsics, TubeTopOptions(), given)
            timings[label] += time.process_time() - start
    per_frame = {k: 1000 * v / max(1, len(frames)) for k, v in timings.items()}
    print(f"\n== finder time per {frames[0][0].rgb.shape[1]}x{frames[0][0].rgb.shape[0]} frame (CPU, ground-truth "
          f"depth, {len(frames)} rack scenes): with the rack {per_frame['rack']:.0f} ms, rack-less "
          f"{per_frame['rack-less (reference)']:.0f} ms ({per_frame['rack'] / per_frame['rack-less (reference)']:.2f}x)")


def single_view_bound(folder: Path, count: int) -> None:
    """Print the top-centre error (mm) of placing each true top from its exact pixel ray and its hole's axis with
    no tilt along the view: the point of the ray in the plane through the hole's centre spanned by the rack's
    normal and the direction across the view."""
    errors = []
    dataset = open_dataset(folder)
    for files in dataset.frames[:count]:
        path = dataset.folder / (files.prefix + TUBES_SUFFIX)
        data = load_mapping(path, "tube ground truth")
        if not data.get("rack"):
            continue
        T_cam_rack = np.asarray(data["rack"]["T_cam_rack"], dtype=float)
        truth = read_scene_truth(path, load_frame(dataset, files))
        holes = RackPose(T_cam_rack, truth.rack, 0).holes_cam()
        normal = T_cam_rack[:3, 2]
        for tube, true in zip(data["tubes"], truth.tubes):
            if not true.visible:
                continue
            top = np.asarray(tube["top_centre_cam_m"], dtype=float)
            foot = holes[tube["hole"][0] * truth.rack.cols + tube["hole"][1]]
            across = np.cross(foot, normal)
            plane_normal = np.cross(normal, across / np.linalg.norm(across))
            ray = top / np.linalg.norm(top)
            errors.append(np.linalg.norm(ray * (foot @ plane_normal) / (ray @ plane_normal) - top))
    errors_mm = 1000 * np.array(errors)
    print(f"\n== single-view bound ({len(errors)} visible tubes): exact top pixel + hole axis, unseen tilt along the view "
          f"taken as 0: median {np.median(errors_mm):.1f} mm, p90 {np.percentile(errors_mm, 90):.1f}, p95 "
          f"{np.percentile(errors_mm, 95):.1f} (goal: median 3, p95 6)")


def views_benchmark(folder: Path, views: int, count: int, sources: list[str], fit_sigma: bool = False,
                    learned_model: Path | None = None) -> None:
    """The multi-view table and calibration curves (see the module docstring); with fit_sigma, the fusion's own
    covariance is measured and its per-source, per-K sigma scales are written to the shipped file; learned_model
    (.onnx) replaces the shipped cue model."""
    import tempfile

    from calib.handeye.handeye_file import read_handeye_file
    from grasp.depth.evaluate import build_methods
    from grasp.pick.trial_calibration import calibrate_for_mount, sample_camera_file
    from grasp.tubes.evaluate_views import evaluate_views, format_views_calibration, format_views_table
    from sim.handeye_cell import T_EE_CAM_TRUE

    with tempfile.TemporaryDirectory() as work:
        _, handeye_path, errors = calibrate_for_mount(T_EE_CAM_TRUE, sample_camera_file(work), Path(work) / "cal", 5)
        handeye = read_handeye_file(handeye_path)
    sigma = (float(np.max(handeye.sigma_translation_m)), float(np.max(handeye.sigma_rotation_rad)))
    print(f"hand-eye from our pipeline: 1-sigma {1e3 * sigma[0]:.3f} mm, {np.degrees(sigma[1]):.4f} deg (its "
          f"error against the truth: {1e3 * errors['translation_error_m']:.3f} mm, "
          f"{np.degrees(errors['rotation_error_rad']):.4f} deg)")
    methods = build_methods(learned_model=learned_model)
    chosen = {name: methods[f"ours-{name}"] for name in sources}
    start = time.perf_counter()
    results = evaluate_views(folder, chosen, T_EE_CAM_TRUE, sigma, views, count,
                             progress=lambda name: print(f"  {name}", flush=True),
                             sigma_scales={} if fit_sigma else None)
    print(f"\n== multi-view fusion on {count} scenes of {folder} ({time.perf_counter() - start:.0f} s, load "
          f"{load_average(1)}); recall: present and within 5 mm, of the tubes whose top at least min(2, K) of the "
          f"K views see")
    print(format_views_table(results))
    print("\n== calibration: the tops' error against their fused 1-sigma (the larger of horizontal and vertical)")
    print(format_views_calibration(results))
    if fit_sigma:
        write_sigma_scales(results, folder, count)


def write_sigma_scales(results: dict, folder: Path, count: int) -> None:
    """Store each source's fitted sigma scale per view count, with the provenance, in the shipped file."""
    from calib.files import atomic_write_text, dump_yaml, utc_now_iso
    from grasp.tubes.sigma_scale import SIGMA_SCALE_FILE

    sources = {f"{name}": {"k_by_views": [round(s["sigma_scale"], 3) for s in per_k.values()],
                           "tops_by_views": [s["tubes"] for s in per_k.values()]} for name, per_k in results.items()}
    views = len(next(iter(results.values())))
    record = {"sources": sources, "fitted_on": {"folder": str(folder), "scenes": count},
              "command": f"bench/tube_finder.py --views {views} --scenes {folder} --count {count} --fit-sigma",
              "created": utc_now_iso()}
    atomic_write_text(SIGMA_SCALE_FILE, dump_yaml(record))
    print(f"wrote {SIGMA_SCALE_FILE}")


def main() -> int:
    """Fit the confidence map (--fit), or evaluate the finder on the held-out scenes."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=Path, default=REPO.parent / "renders" / "heldout")
    parser.add_argument("--count", type=int, default=100)
    parser.add_argument("--fit", type=Path, help="training renders to fit the confidence map on")
    parser.add_argument("--fit-count", type=int, default=60)
    parser.add_argument("--colour", action="store_true", help="also run the finder with the colour rim check")
    parser.add_argument("--views", type=int, help="measure the multi-view fusion with 1..K views instead")
    parser.add_argument("--sources", default="learned,geometric,oracle", help="cue sources of --views")
    parser.add_argument("--learned-model", type=Path, help="with --views: a candidate cue model (.onnx) instead of "
                        "the shipped one")
    parser.add_argument("--fit-sigma", action="store_true", help="with --views: fit the per-source sigma scales on "
                        "--scenes (tuning scenes only) and write data/tube_finder/sigma_scale.yaml")
    args = parser.parse_args()
    print(f"load average {load_average(1)}")
    if args.views:
        views_benchmark(args.scenes, args.views, args.count, args.sources.split(","), args.fit_sigma,
                        args.learned_model)
        return 0
    if args.fit:
        fit(args.fit, args.fit_count)
        return 0
    start = time.perf_counter()
    sources = depth_sources()
    results = tube_centre_errors(args.scenes, sources, limit=args.count)
    if args.colour:
        oracle = {"ours-oracle + colour": method_depth_sources(["ours-oracle"])["ours-oracle"]}
        results.update(tube_centre_errors(args.scenes, oracle, limit=args.count, use_rgb=True))
    print(f"\n== tube finder on {args.count} held-out scenes of {args.scenes} ({time.perf_counter() - start:.0f} s); "
          f"found: a confident (>= {TubeTopOptions().min_confidence}) top within 10 mm; median/p95 over the found "
          f"tubes; target: the highest confident top")
    print(format_tube_table(results))
    print("\n== calibration: confidence (estimated P(error <= 3 mm)) against the observed error of every top")
    print(format_calibration(results))
    bench_time(args.scenes, min(args.count, 20))
    single_view_bound(args.scenes, args.count)
    return 0


if __name__ == "__main__":
    sys.exit(main())
