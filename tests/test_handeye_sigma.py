"""The hand-eye refinement's reported 1-sigma against its actual error.

The ratio compares the largest axis: max over axes of the reported sigma / max over axes of the error, for the
translation (flange frame) and the rotation (about the camera's axes) of T_ee_cam; honest is 0.5-2. The error is the
RMS over Monte Carlo noise draws from the truth (simulated cell) or the leave-one-out (jackknife) standard error
over the views (real data, `calib.handeye.leave_one_out.jackknife_sigma`). bench/handeye_sigma.py measures the
same on every set.
"""

from __future__ import annotations

import numpy as np

from calib.camera_file import CameraModel
from calib.handeye.board_poses import estimate_board_pose
from calib.handeye.closed_form import board_from_x, compare_methods
from calib.handeye.leave_one_out import REFINED, x_deviation
from calib.handeye.pipeline import calibrate_handeye
from calib.handeye.records import handeye_mapping
from calib.handeye.refine import refine_chain
from calib.handeye.refine_poses import refine_chain_from_poses
from sim.camera_model import d435i_color_camera
from sim.handeye_cell import T_EE_CAM_TRUE, draw_cell_views, simulated_detections
from test_handeye_reference_data import _camodocal_pairs, _write_pose_files

HONEST = (0.5, 2.0)


def _largest_axis_ratio(sigma, error) -> float:
    return float(np.max(sigma) / np.max(error))


def _exact_camera() -> CameraModel:
    sim_camera = d435i_color_camera()
    return CameraModel(sim_camera.K, sim_camera.dist, (sim_camera.width_px, sim_camera.height_px), "plumb_bob")


def _assert_honest(label, errors, sigmas):
    """RMS over the draws of the reported sigma against the RMS error from the truth ([rotation rad, translation m]
    rows), largest axis, within HONEST for translation and rotation."""
    rms_error = np.sqrt(np.mean(np.square(errors), axis=0))
    rms_sigma = np.sqrt(np.mean(np.square(sigmas), axis=0))
    translation = _largest_axis_ratio(rms_sigma[3:], rms_error[3:])
    rotation = _largest_axis_ratio(rms_sigma[:3], rms_error[:3])
    print(f"{label}: sigma {np.max(rms_sigma[3:]) * 1e3:.3f} mm / {np.degrees(np.max(rms_sigma[:3])):.4f} deg, "
          f"error {np.max(rms_error[3:]) * 1e3:.3f} mm / {np.degrees(np.max(rms_error[:3])):.4f} deg: ratio "
          f"{translation:.2f} / {rotation:.2f}")
    assert HONEST[0] < translation < HONEST[1]
    assert HONEST[0] < rotation < HONEST[1]


def test_sigma_matches_the_monte_carlo_error_on_a_small_noisy_cell():
    """8 stations of the UR5 cell, fixed; 24 draws of 0.15 px corner noise and 3 mm / 0.3 deg RMS robot error."""
    rng = np.random.default_rng(41)
    stations = draw_cell_views(8, rng)
    camera = _exact_camera()
    errors, sigmas = [], []
    for _ in range(24):
        views, recorded = simulated_detections(stations, rng, 0.15, robot_sigma_m=3e-3 / np.sqrt(3),
                                               robot_sigma_rad=np.radians(0.3) / np.sqrt(3))
        A = [recorded[v.name] for v in views]
        C = [estimate_board_pose(v, camera).T_cam_board for v in views]
        X0 = compare_methods(A, C)["TSAI"]["X"]
        result = refine_chain(views, A, X0, board_from_x(A, X0, C), camera)
        errors.append(x_deviation(result.X, T_EE_CAM_TRUE))
        sigmas.append(np.concatenate([result.sigma_rotation_rad, result.sigma_translation_m]))
    _assert_honest("small noisy cell, 24 draws", errors, sigmas)


def test_pose_only_sigma_matches_the_monte_carlo_error_with_six_views():
    """The board-pose solver (`--camera-poses`) on 6 fixed stations, 30 draws of 0.15 px corner noise (board poses by
    PnP) and 0.3 mm / 0.03 deg per axis of robot error. Twelve variance components from 24 redundant rows gave half
    the true error (0.45 / 0.52); pooled per source and kind, about 0.8 / 0.7."""
    rng = np.random.default_rng(8)
    stations = draw_cell_views(6, rng)
    camera = _exact_camera()
    errors, sigmas = [], []
    for _ in range(30):
        views, recorded = simulated_detections(stations, rng, 0.15, robot_sigma_m=3e-4,
                                               robot_sigma_rad=np.radians(0.03))
        A = [recorded[v.name] for v in views]
        C = [estimate_board_pose(v, camera).T_cam_board for v in views]
        X0 = compare_methods(A, C)["TSAI"]["X"]
        result = refine_chain_from_poses(A, C, X0, board_from_x(A, X0, C))
        errors.append(x_deviation(result.X, T_EE_CAM_TRUE))
        sigmas.append(np.concatenate([result.sigma_rotation_rad, result.sigma_translation_m]))
    _assert_honest("small pose-only cell, 30 draws", errors, sigmas)


def test_sigma_matches_the_leave_one_out_error_on_camodocal(tmp_path):
    """camodocal's 41 AR-tag pairs through `calib handeye --camera-poses`; handeye.yaml carries the jackknife."""
    robot, cams = _camodocal_pairs()  # skips when ../shared/data is absent
    poses, camera_poses = _write_pose_files(tmp_path, robot, cams)
    run = calibrate_handeye(poses, None, camera_poses_path=camera_poses)
    row = run.leave_one_out[REFINED]
    assert len(row["per_view"]) == len(run.used) >= 40
    translation = _largest_axis_ratio(run.sigma_translation_m, row["jackknife_sigma_translation_m"])
    rotation = _largest_axis_ratio(run.sigma_rotation_rad, row["jackknife_sigma_rotation_rad"])
    print(f"camodocal, {len(run.used)} pairs: sigma {np.max(run.sigma_translation_m) * 1e3:.3f} mm / "
          f"{np.degrees(np.max(run.sigma_rotation_rad)):.4f} deg, leave-one-out "
          f"{np.max(row['jackknife_sigma_translation_m']) * 1e3:.3f} mm / "
          f"{np.degrees(np.max(row['jackknife_sigma_rotation_rad'])):.4f} deg: ratio {translation:.2f} / {rotation:.2f}")
    assert HONEST[0] < translation < HONEST[1]
    assert HONEST[0] < rotation < HONEST[1]
    written = handeye_mapping(run, None, camera_poses_only=True)["leave_one_out"][REFINED]["jackknife_1sigma"]
    assert np.allclose(written["translation_mm"], row["jackknife_sigma_translation_m"] * 1000, atol=1e-5)
    assert np.allclose(written["rotation_deg"], np.degrees(row["jackknife_sigma_rotation_rad"]), atol=1e-6)
