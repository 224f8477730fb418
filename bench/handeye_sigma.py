"""Does the hand-eye refinement's reported 1-sigma match its error? Per data set, sigma / leave-one-out error and
sigma / Monte Carlo error, translation and rotation of T_ee_cam.

- sigma: the refinement's reported 1-sigma per axis (translation in the flange frame, m; rotation about the camera's
  axes, rad), as written to handeye.yaml;
- leave-one-out error: the jackknife standard error of T_ee_cam from the refits without each view
  (`calib.handeye.leave_one_out.jackknife_sigma`), the refinement's sigmas fixed at the full solve's as in
  `calib handeye`;
- Monte Carlo error: simulated cells, the RMS over noise draws (stations fixed) of the error from the true T_ee_cam;
  real sets, the standard deviation of T_ee_cam over bootstrap resamplings of the views.

A ratio compares the largest axis: max over axes of sigma / max over axes of the error (goal 0.5-2); the per-axis
ratios are printed beside it. Real sets: camodocal's 42 AR-tag pairs, ETH's real arm (40 pairs, as in
tests/test_handeye_reference_data.py), easy_handeye2's eye-in-hand demo (7 pairs, with easy_handeye2's own result),
OpenCV's 4 exact pairs (error and sigma both ~0, no ratio). Simulated cells (corners projected with Gaussian pixel
noise, no rendering, as `sim.handeye_cell.simulated_detections`): the sample cell (18 views, 0.1 px, 0.1 mm /
0.01 deg per axis), the noisy-robot cell (40 views, 0.15 px, 3 mm / 0.3 deg RMS) and a small noisy one (8 views);
a small cell solved from its board poses alone (6 views, 0.3 mm / 0.03 deg per axis, `--camera-poses`' solver);
and the rendered sample sets (data/sample_boards/handeye, handeye_noisy) through `calib handeye` with the exact
intrinsics: leave-one-out, and the one error from the truth.

Run: .venv/bin/python bench/handeye_sigma.py [--draws 20] [--bootstrap 30] [--sets camodocal eth ...]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import yaml

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "tests"))

from calib.camera_file import CameraModel  # noqa: E402
from calib.handeye.board_poses import estimate_board_pose  # noqa: E402
from calib.handeye.closed_form import board_from_x, compare_methods  # noqa: E402
from calib.handeye.leave_one_out import REFINED, leave_one_out, x_deviation  # noqa: E402
from calib.handeye.pipeline import calibrate_handeye  # noqa: E402
from calib.handeye.refine import RefinementOptions, refine_chain  # noqa: E402
from calib.handeye.refine_poses import refine_chain_from_poses  # noqa: E402
from calib.transforms import transform_distance  # noqa: E402
from sim.camera_model import d435i_color_camera  # noqa: E402
from sim.handeye_cell import T_EE_CAM_TRUE, draw_cell_views, simulated_detections  # noqa: E402

FOREIGN = REPO / "tests" / "data" / "foreign_poses" / "easy_handeye2_demo_eih.samples"
SHARED = REPO.parent / "shared" / "data"
# name: (views, pixel sigma px, robot sigma per axis m, rad)
CELLS = {"sample cell": (18, 0.1, 1e-4, np.radians(0.01)),
         "noisy cell": (40, 0.15, 3e-3 / np.sqrt(3), np.radians(0.3) / np.sqrt(3)),
         "small noisy cell": (8, 0.15, 3e-3 / np.sqrt(3), np.radians(0.3) / np.sqrt(3))}
RENDERED = {"rendered sample": "handeye", "rendered noisy": "handeye_noisy"}
# the pose-only refinement on a small cell: (views, pixel sigma px, robot sigma per axis m, rad); board poses by PnP
POSE_CELLS = {"small pose-only cell": (6, 0.15, 3e-4, np.radians(0.03))}


def ratio_line(label, sigma_t, sigma_r, error_t, error_r) -> str:
    """sigma / error for translation and rotation: the largest axis, then the per-axis range."""
    def part(sigma, error, scale, unit):
        axis = sigma / np.maximum(error, 1e-300)
        return (f"{np.max(sigma) * scale:8.4f} / {np.max(error) * scale:8.4f} {unit} = "
                f"{np.max(sigma) / max(np.max(error), 1e-300):5.2f} (axes {axis.min():.2f}-{axis.max():.2f})")
    return f"  sigma / {label:9}: translation {part(sigma_t, error_t, 1e3, 'mm')}; rotation " \
           f"{part(sigma_r, error_r, np.degrees(1), 'deg')}"


def _pose_files(folder, robot, cams):
    names = [f"pair_{i:02d}" for i in range(len(robot))]
    poses, camera_poses = folder / "poses.yaml", folder / "camera_poses.yaml"
    poses.write_text(yaml.safe_dump({"poses": [{"image": n, "T_base_ee": T.tolist()} for n, T in zip(names, robot)]}))
    camera_poses.write_text(yaml.safe_dump({"poses": [{"image": n, "T_cam_board": T.tolist()}
                                                      for n, T in zip(names, cams)]}))
    return poses, camera_poses


def real_sets(selected):
    """(name, robot poses, camera poses, reference X or None) of the real sets present."""
    from test_handeye_reference_data import _camodocal_pairs, _eth_pairs
    from calib.handeye.pose_file import read_camera_poses, read_robot_poses
    from test_pose_import import _easy_handeye2_result

    if "easy_handeye2" in selected:
        robot, cams = read_robot_poses(FOREIGN), read_camera_poses(FOREIGN)
        yield "easy_handeye2", [robot[n] for n in robot], [cams[n] for n in robot], _easy_handeye2_result()
    if "camodocal" in selected and (SHARED / "camodocal_example_pairs").is_dir():
        yield "camodocal", *_camodocal_pairs(), None
    if "eth" in selected and (SHARED / "eth_hand_eye_robot_arm").is_dir():
        robot, cams, _ = _eth_pairs()
        yield "eth", robot, cams, None
    if "opencv" in selected and (SHARED / "opencv_handeye_regression_24871").is_dir():
        data = yaml.safe_load((SHARED / "opencv_handeye_regression_24871" / "pairs.yaml").read_text())
        yield ("opencv", [np.array(v["T_base_gripper"]) for v in data["views"]],
               [np.array(v["T_cam_target"]) for v in data["views"]], np.array(data["T_gripper_cam_true"]))


def bench_real(name, robot, cams, reference, args):
    with tempfile.TemporaryDirectory() as folder:
        poses, camera_poses = _pose_files(Path(folder), robot, cams)
        start = time.perf_counter()
        run = calibrate_handeye(poses, None, camera_poses_path=camera_poses)
        elapsed = time.perf_counter() - start
    n = len(run.used)
    print(f"{name}: {n} of {len(robot)} pairs used, solve with leave-one-out {elapsed:.1f} s")
    if reference is not None:
        dt, dr = transform_distance(run.X, reference)
        print(f"  from the reference result: {dt * 1e3:.3f} mm / {np.degrees(dr):.4f} deg")
    row = run.leave_one_out[REFINED]
    sigma_t, sigma_r = run.sigma_translation_m, run.sigma_rotation_rad
    if name == "opencv":
        print(f"  exact pairs: sigma {np.max(sigma_t):.1e} m / {np.max(sigma_r):.1e} rad, leave-one-out "
              f"{np.max(row['jackknife_sigma_translation_m']):.1e} m / "
              f"{np.max(row['jackknife_sigma_rotation_rad']):.1e} rad: no ratio")
        return
    print(ratio_line("LOO", sigma_t, sigma_r, row["jackknife_sigma_translation_m"],
                     row["jackknife_sigma_rotation_rad"]))
    if args.bootstrap:
        A, C = [run.robot_poses[v] for v in run.used], [run.camera_poses[v] for v in run.used]
        rng = np.random.default_rng(args.seed)
        deviations, degenerate = [], 0
        for _ in range(args.bootstrap):
            pick = rng.integers(0, n, n)
            try:
                fit = refine_chain_from_poses([A[i] for i in pick], [C[i] for i in pick], run.X, run.Y,
                                              run.refinement.noise["sigmas"])
            except np.linalg.LinAlgError:  # too few distinct views drawn to fix X
                degenerate += 1
                continue
            deviations.append(x_deviation(fit.X, run.X))
        spread = np.std(deviations, axis=0, ddof=1)
        print(ratio_line("bootstrap", sigma_t, sigma_r, spread[3:], spread[:3]) +
              f" ({len(deviations)} resamples, {degenerate} degenerate left out)")


def _noisy_draw(stations, rng, camera, pixel_sigma, robot_m, robot_rad):
    """One noise draw of the cell's stations: (detected views, flange poses A, board poses C by PnP, Tsai's X)."""
    observed, recorded = simulated_detections(stations, rng, pixel_sigma, robot_sigma_m=robot_m,
                                              robot_sigma_rad=robot_rad)
    A = [recorded[v.name] for v in observed]
    C = [estimate_board_pose(v, camera).T_cam_board for v in observed]
    return observed, A, C, compare_methods(A, C)["TSAI"]["X"]


def bench_cell(name, args):
    views, pixel_sigma, robot_m, robot_rad = CELLS[name]
    rng = np.random.default_rng(args.seed)
    stations = draw_cell_views(views, rng)
    sim_camera = d435i_color_camera()
    camera = CameraModel(sim_camera.K, sim_camera.dist, (sim_camera.width_px, sim_camera.height_px), "plumb_bob")
    errors, sigmas, loo = [], [], None
    start = time.perf_counter()
    for draw in range(args.draws):
        observed, A, C, X0 = _noisy_draw(stations, rng, camera, pixel_sigma, robot_m, robot_rad)
        result = refine_chain(observed, A, X0, board_from_x(A, X0, C), camera)
        errors.append(x_deviation(result.X, T_EE_CAM_TRUE))
        sigmas.append(np.concatenate([result.sigma_rotation_rad, result.sigma_translation_m]))
        if draw == 0:
            noise = result.noise["sigmas"]
            fixed = replace(RefinementOptions(), pixel_sigma_px=noise["pixel"], robot_sigma_m=noise["robot_translation"],
                            robot_sigma_rad=noise["robot_rotation"])

            def refit(indices, observed=observed, A=A, result=result, fixed=fixed):
                fit = refine_chain([observed[i] for i in indices], [A[i] for i in indices], result.X, result.Y, camera,
                                   fixed)
                return fit.X, fit.Y
            loo = (sigmas[0], leave_one_out(A, C, observed, camera, refit)[REFINED])
    _print_monte_carlo(name, views, pixel_sigma, robot_m, robot_rad, args.draws, time.perf_counter() - start,
                       errors, sigmas, loo)


def bench_pose_cell(name, args):
    """Monte Carlo of the pose-only refinement (`refine_chain_from_poses`) on fixed stations, board poses by PnP."""
    views, pixel_sigma, robot_m, robot_rad = POSE_CELLS[name]
    rng = np.random.default_rng(args.seed)
    stations = draw_cell_views(views, rng)
    sim_camera = d435i_color_camera()
    camera = CameraModel(sim_camera.K, sim_camera.dist, (sim_camera.width_px, sim_camera.height_px), "plumb_bob")
    errors, sigmas, loo = [], [], None
    start = time.perf_counter()
    for _ in range(args.draws):
        _, A, C, X0 = _noisy_draw(stations, rng, camera, pixel_sigma, robot_m, robot_rad)
        result = refine_chain_from_poses(A, C, X0, board_from_x(A, X0, C))
        errors.append(x_deviation(result.X, T_EE_CAM_TRUE))
        sigmas.append(np.concatenate([result.sigma_rotation_rad, result.sigma_translation_m]))
        if loo is None:
            def refit(indices, A=A, C=C, result=result):
                fit = refine_chain_from_poses([A[i] for i in indices], [C[i] for i in indices], result.X, result.Y,
                                              result.noise["sigmas"])
                return fit.X, fit.Y
            loo = (sigmas[0], leave_one_out(A, C, None, None, refit)[REFINED])
    _print_monte_carlo(name, views, pixel_sigma, robot_m, robot_rad, args.draws, time.perf_counter() - start,
                       errors, sigmas, loo)


def _print_monte_carlo(name, views, pixel_sigma, robot_m, robot_rad, draws, elapsed, errors, sigmas, loo):
    rms_error = np.sqrt(np.mean(np.square(errors), axis=0))
    rms_sigma = np.sqrt(np.mean(np.square(sigmas), axis=0))
    print(f"{name}: {views} views, pixel {pixel_sigma} px, robot {robot_m * 1e3:.3f} mm / "
          f"{np.degrees(robot_rad):.4f} deg per axis; {draws} draws, {elapsed:.0f} s")
    print(ratio_line("MC", rms_sigma[3:], rms_sigma[:3], rms_error[3:], rms_error[:3]))
    first, row = loo
    print(ratio_line("LOO", first[3:], first[:3], row["jackknife_sigma_translation_m"],
                     row["jackknife_sigma_rotation_rad"]) + " (first draw)")


def bench_rendered(name, args):
    """`calib handeye` on a rendered sample set with the simulated camera's exact intrinsics."""
    from calib.boards import DEFAULT_BOARD_FILE, load_board
    from calib.camera_file import camera_info_mapping
    from calib.files import dump_yaml

    folder = REPO / "data" / "sample_boards" / RENDERED[name]
    truth = yaml.safe_load((folder / "ground_truth.yaml").read_text())
    with tempfile.TemporaryDirectory() as temporary:
        camera_file = Path(temporary) / "camera.yaml"
        camera_file.write_text(dump_yaml(camera_info_mapping(truth["camera_matrix"], truth["distortion_coefficients"],
                                                             (640, 480), "plumb_bob")))
        start = time.perf_counter()
        run = calibrate_handeye(folder / "poses.yaml", camera_file, load_board(DEFAULT_BOARD_FILE),
                                images=folder / "images")
    error = x_deviation(run.X, np.array(truth["T_ee_cam"]))
    print(f"{name}: {len(run.used)} views, solve with leave-one-out {time.perf_counter() - start:.1f} s; error "
          f"from the truth {np.linalg.norm(error[3:]) * 1e3:.3f} mm / {np.degrees(np.linalg.norm(error[:3])):.4f} deg")
    row = run.leave_one_out[REFINED]
    print(ratio_line("LOO", run.sigma_translation_m, run.sigma_rotation_rad, row["jackknife_sigma_translation_m"],
                     row["jackknife_sigma_rotation_rad"]))
    print(ratio_line("|error|", run.sigma_translation_m, run.sigma_rotation_rad, np.abs(error[3:]),
                     np.abs(error[:3])) + " (one draw)")


def commit() -> str:
    head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True, text=True).stdout
    dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=REPO, capture_output=True,
                           text=True).stdout
    return head.strip() + (" + uncommitted changes" if dirty.strip() else "")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--draws", type=int, default=20, help="Monte Carlo noise draws per simulated cell")
    parser.add_argument("--bootstrap", type=int, default=30, help="bootstrap resamples per real set (0: none)")
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument("--sets", nargs="+", default=["easy_handeye2", "camodocal", "eth", "opencv", *CELLS, *POSE_CELLS, *RENDERED])
    args = parser.parse_args()
    print(f"commit {commit()}, load average {' '.join(f'{v:.2f}' for v in os.getloadavg())} "
          f"on {os.cpu_count()} cores")
    for name, robot, cams, reference in real_sets(args.sets):
        bench_real(name, robot, cams, reference, args)
    for name in CELLS:
        if name in args.sets:
            bench_cell(name, args)
    for name in POSE_CELLS:
        if name in args.sets:
            bench_pose_cell(name, args)
    for name in RENDERED:
        if name in args.sets:
            bench_rendered(name, args)
    print(f"load average at the end {' '.join(f'{v:.2f}' for v in os.getloadavg())}")


if __name__ == "__main__":
    main()
