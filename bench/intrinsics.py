"""Benchmark: `calib intrinsics` against a plain sequential OpenCV loop on the same images.

The plain loop is what the OpenCV tutorial does: imread, findChessboardCorners, cornerSubPix(11x11), then
calibrateCamera. Ours is the library call behind `calib intrinsics` in its two stages: detection (parallel, grid-sized
refinement, false-grid checks) and the solve (calibrateCameraExtended with outlier rejection, the weak-data checks,
the projection uncertainty and cross-validation maps) plus writing camera.yaml. The PNG report is timed apart
(`--no-report` skips it). Each is run several times, interleaved in this one process, and the medians are compared,
because the machine is noisy; the load average is printed with them.

Ratios printed, all against the plain loop's whole time (its detection and calibrateCamera):
- solve: our solve and camera.yaml, on our detections (detection is not part of it); goal <= 0.60;
- end to end: our detection, solve and camera.yaml (the ratio this benchmark has always printed).

Sets: OpenCV's left01..14 (from /work/shared, when present), the embedded sample boards (24 views, 640 x 480) and
100 views at 1280 x 720 rendered by `sim.sample_intrinsics` into a temporary folder (`--large-views 0` skips it).

Run: .venv/bin/python bench/intrinsics.py [--repeats 5] [--large-views 100]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from calib.boards import DEFAULT_BOARD_FILE, board_from_pattern, load_board  # noqa: E402
from calib.intrinsics.image_set import list_images  # noqa: E402
from calib.intrinsics.pipeline import calibrate_from_images  # noqa: E402
from calib.intrinsics.records import write_intrinsics_outputs  # noqa: E402

LARGE_SIZE_PX = (1280, 720)
LARGE_SUPERSAMPLE = 4  # the embedded set's 8 would take ~4x longer to render at 1280 x 720
LARGE_SEED = 20261221


def clock() -> np.ndarray:
    """(wall, CPU) seconds now: perf_counter and this process's CPU time over all its threads."""
    return np.array([time.perf_counter(), time.process_time()])


def plain_opencv_loop(paths, board):
    """The reference: sequential detection with an 11x11 cornerSubPix, then calibrateCamera.

    Returns ((wall, CPU) s of the detection, the same of calibrateCamera, rms px, K, views found)."""
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.001)
    start = clock()
    object_points, image_points, size = [], [], None
    for path in paths:
        gray = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        size = gray.shape[::-1]
        found, corners = cv2.findChessboardCorners(gray, board.pattern_size)
        if not found:
            continue
        image_points.append(cv2.cornerSubPix(gray, corners, (11, 11), (-1, -1), criteria))
        object_points.append(board.object_points().astype(np.float32))
    detected = clock()
    rms, K, *_ = cv2.calibrateCamera(object_points, image_points, size, None, None)
    return detected - start, clock() - detected, rms, K, len(image_points)


def ours(images, board, camera_path):
    """Our detection, solve and camera.yaml, timed apart (detection ends when the last image is reported done).
    Returns ({stage: (wall, CPU) s}, the IntrinsicsRun)."""
    done = []
    start = clock()
    run = calibrate_from_images(images, board, on_image_done=lambda _: done.append(clock()))
    solved = clock()
    write_intrinsics_outputs(run, camera_path, with_report=False)
    written = clock()
    return {"detection": done[-1] - start, "solve": solved - done[-1], "camera.yaml": written - solved}, run


def bench_set(label, images, board, repeats, truth_K=None) -> dict:
    """Time the plain loop and ours on one image set, print the table (medians of wall and of CPU time); returns
    the wall-time ratios."""
    paths = list_images(images)
    times = {key: [] for key in ("plain detection", "plain calibrateCamera", "detection", "solve", "camera.yaml",
                                 "report")}
    with tempfile.TemporaryDirectory() as folder:
        camera = Path(folder) / "camera.yaml"
        for _ in range(repeats):
            plain_detect, plain_solve, plain_rms, plain_K, plain_views = plain_opencv_loop(paths, board)
            times["plain detection"].append(plain_detect)
            times["plain calibrateCamera"].append(plain_solve)
            stages, run = ours(images, board, camera)
            for key, seconds in stages.items():
                times[key].append(seconds)
            start = clock()
            write_intrinsics_outputs(run, camera)
            times["report"].append(clock() - start - stages["camera.yaml"])
    times = {key: np.array(values) for key, values in times.items()}  # repeats x (wall, CPU)
    times["plain whole"] = times["plain detection"] + times["plain calibrateCamera"]
    times["solve + camera.yaml"] = times["solve"] + times["camera.yaml"]
    times["whole"] = times["detection"] + times["solve + camera.yaml"]
    median = {key: np.median(values, axis=0) for key, values in times.items()}
    K = run.result.camera_matrix
    print(f"\n== {label}: {len(paths)} images {run.result.image_size_px[0]}x{run.result.image_size_px[1]}, "
          f"{cv2.getNumberOfCPUs()} cores, load average {os.getloadavg()[0]:.1f}, median of {repeats}")
    print(f"{'':24}{'plain loop wall':>16}{'ours wall':>12}{'plain loop CPU':>16}{'ours CPU':>12}")
    for name, plain_key, our_key in (("detection (s)", "plain detection", "detection"),
                                     ("solve (s)", "plain calibrateCamera", "solve"),
                                     ("camera.yaml (s)", None, "camera.yaml"),
                                     ("whole (s)", "plain whole", "whole"),
                                     ("PNG report (s)", None, "report")):
        plain_wall, plain_cpu = (f"{v:.3f}" for v in median[plain_key]) if plain_key else ("", "")
        our_wall, our_cpu = median[our_key]
        print(f"{name:24}{plain_wall:>16}{our_wall:12.3f}{plain_cpu:>16}{our_cpu:12.3f}")
    print(f"{'views used':24}{plain_views:16d}{len(run.result.used):12d}")
    print(f"{'RMS (px)':24}{plain_rms:16.4f}{run.result.rms_px:12.4f}")
    for name, (r, c) in {"fx": (0, 0), "fy": (1, 1), "cx": (0, 2), "cy": (1, 2)}.items():
        row = f"{name + ' (px)':24}{plain_K[r, c]:16.3f}{K[r, c]:12.3f}"
        if truth_K is not None:
            row += (f"   truth {truth_K[r, c]:.3f}: errors {abs(plain_K[r, c] - truth_K[r, c]):.3f} / "
                    f"{abs(K[r, c] - truth_K[r, c]):.3f}")
        print(row)
    plain = median["plain whole"]
    ratios = {"solve": median["solve + camera.yaml"] / plain, "end to end": median["whole"] / plain,
              "with report": (median["whole"] + median["report"]) / plain}
    print(f"ratio solve + camera.yaml / plain loop: wall {ratios['solve'][0]:.2f}, CPU {ratios['solve'][1]:.2f} "
          "(goal <= 0.60)")
    print(f"ratio end to end (detection too) / plain loop: wall {ratios['end to end'][0]:.2f}, CPU "
          f"{ratios['end to end'][1]:.2f}; with the report wall {ratios['with report'][0]:.2f}")
    return {key: float(value[0]) for key, value in ratios.items()}


def large_camera():
    """The D435i colour lens at 1280 x 720: focal lengths and the principal point's offset from the image centre
    scaled by 1.5 from the 640 x 480 mode (720 rows see the 480 rows' vertical field of view), same distortion."""
    from sim.camera_model import PinholeCamera, d435i_color_camera

    small = d435i_color_camera()
    width, height = LARGE_SIZE_PX
    K = small.K.copy()
    K[:2, :2] *= 1.5
    K[0, 2] = (width - 1) / 2 + 1.5 * (small.K[0, 2] - (small.width_px - 1) / 2)
    K[1, 2] = (height - 1) / 2 + 1.5 * (small.K[1, 2] - (small.height_px - 1) / 2)
    return PinholeCamera(K, small.dist, width, height)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--large-views", type=int, default=100,
                        help="views of the rendered 1280x720 set (0: skip it; rendering takes ~1 s per view)")
    parser.add_argument("--large-repeats", type=int, default=3)
    args = parser.parse_args()
    shared = REPO.parent / "shared" / "data" / "opencv_samples_left_right"
    if shared.is_dir():
        bench_set("OpenCV left01..14 (real, 9x6, 25 mm)", str(shared / "left*.jpg"), board_from_pattern("9x6", 0.025),
                  args.repeats)
    else:
        print(f"skipping the real images: {shared} is absent")
    import yaml

    samples = DEFAULT_BOARD_FILE.parent / "intrinsics"
    truth = yaml.safe_load((samples / "ground_truth.yaml").read_text())
    bench_set("simulated D435i sample boards (9x7, 20 mm)", str(samples), load_board(DEFAULT_BOARD_FILE),
              args.repeats, np.array(truth["camera_matrix"]))
    if args.large_views:
        from sim.sample_intrinsics import generate_intrinsics_samples

        with tempfile.TemporaryDirectory() as folder:
            start = time.perf_counter()
            truth_path = generate_intrinsics_samples(folder, seed=LARGE_SEED, views=args.large_views,
                                                     supersample=LARGE_SUPERSAMPLE, camera=large_camera())
            print(f"\nrendered {args.large_views} views at {LARGE_SIZE_PX[0]}x{LARGE_SIZE_PX[1]} in "
                  f"{time.perf_counter() - start:.0f} s")
            truth = yaml.safe_load(truth_path.read_text())
            bench_set(f"rendered {LARGE_SIZE_PX[0]}x{LARGE_SIZE_PX[1]} boards (9x7, 20 mm)", folder,
                      load_board(DEFAULT_BOARD_FILE), args.large_repeats, np.array(truth["camera_matrix"]))


if __name__ == "__main__":
    main()
