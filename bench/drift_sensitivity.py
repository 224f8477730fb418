"""Monte Carlo sensitivity of the drift check at its default thresholds.

Each calibration is made as on the cell: 15 simulated hand-eye views (0.2 px pixel noise, 0.1 mm / 0.01 deg robot
noise) solved by the real pipeline (Tsai, then the gtsam refinement), with intrinsics whose focal lengths carry a
0.15 px error. Its 8 stored check stations are then revisited many times with the same noise, with the camera
bumped on its mount by a translation (0.25-3 mm) or a rotation (0.05-1 deg) in a random direction, or not at all.
It prints the detection probability per bump size and the false-alarm rate on undisturbed views.

Run: .venv/bin/python bench/drift_sensitivity.py [--calibrations 10] [--trials 10]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from calib.boards import DEFAULT_BOARD_FILE, load_board  # noqa: E402
from calib.camera_file import CameraModel  # noqa: E402
from calib.handeye.board_poses import estimate_board_pose  # noqa: E402
from calib.handeye.closed_form import board_from_x, solve_closed_form  # noqa: E402
from calib.handeye.handeye_file import HandEyeCalibration  # noqa: E402
from calib.handeye.refine import refine_chain  # noqa: E402
from calib.validation.check import verify  # noqa: E402
from sim.camera_model import d435i_color_camera  # noqa: E402
from sim.handeye_cell import T_EE_CAM_TRUE, draw_cell_views, simulated_detections  # noqa: E402
from sim.validation_sets import CHECK_VIEWS, bumped_mount  # noqa: E402

PIXEL_SIGMA_PX = 0.2
FOCAL_ERROR_PX = 0.15
CALIBRATION_VIEWS = 15


def calibrate_cell(rng, board):
    """A calibration made by the real pipeline on simulated views: (CameraModel, HandEyeCalibration)."""
    sim = d435i_color_camera()
    K = sim.K.copy()
    K[0, 0] += rng.normal(0, FOCAL_ERROR_PX)
    K[1, 1] += rng.normal(0, FOCAL_ERROR_PX)
    camera = CameraModel(K, sim.dist, (sim.width_px, sim.height_px), "plumb_bob", PIXEL_SIGMA_PX * np.sqrt(2))
    views, recorded = simulated_detections(draw_cell_views(CALIBRATION_VIEWS, rng), rng, PIXEL_SIGMA_PX)
    A = [recorded[v.name] for v in views]
    C = [estimate_board_pose(v, camera).T_cam_board for v in views]
    X0 = solve_closed_form(A, C, "TSAI")
    refined = refine_chain(views, A, X0, board_from_x(A, X0, C), camera)
    handeye = HandEyeCalibration("eye-in-hand", refined.X, refined.Y, board, None, refined.sigma_translation_m,
                                 refined.sigma_rotation_rad, "sim", "sim")
    return camera, handeye


def detection_rate(rng, calibrations, stations, kind, size, trials):
    """Fraction of trials (per calibration) that the check fails."""
    detected = total = 0
    for camera, handeye in calibrations:
        for _ in range(trials):
            if kind == "none":
                actual = T_EE_CAM_TRUE
            elif kind == "translation":
                actual = bumped_mount(T_EE_CAM_TRUE, size, 0.0, rng)
            else:
                actual = bumped_mount(T_EE_CAM_TRUE, 0.0, size, rng)
            views, recorded = simulated_detections(stations, rng, PIXEL_SIGMA_PX, T_ee_cam=actual)
            detected += not verify(views, recorded, camera, handeye).passed
            total += 1
    return detected / total, total


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calibrations", type=int, default=10)
    parser.add_argument("--trials", type=int, default=10, help="trials per calibration and bump size")
    parser.add_argument("--seed", type=int, default=11)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    board = load_board(DEFAULT_BOARD_FILE)
    stations = draw_cell_views(CHECK_VIEWS, rng, name_prefix="check")
    calibrations = [calibrate_cell(rng, board) for _ in range(args.calibrations)]
    print(f"{args.calibrations} calibrations x {args.trials} trials per row, {CHECK_VIEWS} check views, pixel noise "
          f"{PIXEL_SIGMA_PX} px, robot noise 0.1 mm / 0.01 deg, focal error {FOCAL_ERROR_PX} px")
    print(f"{'camera bump':>22}{'detected':>10}")
    rows = [("translation", s / 1000, f"{s:g} mm") for s in (0.25, 0.5, 1.0, 2.0, 3.0)]
    rows += [("rotation", np.radians(s), f"{s:g} deg") for s in (0.05, 0.1, 0.2, 0.5, 1.0)]
    results = {}
    for kind, size, label in rows:
        results[label], _ = detection_rate(rng, calibrations, stations, kind, size, args.trials)
        print(f"{label:>22}{results[label] * 100:9.1f}%")
    false_alarms, count = detection_rate(rng, calibrations, stations, "none", 0.0, 3 * args.trials)
    print(f"{'none (false alarms)':>22}{false_alarms * 100:9.1f}%   over {count} undisturbed trials")
    print(f"goal: >= 99 % at 1 mm ({results['1 mm'] * 100:.1f} %) and 0.2 deg ({results['0.2 deg'] * 100:.1f} %), "
          f"<= 1 % false alarms ({false_alarms * 100:.1f} %)")


if __name__ == "__main__":
    main()
