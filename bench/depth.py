"""Benchmark: transparent-tube perception.

1. FDC per 640x480 frame on one core, beside a naive hole fill (scipy griddata, nearest and linear).
2. The global optimisation at 256x144 and 320x240: our block-preconditioned conjugate gradients beside the
   reference direct solve (scipy spsolve, SuperLU with its default ordering), on the depth2depth sample and on a
   synthetic tube scene; and the depth2depth parity.
3. The Table 1/2-style evaluation on the four real ClearGrasp frames, the three ClearGrasp synthetic frames, and
   >= 50 synthetic tube scenes generated into a temporary folder.
4. The tube-centre error against the ground truth of the synthetic scenes, for raw depth, FDC and ours.

Timings are medians of interleaved repeats (the machine is shared and noisy), measured with BLAS and OpenCV on one
thread. Run: .venv/bin/python bench/depth.py [--scenes 50] [--repeats 7] [--sections fdc solver tables tubes]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import cv2
import h5py
import numpy as np
import scipy.sparse.linalg as spla
from scipy.interpolate import griddata
from threadpoolctl import threadpool_limits

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))
SHARED = REPO.parent / "shared" / "data"

from grasp.depth.camera import Intrinsics  # noqa: E402
from grasp.depth.cues import OracleCues  # noqa: E402
from grasp.depth.dataset import load_frame, open_dataset  # noqa: E402
from grasp.depth.evaluate import evaluate, format_table, method_depth_sources  # noqa: E402
from grasp.depth.fdc import fdc_complete  # noqa: E402
from grasp.depth.global_opt import build_system, occlusion_weight, solve_system  # noqa: E402
from grasp.depth.pipeline import resize_nearest  # noqa: E402
from grasp.tubes.evaluate import tube_centre_errors  # noqa: E402
from sim.tube_scenes import generate_tube_scenes  # noqa: E402


def median_time(function, repeats: int, clock=time.perf_counter) -> float:
    """Median time (s) of `repeats` calls on `clock` (wall time by default; time.process_time for CPU time)."""
    times = []
    for _ in range(repeats):
        start = clock()
        function()
        times.append(clock() - start)
    return statistics.median(times)


def griddata_fill(depth: np.ndarray, method: str) -> np.ndarray:
    """The naive reference fill: scipy griddata over the missing pixels from all valid ones."""
    valid = depth > 0
    rows, cols = np.nonzero(valid)
    holes = np.nonzero(~valid)
    out = depth.copy()
    out[holes] = griddata((rows, cols), depth[valid], holes, method=method, fill_value=0.0)
    return out


def bench_fdc(scene_dir: Path, repeats: int) -> None:
    """FDC against griddata on a synthetic 640x480 raw frame."""
    dataset = open_dataset(scene_dir)
    raw = load_frame(dataset, dataset.frames[0]).raw_depth
    print(f"\n== FDC, 640x480 frame ({100 * np.mean(raw <= 0):.1f} % missing), one core")
    t_fdc = median_time(lambda: fdc_complete(raw), 10 * repeats)
    t_cpu = median_time(lambda: fdc_complete(raw), 10 * repeats, time.process_time)
    t_near = median_time(lambda: griddata_fill(raw, "nearest"), max(1, repeats // 3))
    t_lin = median_time(lambda: griddata_fill(raw, "linear"), 1)
    print(f"  FDC (ours)               {1000 * t_fdc:8.2f} ms wall, {1000 * t_cpu:.2f} ms CPU   goal < 5 ms: "
          f"{'met' if t_cpu < 0.005 else 'NOT met'} (on CPU time)")
    print(f"  griddata nearest (ref)   {1000 * t_near:8.2f} ms   ({t_near / t_fdc:.0f}x slower)")
    print(f"  griddata linear (ref)    {1000 * t_lin:8.2f} ms   ({t_lin / t_fdc:.0f}x slower)")


def depth2depth_inputs():
    """The depth2depth sample: input depth, normals (our axes), occlusion weight, expected output, intrinsics."""
    folder = SHARED / "depth2depth_sample"
    depth = cv2.imread(str(folder / "input-depth.png"), cv2.IMREAD_UNCHANGED).astype(np.float64) / 4000
    expected = cv2.imread(str(folder / "expected-output-depth.png"), cv2.IMREAD_UNCHANGED).astype(np.float64) / 4000
    weight = cv2.imread(str(folder / "occlusion-weight.png"), cv2.IMREAD_UNCHANGED).astype(np.float64) / 1000
    with h5py.File(folder / "normals.h5", "r") as stream:
        stored = stream["result"][()]
    normals = np.stack([stored[0], stored[2], -stored[1]], axis=-1)
    # depth2depth counts image rows from the bottom: its cy = 72 is row 143 - 72 in OpenCV's convention
    return depth, normals, weight, expected, Intrinsics(185.0, 185.0, 128.0, 143.0 - 72.0, 256, 144)


def bench_solver(scene_dir: Path, repeats: int) -> None:
    """PCG against the direct SuperLU solve, at 256x144 and 320x240."""
    depth, normals, weight, expected, intrinsics = depth2depth_inputs()
    dataset = open_dataset(scene_dir)
    frame = load_frame(dataset, dataset.frames[0])
    cues = OracleCues().cues_for(frame)
    cases = []
    for size in ((256, 144), (320, 240)):
        cases.append((f"depth2depth sample at {size[0]}x{size[1]}", resize_nearest(depth, size),
                      resize_nearest(normals.astype(np.float32), size), resize_nearest(weight, size),
                      intrinsics.scaled(*size)))
        removed = cv2.dilate(resize_nearest(cues.mask, size).astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
        cases.append((f"tube scene at {size[0]}x{size[1]}",
                      np.where(removed, 0.0, resize_nearest(np.nan_to_num(frame.truth.depth), size)),
                      resize_nearest(cues.normals.astype(np.float32), size),
                      occlusion_weight(resize_nearest(cues.boundary_probability, size)),
                      frame.intrinsics.scaled(*size)))
    print("\n== global optimisation (build + solve), one core; reference: scipy spsolve (SuperLU, COLAMD)")
    for label, d, n, w, K in cases:
        def ours():
            """Build and solve with our PCG."""
            N, g = build_system(d, n, w, K)
            return solve_system(N, g, d.ravel() > 0, "pcg")

        def reference():
            """Build and solve with scipy's default direct solver."""
            N, g = build_system(d, n, w, K)
            with threadpool_limits(limits=1, user_api="blas"):
                return spla.spsolve(N.tocsc(), g)

        t_ours, t_ref = median_time(ours, repeats), median_time(reference, max(1, repeats // 2))
        t_cpu = median_time(ours, repeats, time.process_time)
        difference_mm = 1000 * np.max(np.abs(ours() - reference()))
        goal = f"   goal < 150 ms: {'met' if t_cpu < 0.150 else 'NOT met'} (CPU)" if "320x240" in label else ""
        print(f"  {label:30} ours {1000 * t_ours:6.1f} ms wall {1000 * t_cpu:6.1f} ms CPU   reference "
              f"{1000 * t_ref:6.1f} ms ({t_ref / t_ours:.1f}x)   max diff {difference_mm:.1e} mm   holes "
              f"{100 * np.mean(d <= 0):.0f} %{goal}")
    N, g = build_system(depth, normals, weight, intrinsics)
    parity = np.mean(np.abs(solve_system(N, g, depth.ravel() > 0).reshape(depth.shape) - expected))
    print(f"  depth2depth parity: MAE {1000 * parity:.3f} mm against the C++ solver's expected output (goal <= 0.5)")


def bench_tables(scene_dir: Path) -> None:
    """The Table 1/2-style tables on the real ClearGrasp frames and on the synthetic scenes."""
    for label, folder in (("4 real ClearGrasp D435 frames (cleargrasp_real_val_d435)",
                           SHARED / "cleargrasp_real_val_d435"),
                          ("3 ClearGrasp synthetic frames (square-plastic-bottle-val)",
                           SHARED / "cleargrasp_synthetic_val_sample" / "square-plastic-bottle-val"),
                          (f"{len(open_dataset(scene_dir).frames)} synthetic tube scenes", scene_dir)):
        start = time.perf_counter()
        results = evaluate(folder)
        print(f"\n== depth completion on {label} ({time.perf_counter() - start:.0f} s)")
        print(format_table(results))


def bench_tube_centres(scene_dir: Path) -> None:
    """Tube-centre errors for raw depth, FDC and ours."""
    sources = {"raw": lambda frame: frame.raw_depth,
               **method_depth_sources(["fdc", "ours-oracle", "ours-geometric"]),
               "ground truth": lambda frame: np.nan_to_num(frame.truth.depth)}
    start = time.perf_counter()
    results = tube_centre_errors(scene_dir, sources)
    print(f"\n== tube-centre error on the synthetic scenes ({time.perf_counter() - start:.0f} s). target: highest "
          f"top with confidence >= 0.5 (else refused), error to the nearest visible tube; highest: it is the highest "
          f"tube; forced: the highest top found whatever its confidence; recall: visible tubes with a confident top "
          f"within 10 mm")
    print(f"{'depth':16}{'scenes':>7}{'refused':>9}{'target median mm':>18}{'<=10 mm %':>11}{'highest %':>11}"
          f"{'forced median mm':>18}{'recall %':>10}")
    for name, r in results.items():
        print(f"{name:16}{r['scenes']:7d}{r['refused']:9d}{r['target_median_mm']:18.1f}"
              f"{r['target_within_10mm_pct']:11.1f}{r['highest_pct']:11.1f}{r['forced_median_mm']:18.1f}"
              f"{r['recall_pct']:10.1f}")


def main() -> int:
    """Generate the scenes into a temporary folder and run every section."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=50, help="synthetic scenes to generate (>= 50 for the table)")
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--seed", type=int, default=20261215)
    parser.add_argument("--sections", nargs="+", choices=["fdc", "solver", "tables", "tubes"],
                        default=["fdc", "solver", "tables", "tubes"])
    args = parser.parse_args()
    cv2.setNumThreads(1)
    with tempfile.TemporaryDirectory() as tmp, threadpool_limits(limits=1):
        scene_dir = Path(tmp) / "tube_scenes"
        start = time.perf_counter()
        generate_tube_scenes(scene_dir, args.scenes, args.seed)
        print(f"generated {args.scenes} synthetic 640x480 tube scenes (seed {args.seed}) in "
              f"{time.perf_counter() - start:.0f} s")
        sections = {"fdc": lambda: bench_fdc(scene_dir, args.repeats),
                    "solver": lambda: bench_solver(scene_dir, args.repeats),
                    "tables": lambda: bench_tables(scene_dir), "tubes": lambda: bench_tube_centres(scene_dir)}
        for name in args.sections:
            sections[name]()
    return 0


if __name__ == "__main__":
    sys.exit(main())
