"""A weak simulated cell: intrinsics views that cover only the middle of the image, a lens with clear tangential
distortion and k3, and a good hand-eye set.

The lens has p1, p2 ~1e-3 and k3 = 0.1. Its intrinsics views (corner detections: exact projections plus Gaussian
pixel noise, written as a detections file for `calib intrinsics --detections`) all lie in the central box of
`INTRINSICS_BOX_FRACTION` of the image area, so the image corners stay empty: solved with a reduced model (k3
held, p1, p2 zeroed, as a weak-data model choice may pick), the principal point absorbs the tangential terms and
lands 1-2 px off. The 16 hand-eye views are rendered through the same lens by `sim.handeye_cell` and together reach
further out. Everything is drawn from one seed.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from calib.boards import DEFAULT_BOARD_FILE, load_board
from calib.files import atomic_write_text, dump_yaml
from calib.transforms import make_transform, nested_list
from sim.camera_model import PinholeCamera
from sim.handeye_cell import draw_cell_views, ground_truth_mapping, render_cell_views

DEFAULT_SEED = 20261221
WEAK_LENS_DIST = (0.11, -0.24, 1.2e-3, -1.0e-3, 0.10)  # k1, k2, p1, p2, k3
INTRINSICS_BOX_FRACTION = 0.30  # area of the central box holding every intrinsics corner, of the image area
INTRINSICS_VIEW_COUNT = 20
INTRINSICS_PIXEL_SIGMA_PX = 0.05
INTRINSICS_DISTANCE_RANGE_M = (0.33, 0.45)
INTRINSICS_TILT_RANGE_RAD = (np.radians(20.0), np.radians(45.0))  # as sim.sample_intrinsics
HANDEYE_VIEW_COUNT = 16
MAX_POSE_DRAWS = 500


def weak_lens() -> PinholeCamera:
    """The D435i colour stream's K (px) with the weak cell's distortion (WEAK_LENS_DIST), 640 x 480."""
    K = np.array([[614.367, 0.0, 325.077], [0.0, 614.705, 240.572], [0.0, 0.0, 1.0]])
    return PinholeCamera(K=K, dist=np.array(WEAK_LENS_DIST), width_px=640, height_px=480)


def central_box_px(camera, fraction=INTRINSICS_BOX_FRACTION) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) pixel corners of the box centred in the image whose area is `fraction` of the image's."""
    size = np.array([camera.width_px, camera.height_px], dtype=float)
    half = size * np.sqrt(fraction) / 2
    return size / 2 - half, size / 2 + half


def draw_intrinsics_detections(camera, board, rng, count=INTRINSICS_VIEW_COUNT,
                               pixel_sigma_px=INTRINSICS_PIXEL_SIGMA_PX) -> list[dict]:
    """`count` detections-file views of `board`: tilted poses whose corners all fall in `central_box_px`, exact
    projections through `camera` plus Gaussian noise of `pixel_sigma_px` per coordinate."""
    low, high = central_box_px(camera)
    object_points = board.object_points()
    views = []
    for index in range(count):
        for _attempt in range(MAX_POSE_DRAWS):
            axis = rng.normal(size=3)
            axis[2] = 0.0
            tilt = Rotation.from_rotvec(axis / np.linalg.norm(axis) * rng.uniform(*INTRINSICS_TILT_RANGE_RAD))
            R = (tilt * Rotation.from_rotvec([0, 0, rng.uniform(-0.4, 0.4)])).as_matrix()
            depth = rng.uniform(*INTRINSICS_DISTANCE_RANGE_M)
            target = rng.uniform(low + 0.3 * (high - low), high - 0.3 * (high - low))
            ray = np.linalg.solve(camera.K, [target[0], target[1], 1.0])
            centre_cam = ray * depth
            T_cam_board = make_transform(R, centre_cam - R @ board.centre_m())
            corners_cam = object_points @ R.T + T_cam_board[:3, 3]
            pixels = camera.project(corners_cam)
            if np.all(pixels >= low) and np.all(pixels <= high):
                break
        else:
            raise RuntimeError(f"no intrinsics pose inside the central box for view {index}")
        noisy = pixels + rng.normal(0, pixel_sigma_px, pixels.shape)
        views.append({"name": f"intrinsics_{index:02d}",
                      "image_points": [[round(float(u), 5), round(float(v), 5)] for u, v in noisy],
                      "object_points": [[float(c) for c in p] for p in object_points],
                      "T_cam_board": nested_list(T_cam_board)})
    return views


def generate_weak_cell(out_dir, seed=DEFAULT_SEED, handeye_views=HANDEYE_VIEW_COUNT) -> Path:
    """Write detections.yaml (intrinsics views), handeye/images/, handeye/poses.yaml and ground_truth.yaml into
    `out_dir`; returns the truth file. The same seed gives the same files."""
    out_dir = Path(out_dir)
    rng = np.random.default_rng(seed)
    camera = weak_lens()
    board = load_board(DEFAULT_BOARD_FILE)
    detections = draw_intrinsics_detections(camera, board, rng)
    atomic_write_text(out_dir / "detections.yaml", dump_yaml(
        {"image_size": [camera.width_px, camera.height_px],
         "views": [{k: v for k, v in view.items() if k != "T_cam_board"} for view in detections]}))
    stations = draw_cell_views(handeye_views, rng)
    render_cell_views(stations, out_dir / "handeye", rng, camera=camera, render_seed=seed)
    truth = ground_truth_mapping(stations, camera, seed=seed)
    truth["intrinsics_box_px"] = [[float(v) for v in corner] for corner in central_box_px(camera)]
    truth["intrinsics_views"] = [{"name": v["name"], "T_cam_board": v["T_cam_board"]} for v in detections]
    truth_path = out_dir / "ground_truth.yaml"
    atomic_write_text(truth_path, dump_yaml(truth))
    return truth_path
