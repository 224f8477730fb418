"""Generate a synthetic intrinsics-calibration image set with exact ground truth.

The set mimics what a careful operator records with the cell's D435i colour camera and the default board: views
at 0.3-0.6 m, tilted 20-45 degrees from facing the camera about varied axes (at most 50 degrees from the optical
axis), placed so that together they cover the image centre, edges and corners, every corner at least 15 px inside
the image. Everything is drawn from one seed, so the same seed gives byte-identical files. `calib sample-boards`
regenerates the embedded set.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from calib.boards import DEFAULT_BOARD_FILE, load_board
from calib.files import atomic_write_bytes, atomic_write_text, dump_yaml
from sim.board_renderer import project_board_corners, render_board_view
from sim.board_textures import board_y_up
from sim.camera_model import PinholeCamera, d435i_color_camera

DEFAULT_OUT_DIR = Path(__file__).resolve().parent.parent / "data" / "sample_boards" / "intrinsics"
DEFAULT_SEED = 20261213

EDGE_MARGIN_PX = 15.0  # every corner of every view at least this far inside the image
PLACEMENT_MARGIN_PX = 16.0  # where the placement aims, a little inside EDGE_MARGIN_PX
DISTANCE_RANGE_M = (0.30, 0.60)  # depth of the board centre
TILT_RANGE_RAD = (np.radians(20.0), np.radians(45.0))  # board normal away from the line of sight
MAX_TILT_FROM_AXIS_RAD = np.radians(50.0)  # and at most this far from the optical axis
MAX_ROLL_RAD = np.radians(35.0)  # board rotation about its normal
ANCHOR_JITTER = 0.25  # random shift of a middle placement anchor, as a fraction of the free image span
CORNER_REACH_PX = 20.0  # a view anchored at an image corner puts a board corner this close to it
MAX_POSE_DRAWS = 200
SUPERSAMPLE = 8  # 8 x 8 sub-samples: anti-aliasing error well below the detectors' own (~0.04 px vs ~0.05 at 4)
PARTIAL_OUTSIDE_RANGE = (0.25, 0.5)  # fraction of a partial view's corner extent slid past the image edge
PARTIAL_MIN_VISIBLE = 12
PRINTED_FROM_Y_UP = np.diag([1.0, -1.0, -1.0])  # R_printed_board of a y-up, z-out board frame (Kalibr's AprilGrid)


def generate_intrinsics_samples(out_dir=DEFAULT_OUT_DIR, seed: int = DEFAULT_SEED, views: int = 24,
                                board_file=DEFAULT_BOARD_FILE, partial_every: int = 0,
                                supersample: int = SUPERSAMPLE, distance_range_m=DISTANCE_RANGE_M,
                                own_render_rng: bool = False, render_views=None, camera=None) -> Path:
    """Render `views` board images `view_00.png`, ... into `out_dir` and write `ground_truth.yaml` beside them.

    `camera` is the PinholeCamera seen through (default: the D435i colour camera at 640 x 480, the embedded sets').
    `board_file` names the board (any type), `distance_range_m` the depths of the board centre (metres); with
    `partial_every` = k > 0, every k-th view is slid partly out of the image (`_slide_partly_out`), which only
    boards with corner ids can use. Returns the ground-truth file's
    path. The YAML holds the seed, image size (px), camera matrix (px), plumb_bob distortion, the board, and per
    view its name, T_cam_board (4x4, metres), the exact pixels of every board corner (object_points() order) and,
    for partial views, the ids of the corners inside the image.
    """
    out_dir = Path(out_dir)
    rng = np.random.default_rng(seed)
    camera = camera or d435i_color_camera()
    board = load_board(board_file)

    view_records = []
    for index, anchor in enumerate(_placement_anchors(views, rng)):
        T_cam_board = _draw_pose(camera, board, anchor, rng, distance_range_m)
        partial = partial_every > 0 and index % partial_every == partial_every - 1
        if partial:
            T_cam_board = _slide_partly_out(camera, board, T_cam_board, anchor, rng)
        render_settings = {
            "supersample": supersample,
            "blur_sigma_px": float(rng.uniform(0.3, 0.8)),
            "noise_sigma_dn": float(rng.uniform(1.0, 2.5)),
            "lighting_gradient": float(rng.uniform(0.1, 0.3)),
            "vignetting": float(rng.uniform(0.1, 0.25)),
        }
        name = f"view_{index:02d}.png"
        if render_views is None or index in render_views:
            render_rng = np.random.default_rng([seed, index]) if own_render_rng else rng
            view = render_board_view(camera, board, T_cam_board, render_rng, **render_settings)
            encoded_ok, png = cv2.imencode(".png", view.image)
            if not encoded_ok:
                raise RuntimeError(f"PNG encoding failed for {name}")
            atomic_write_bytes(out_dir / name, png.tobytes())
        corners_px, _ = project_board_corners(camera, board, T_cam_board)
        record = {
            "name": name,
            "T_cam_board": [[float(value) for value in row] for row in T_cam_board],
            "corners_px": [[round(float(u), 4), round(float(v), 4)] for u, v in corners_px],
            "render": {key: round(value, 4) for key, value in render_settings.items()},
        }
        if partial:
            record["visible_ids"] = [int(i) for i in np.nonzero(_inside_image(camera, corners_px, 0.0))[0]]
        view_records.append(record)

    truth = {
        "seed": int(seed),
        "image_size": [camera.width_px, camera.height_px],
        "camera_matrix": [[float(value) for value in row] for row in camera.K],
        "distortion_model": "plumb_bob",
        "distortion_coefficients": [float(value) for value in camera.dist],
        "board": board.describe(),
        "views": view_records,
    }
    truth_path = out_dir / "ground_truth.yaml"
    atomic_write_text(truth_path, dump_yaml(truth))
    return truth_path


def _placement_anchors(views: int, rng: np.random.Generator) -> np.ndarray:
    """Where each view's corner grid sits in the image, views x 2 in [0, 1] (0 = left/top edge, 1 = right/bottom).

    The nine anchors of a 3 x 3 grid (corners, edge middles, centre) are used in turn, in shuffled order. Middle
    coordinates are jittered by up to ANCHOR_JITTER; edge coordinates stay on the edge.
    """
    grid = np.array([(a_u, a_v) for a_v in (0.0, 0.5, 1.0) for a_u in (0.0, 0.5, 1.0)])
    anchors = np.concatenate([rng.permutation(grid) for _ in range(-(-views // len(grid)))])[:views]
    jitter = rng.uniform(-ANCHOR_JITTER, ANCHOR_JITTER, anchors.shape)
    return np.where(anchors == 0.5, anchors + jitter, anchors)


def _draw_pose(
    camera: PinholeCamera, board, anchor: np.ndarray, rng: np.random.Generator, distance_range_m=DISTANCE_RANGE_M
) -> np.ndarray:
    """Draw a board pose T_cam_board (4x4, metres) whose corner grid sits at `anchor` in the image.

    Depth, tilt (angle and direction) and roll are random. The board is turned to face the camera along the line
    of sight to its centre, rolled about its normal, tilted about an axis across the line of sight, then slid
    parallel to the image plane until its corners' bounding box sits at the anchor (twice, so the line of sight
    matches the final place). A pose is re-drawn until its normal is within MAX_TILT_FROM_AXIS_RAD of the optical
    axis and `_corners_inside` holds.
    """
    board_centre_m = board.centre_m()
    for _ in range(MAX_POSE_DRAWS):
        tilt_rad = rng.uniform(*TILT_RANGE_RAD)
        tilt_direction_rad = rng.uniform(0.0, 2.0 * np.pi)
        roll_rad = rng.uniform(-MAX_ROLL_RAD, MAX_ROLL_RAD)
        T_cam_board = None
        centre_cam_m = np.array([0.0, 0.0, rng.uniform(*distance_range_m)])
        for _ in range(2):
            R_cam_board = _board_rotation(centre_cam_m, tilt_rad, tilt_direction_rad, roll_rad)
            if board_y_up(board):
                R_cam_board = R_cam_board @ PRINTED_FROM_Y_UP
            T_cam_board = _slide_to_anchor(camera, board, R_cam_board, centre_cam_m, board_centre_m, anchor)
            if T_cam_board is None:
                break
            centre_cam_m = T_cam_board[:3, :3] @ board_centre_m + T_cam_board[:3, 3]
        if (
            T_cam_board is not None
            and T_cam_board[2, 2] * (-1 if board_y_up(board) else 1) >= np.cos(MAX_TILT_FROM_AXIS_RAD)
            and _corners_inside(camera, board, T_cam_board, anchor)
        ):
            return T_cam_board
    raise RuntimeError(f"no acceptable board pose found in {MAX_POSE_DRAWS} draws")


def _board_rotation(
    centre_cam_m: np.ndarray, tilt_rad: float, tilt_direction_rad: float, roll_rad: float
) -> np.ndarray:
    """R_cam_board for a board whose centre is at `centre_cam_m` (camera frame, metres): its normal (board z, into
    the board) along the line of sight, rolled by `roll_rad` about that normal, then tilted by `tilt_rad` about the
    axis across the line of sight at angle `tilt_direction_rad` (radians)."""
    sight = centre_cam_m / np.linalg.norm(centre_cam_m)
    turn_axis = np.cross([0.0, 0.0, 1.0], sight)  # length sin(turn)
    sin_turn = np.linalg.norm(turn_axis)
    turn_rad = np.arctan2(sin_turn, sight[2])
    face = Rotation.from_rotvec(turn_axis * (turn_rad / sin_turn) if sin_turn > 0 else np.zeros(3))
    tilt_axis = face.apply([np.cos(tilt_direction_rad), np.sin(tilt_direction_rad), 0.0])
    tilt = Rotation.from_rotvec(tilt_rad * tilt_axis)
    roll = Rotation.from_rotvec([0.0, 0.0, roll_rad])
    return (tilt * face * roll).as_matrix()


def _slide_to_anchor(
    camera: PinholeCamera,
    board,
    R_cam_board: np.ndarray,
    centre_cam_m: np.ndarray,
    board_centre_m: np.ndarray,
    anchor: np.ndarray,
    iterations: int = 8,
) -> np.ndarray | None:
    """Shift the board centre (camera frame, metres) at constant depth so the projected corners' bounding box
    sits at `anchor` within the image inset by PLACEMENT_MARGIN_PX. Returns T_cam_board, or None when the board
    is larger than the free image area."""
    size_px = np.array([camera.width_px - 1, camera.height_px - 1], dtype=np.float64)
    focal_px = np.array([camera.K[0, 0], camera.K[1, 1]])
    centre_cam_m = centre_cam_m.copy()
    T_cam_board = np.eye(4)
    T_cam_board[:3, :3] = R_cam_board
    for _ in range(iterations):
        T_cam_board[:3, 3] = centre_cam_m - R_cam_board @ board_centre_m
        corners_px, in_front = project_board_corners(camera, board, T_cam_board)
        low_px, high_px = corners_px.min(axis=0), corners_px.max(axis=0)
        free_px = size_px - 2 * PLACEMENT_MARGIN_PX - (high_px - low_px)
        if not in_front or np.any(free_px < 0):
            return None
        shift_px = PLACEMENT_MARGIN_PX + anchor * free_px - low_px
        centre_cam_m[:2] += shift_px / focal_px * centre_cam_m[2]
    T_cam_board[:3, 3] = centre_cam_m - R_cam_board @ board_centre_m
    return T_cam_board


def _inside_image(camera: PinholeCamera, corners_px: np.ndarray, margin_px: float) -> np.ndarray:
    """Per corner: True when it lies at least `margin_px` inside the image."""
    high_px = np.array([camera.width_px - 1, camera.height_px - 1]) - margin_px
    return np.all((corners_px >= margin_px) & (corners_px <= high_px), axis=1)


def _slide_partly_out(camera: PinholeCamera, board, T_cam_board: np.ndarray, anchor: np.ndarray,
                      rng: np.random.Generator) -> np.ndarray:
    """Slide a board pose parallel to the image plane until PARTIAL_OUTSIDE_RANGE of its corners' extent lies past
    the image edge nearest its anchor (a random edge for a central anchor); at least PARTIAL_MIN_VISIBLE corners
    stay EDGE_MARGIN_PX inside. Returns the new T_cam_board (metres)."""
    corners_px, _ = project_board_corners(camera, board, T_cam_board)
    edges = [(axis, side) for axis in (0, 1) for side in (0.0, 1.0) if anchor[axis] == side]
    axis, side = edges[rng.integers(len(edges))] if edges else (int(rng.integers(2)), float(rng.integers(2)))
    extent_px = corners_px[:, axis].max() - corners_px[:, axis].min()
    for _ in range(MAX_POSE_DRAWS):
        outside = rng.uniform(*PARTIAL_OUTSIDE_RANGE) * extent_px
        limit_px = (camera.width_px - 1, camera.height_px - 1)[axis]
        if side == 0.0:
            shift_px = -outside - corners_px[:, axis].min()
        else:
            shift_px = limit_px + outside - corners_px[:, axis].max()
        moved = T_cam_board.copy()
        depth_m = (T_cam_board[:3, :3] @ board.centre_m() + T_cam_board[:3, 3])[2]
        moved[axis, 3] += shift_px / camera.K[axis, axis] * depth_m
        moved_px, in_front = project_board_corners(camera, board, moved)
        if in_front and _inside_image(camera, moved_px, EDGE_MARGIN_PX).sum() >= PARTIAL_MIN_VISIBLE:
            return moved
    raise RuntimeError(f"no partial view with {PARTIAL_MIN_VISIBLE} corners inside in {MAX_POSE_DRAWS} draws")


def _corners_inside(camera: PinholeCamera, board, T_cam_board: np.ndarray, anchor: np.ndarray) -> bool:
    """True when every corner is in front of the camera and at least EDGE_MARGIN_PX inside the image and, for an
    anchor at an image corner, some board corner lies within CORNER_REACH_PX of that (inset) image corner."""
    corners_px, in_front = project_board_corners(camera, board, T_cam_board)
    high_px = np.array([camera.width_px - 1, camera.height_px - 1]) - EDGE_MARGIN_PX
    if not (in_front and np.all(corners_px >= EDGE_MARGIN_PX) and np.all(corners_px <= high_px)):
        return False
    if not np.all((anchor == 0.0) | (anchor == 1.0)):
        return True
    image_corner_px = EDGE_MARGIN_PX + anchor * (high_px - EDGE_MARGIN_PX)
    return bool(np.linalg.norm(corners_px - image_corner_px, axis=1).min() <= CORNER_REACH_PX)


SAMPLE_BOARDS_DIR = DEFAULT_OUT_DIR.parent
CHARUCO_BOARD_FILE = SAMPLE_BOARDS_DIR / "charuco_11x8_25mm.yaml"
APRILGRID_BOARD_FILE = SAMPLE_BOARDS_DIR / "aprilgrid_6x4_30mm.yaml"
ID_BOARD_SUPERSAMPLE = 6  # texel-exact edges; 6 x 6 shifted sub-samples resolve them to 1/36 px
ID_BOARD_VIEWS = 30  # a third of them partial, which constrain less than full views
# (folder, board file, seed offset, board-centre depths in metres: the ChArUco markers' 2.5 mm and the tags'
# 3.75 mm bits need the board nearer than the checkerboard's 0.6 m to be decoded)
ID_BOARD_SETS = (
    ("intrinsics_charuco", CHARUCO_BOARD_FILE, 0, (0.33, 0.50)),
    ("intrinsics_aprilgrid", APRILGRID_BOARD_FILE, 1, (0.28, 0.45)),
)


def generate_id_board_samples(out_root=SAMPLE_BOARDS_DIR, seed: int = DEFAULT_SEED + 3, only=None,
                              render_views=None) -> list[Path]:
    """Write the ChArUco and AprilGrid intrinsics sets (ID_BOARD_VIEWS views, every third partly out of the image)
    under `out_root` (or only the one in folder `only`, and of its images only `render_views`, see
    `generate_intrinsics_samples`); returns their ground-truth files."""
    return [generate_intrinsics_samples(Path(out_root) / folder, seed=seed + offset, views=ID_BOARD_VIEWS,
                                        board_file=board_file,
                                        partial_every=3, supersample=ID_BOARD_SUPERSAMPLE, distance_range_m=depths,
                                        own_render_rng=True, render_views=render_views)
            for folder, board_file, offset, depths in ID_BOARD_SETS if only in (None, folder)]
