"""The calibration a trial uses, made by the project's own pipeline for the cell's true camera mount.

For a cell world: board views rendered at reachable stations through the world's true `T_ee_cam` (sim.handeye_cell,
with robot noise on the recorded poses and sensor noise on the images), `calib handeye` on them with the shared
camera.yaml, then `calib validate` on another set of fresh check views. The result carries a real calibration error.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from calib.boards import DEFAULT_BOARD_FILE, load_board
from calib.handeye.pipeline import calibrate_handeye
from calib.handeye.records import write_handeye_outputs
from calib.transforms import invert, rotation_angle_rad
from calib.validation.pipeline import run_verification
from sim.handeye_cell import draw_cell_views, render_cell_views

SAMPLE_INTRINSICS = Path(__file__).resolve().parents[2] / "data" / "sample_boards" / "intrinsics"
HANDEYE_VIEWS = 12
CAMERA_FILE, HANDEYE_FILE = "camera.yaml", "handeye.yaml"  # in a cell's folder
CHECK_VIEWS = 6


def calibrate_for_mount(T_ee_cam_true, camera_yaml, out_dir, seed: int) -> tuple[Path, Path, dict]:
    """handeye.yaml (beside a copy of camera_yaml) solved from rendered views of the true mount and verified;
    returns (camera.yaml, handeye.yaml, its errors against the truth: translation m, rotation rad, verdict)."""
    out_dir = Path(out_dir)
    rng = np.random.default_rng([seed, 4])
    camera = out_dir / CAMERA_FILE
    out_dir.mkdir(parents=True, exist_ok=True)
    shutil.copy(camera_yaml, camera)
    render_cell_views(draw_cell_views(HANDEYE_VIEWS, rng, T_ee_cam=T_ee_cam_true), out_dir / "handeye", rng)
    run = calibrate_handeye(out_dir / "handeye" / "poses.yaml", camera, load_board(DEFAULT_BOARD_FILE),
                            images=out_dir / "handeye" / "images")
    handeye, _ = write_handeye_outputs(run, out_dir / HANDEYE_FILE, camera)
    check = out_dir / "check"
    render_cell_views(draw_cell_views(CHECK_VIEWS, rng, T_ee_cam=T_ee_cam_true, name_prefix="check"), check, rng)
    verification = run_verification("validate", camera, handeye, check / "poses.yaml", check / "images")
    error = invert(T_ee_cam_true) @ run.X
    return camera, handeye, {"verified": bool(verification.result.passed),
                             "translation_error_m": float(np.linalg.norm(error[:3, 3])),
                             "rotation_error_rad": float(rotation_angle_rad(error[:3, :3]))}


def sample_camera_file(out_dir) -> Path:
    """camera.yaml from `calib intrinsics` on the embedded intrinsics sample set (the D435i colour camera every
    simulated cell uses), written to out_dir once."""
    from calib.intrinsics.pipeline import calibrate_from_images
    from calib.intrinsics.records import write_intrinsics_outputs

    path = Path(out_dir) / "camera.yaml"
    if not path.is_file():
        run = calibrate_from_images(SAMPLE_INTRINSICS, load_board(DEFAULT_BOARD_FILE))
        write_intrinsics_outputs(run, path)
    return path
