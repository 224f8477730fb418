"""Fresh check views from the simulated cell for verifying a calibration: undisturbed, and drifted.

- `ok/`: the calibrated cell as it was;
- `drifted/camera_bump/`: the camera knocked on its mount by 2 mm and 0.5 deg (`T_ee_cam` changed);
- `drifted/focus/`: the focus ring turned, the focal length 0.5 % longer.
Each folder holds `images/`, `poses.yaml` and `ground_truth.yaml`, deterministic from the seed.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from calib.files import atomic_write_text, dump_yaml
from calib.transforms import from_ur_pose
from sim.camera_model import d435i_color_camera
from sim.handeye_cell import T_EE_CAM_TRUE, draw_cell_views, ground_truth_mapping, render_cell_views

DEFAULT_OUT_DIR = Path(__file__).resolve().parent.parent / "data" / "sample_boards" / "validation"
CHECK_VIEWS = 8
BUMP_TRANSLATION_M = 0.002
BUMP_ROTATION_RAD = np.radians(0.5)
FOCUS_CHANGE = 0.005


def bumped_mount(T_ee_cam, translation_m, rotation_rad, rng) -> np.ndarray:
    """T_ee_cam knocked by a translation and a rotation of the given sizes, in random directions."""
    directions = rng.normal(size=(2, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    return T_ee_cam @ from_ur_pose(np.concatenate([translation_m * directions[0], rotation_rad * directions[1]]))


def focus_changed_camera(relative_change):
    """The D435i colour camera with its focal lengths scaled by (1 + relative_change)."""
    camera = d435i_color_camera()
    K = camera.K.copy()
    K[0, 0] *= 1 + relative_change
    K[1, 1] *= 1 + relative_change
    return replace(camera, K=K)


def _write_set(out_dir, rng, T_ee_cam, camera, seed, note):
    views = draw_cell_views(CHECK_VIEWS, rng, T_ee_cam=T_ee_cam, name_prefix="check")
    render_cell_views(views, out_dir, rng, camera=camera)
    truth = ground_truth_mapping(views, camera, T_ee_cam=T_ee_cam, seed=seed)
    truth["note"] = note
    atomic_write_text(Path(out_dir) / "ground_truth.yaml", dump_yaml(truth))
    return views


def generate_validation_sets(out_dir=DEFAULT_OUT_DIR, seed=20261215) -> Path:
    """Write ok/, drifted/camera_bump/, drifted/focus/ and the ok set's check_poses.yaml (the stored check
    stations' joint angles, for live captures) under out_dir; returns out_dir."""
    out_dir = Path(out_dir)
    rng = np.random.default_rng(seed)
    camera = d435i_color_camera()
    stations = _write_set(out_dir / "ok", rng, T_EE_CAM_TRUE, camera, seed, "undisturbed cell")
    check_poses = [{"name": s.name, "q": [round(float(v), 12) for v in s.q]} for s in stations]
    atomic_write_text(out_dir / "check_poses.yaml", dump_yaml({"check_poses": check_poses}))
    bumped = bumped_mount(T_EE_CAM_TRUE, BUMP_TRANSLATION_M, BUMP_ROTATION_RAD, rng)
    _write_set(out_dir / "drifted" / "camera_bump", rng, bumped, camera, seed,
               "camera bumped on its mount by 2 mm and 0.5 deg")
    _write_set(out_dir / "drifted" / "focus", rng, T_EE_CAM_TRUE, focus_changed_camera(FOCUS_CHANGE), seed,
               "focal length +0.5 %")
    return out_dir
