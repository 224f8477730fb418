"""The simulated eye-to-hand cell with one AprilTag: a fixed D435i watching a 48 mm tag36h11 tag on the UR5's flange.

The camera is fixed above and beside the work area (T_BASE_CAM_TRUE); the tag sits on a plate on the flange, its
printed face along the tool axis (T_EE_TAG_TRUE). Each station puts the tag at a random point of the camera's view
`DISTANCE_RANGE_M` away, its face turned from the camera by a tilt about a random axis and rolled about its normal
over the full turn; stations the UR5 cannot reach (numeric IK on the DH model) or whose tag is not wholly in the
image are drawn again. The last `FAR_VIEWS` stations hold the tag at the far end of the work area, turned only a
little from the camera and in poor light (`FAR_NOISE_DN`, `FAR_BLUR_PX`): there the two IPPE solutions of a small
tag reproject almost alike, and a little more corner noise gives the flipped pose the lower error
(`calib.handeye.tag_poses`, tests/test_single_tag.py). Views
are rendered with `sim.board_renderer` (the tag's texel map, optics blur, sensor noise, uneven light), each from
its own generator; the recorded flange poses carry UR repeatability noise.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from calib.files import atomic_write_bytes, atomic_write_text, dump_yaml
from calib.single_tag import SingleTag
from calib.transforms import from_ur_pose, invert, make_transform, nested_list
from sim.board_renderer import render_board_view
from sim.camera_model import d435i_color_camera
from sim.handeye_cell import (
    HANDEYE_IMAGE_NOISE_DN, IK_SEEDS, IMAGE_MARGIN_PX, ROBOT_NOISE_M, ROBOT_NOISE_RAD, CellView, look_at_camera_pose,
    perturb_pose, pose_entry,
)
from sim.ur5_kinematics import ur5_forward_kinematics, ur5_numeric_ik

TAG_CELL_DIR = Path(__file__).resolve().parent.parent / "data" / "sample_boards" / "handeye_tag"
TAG_CELL_SEED = 20261221
TAG = SingleTag("36h11", 3, 0.048)
TAG_FILE_NAME = "tag.yaml"
# The camera on a post 0.6 m from the middle of the work area, looking down at it at about 30 degrees.
WORK_CENTRE_M = np.array([-0.35, -0.30, 0.30])
T_BASE_CAM_TRUE = look_at_camera_pose(np.array([-0.30, -0.88, 0.62]), WORK_CENTRE_M, 0.05)
# The tag on a 15 mm plate on the flange, 12 mm / 18 mm off the tool axis, turned by 20 degrees about it.
T_EE_TAG_TRUE = from_ur_pose([0.012, -0.018, 0.015, 0.0, 0.0, np.radians(20.0)])
VIEW_COUNT = 18
DISTANCE_RANGE_M = (0.45, 0.70)  # camera to tag: the 48 mm tag spans 40-65 px
TILT_RANGE_RAD = np.radians((12.0, 40.0))  # the tag's normal from the line of sight
FAR_VIEWS = 4
FAR_DISTANCE_M = (0.88, 0.98)  # the tag spans 30-34 px
FAR_TILT_RAD = np.radians((6.0, 12.0))
FAR_NOISE_DN, FAR_BLUR_PX = 20.0, 1.3
BLUR_RANGE_PX = (0.8, 1.2)  # the other views' optics blur, as on the board cell
FIELD_FRACTION = 0.7  # tag centres within this fraction of the half field of view
MIN_FLANGE_HEIGHT_M = 0.12


def _tag_in_image(camera, T_cam_tag) -> bool:
    """Whether the tag and its white margin lie in front of the camera and IMAGE_MARGIN_PX inside the image."""
    outline = 1.5 * TAG.object_points()  # the black square plus a margin of two bits
    points = outline @ T_cam_tag[:3, :3].T + T_cam_tag[:3, 3]
    if np.any(points[:, 2] <= 0.05):
        return False
    px = camera.project(points)
    high = np.array([camera.width_px, camera.height_px]) - 1 - IMAGE_MARGIN_PX
    return bool(np.all(px >= IMAGE_MARGIN_PX) and np.all(px <= high))


def _draw_tag_pose(camera, rng, distance_range_m, tilt_range_rad) -> np.ndarray:
    """T_cam_tag of a tag at a random point of the view, its face tilted from the line of sight and rolled."""
    depth = rng.uniform(*distance_range_m)
    half_x = FIELD_FRACTION * (camera.width_px / 2) / camera.K[0, 0]
    half_y = FIELD_FRACTION * (camera.height_px / 2) / camera.K[1, 1]
    centre = depth * np.array([rng.uniform(-half_x, half_x), rng.uniform(-half_y, half_y), 1.0])
    facing = look_at_camera_pose(centre, 2 * centre, 0.0)[:3, :3]  # z along the line of sight, away from the camera
    to_camera = facing @ Rotation.from_rotvec([np.pi, 0, 0]).as_matrix()  # z (out of the face) towards the camera
    axis_angle = rng.uniform(0, 2 * np.pi)
    tilt = Rotation.from_rotvec(rng.uniform(*tilt_range_rad) * np.array([np.cos(axis_angle), np.sin(axis_angle), 0]))
    roll = Rotation.from_rotvec([0, 0, rng.uniform(-np.pi, np.pi)])
    return make_transform(to_camera @ (tilt * roll).as_matrix(), centre)


def draw_tag_cell_views(count, rng, far=FAR_VIEWS, robot_sigma_m=ROBOT_NOISE_M,
                        robot_sigma_rad=ROBOT_NOISE_RAD) -> list[CellView]:
    """`count` reachable stations that show the whole tag, the last `far` of them far and little turned (see the
    module docstring); CellView.T_cam_board is the tag's true pose T_cam_tag (m), the recorded flange poses carry
    robot noise of `robot_sigma_m` / `robot_sigma_rad` per axis."""
    camera = d435i_color_camera()
    views = []
    for index in range(count):
        ranges = (FAR_DISTANCE_M, FAR_TILT_RAD) if index >= count - far else (DISTANCE_RANGE_M, TILT_RANGE_RAD)
        for _attempt in range(500):
            T_cam_tag = _draw_tag_pose(camera, rng, *ranges)
            T_base_ee = T_BASE_CAM_TRUE @ T_cam_tag @ invert(T_EE_TAG_TRUE)
            if T_base_ee[2, 3] < MIN_FLANGE_HEIGHT_M or not _tag_in_image(camera, T_cam_tag):
                continue
            q = ur5_numeric_ik(T_base_ee, IK_SEEDS)
            if q is None:
                continue
            T_true = ur5_forward_kinematics(q)
            views.append(CellView(f"tag_{index:02d}", q, T_true, perturb_pose(T_true, rng, robot_sigma_m,
                                                                              robot_sigma_rad),
                                  invert(T_BASE_CAM_TRUE) @ T_true @ T_EE_TAG_TRUE))
            break
        else:
            raise RuntimeError(f"no reachable station found for view {index}")
    return views


def render_tag_cell_views(views, out_dir, seed, far=FAR_VIEWS, render_views=None) -> None:
    """Render each station to out_dir/images/NAME.png from its own generator (seeded by `seed` and its index; the
    last `far` in poor light) and write poses.yaml (mixing the pose forms); `render_views` (indices) renders a
    subset, byte-identical to a full run."""
    camera = d435i_color_camera()
    forms = ("tcp_pose", "tcp_pose", "T_base_ee", "quaternion")
    entries = []
    for index, view in enumerate(views):
        if render_views is None or index in render_views:
            rng = np.random.default_rng([seed, index])
            dim = index >= len(views) - far
            blur = FAR_BLUR_PX if dim else float(rng.uniform(*BLUR_RANGE_PX))
            rendered = render_board_view(camera, TAG, view.T_cam_board, rng, supersample=6, blur_sigma_px=blur,
                                         noise_sigma_dn=FAR_NOISE_DN if dim else HANDEYE_IMAGE_NOISE_DN)
            _, png = cv2.imencode(".png", rendered.image)
            atomic_write_bytes(Path(out_dir) / "images" / f"{view.name}.png", png.tobytes())
        entries.append(pose_entry(f"{view.name}.png", view.T_base_ee_recorded, forms[index % len(forms)]))
    atomic_write_text(Path(out_dir) / "poses.yaml", dump_yaml({"poses": entries}))


def generate_tag_cell_samples(out_dir=TAG_CELL_DIR, seed=TAG_CELL_SEED, count=VIEW_COUNT, render_views=None) -> Path:
    """Write tag.yaml (the tag as a board file), images/, poses.yaml and ground_truth.yaml of the simulated
    eye-to-hand tag cell; returns the truth file. Each view renders from its own generator (seeded by `seed` and
    its index), so `render_views` (indices) renders a subset byte-identical to a full run."""
    out_dir = Path(out_dir)
    rng = np.random.default_rng(seed)
    views = draw_tag_cell_views(count, rng)
    atomic_write_text(out_dir / TAG_FILE_NAME, dump_yaml(TAG.describe()))
    render_tag_cell_views(views, out_dir, seed, render_views=render_views)
    camera = d435i_color_camera()
    truth = out_dir / "ground_truth.yaml"
    atomic_write_text(truth, dump_yaml({
        "seed": seed,
        "setup": "eye-to-hand",
        "T_base_cam": nested_list(T_BASE_CAM_TRUE),
        "T_ee_board": nested_list(T_EE_TAG_TRUE),
        "board": TAG.describe(),
        "camera_matrix": nested_list(camera.K),
        "distortion_coefficients": [float(v) for v in camera.dist],
        "robot_noise": {"translation_m": float(ROBOT_NOISE_M), "rotation_rad": float(ROBOT_NOISE_RAD)},
        "far_views": [f"{v.name}.png" for v in views[len(views) - FAR_VIEWS:]],
        "views": [{"image": f"{v.name}.png", "q": [float(a) for a in v.q], "T_base_ee": nested_list(v.T_base_ee_true),
                   "T_cam_board": nested_list(v.T_cam_board)} for v in views],
    }))
    return truth
