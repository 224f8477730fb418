"""The synthetic checkerboard renderer and its camera model, checked with real OpenCV."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from calib.boards import DEFAULT_BOARD_FILE, load_board
from sim.board_renderer import DARK_DN, TABLE_REFLECTANCE, WHITE_DN, render_board_view
from sim.camera_model import PinholeCamera, d435i_color_camera

BOARD = load_board(DEFAULT_BOARD_FILE)
CLEAN = {"blur_sigma_px": 0.0, "noise_sigma_dn": 0.0, "lighting_gradient": 0.0, "vignetting": 0.0}


def board_pose(tilt_deg, roll_deg, centre_cam_m) -> np.ndarray:
    """T_cam_board with the board centre at `centre_cam_m` (metres), tilted about the image x/y axes and rolled."""
    R = Rotation.from_euler("xyz", [*tilt_deg, roll_deg], degrees=True).as_matrix()
    centre_board_m = np.array([(BOARD.cols - 1) / 2, (BOARD.rows - 1) / 2, 0.0]) * BOARD.square_size_m
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.asarray(centre_cam_m) - R @ centre_board_m
    return T


POSE = board_pose((18.0, -24.0), 12.0, (0.015, -0.01, 0.42))


def matched_order(detected_px, truth_px):
    """The detected grid in the truth's corner order: the 9x7 board looks the same turned by 180 degrees."""
    detected_px = detected_px.reshape(-1, 2).astype(np.float64)
    reversed_px = detected_px[::-1]
    if np.abs(reversed_px - truth_px).mean() < np.abs(detected_px - truth_px).mean():
        return reversed_px
    return detected_px


def rms_px(a, b) -> float:
    """Root-mean-square distance (pixels) between two N x 2 point sets."""
    return float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=1))))


def test_corners_are_opencv_projections_of_the_object_points():
    """corners_px are the board's object points through cv2.projectPoints with the camera's K and distortion."""
    camera = d435i_color_camera()
    view = render_board_view(camera, BOARD, POSE, np.random.default_rng(0), supersample=1)
    rvec, _ = cv2.Rodrigues(POSE[:3, :3])
    expected, _ = cv2.projectPoints(BOARD.object_points(), rvec, POSE[:3, 3], camera.K, camera.dist)
    assert view.corners_px.shape == (BOARD.corner_count, 2)
    np.testing.assert_allclose(view.corners_px, expected.reshape(-1, 2), atol=1e-9)
    assert view.all_corners_visible
    assert view.image.shape == (480, 640) and view.image.dtype == np.uint8


def test_board_partly_out_of_view_is_flagged():
    """A board hanging over the image's right edge is not reported as fully visible."""
    view = render_board_view(
        d435i_color_camera(), BOARD, board_pose((0.0, 0.0), 0.0, (0.25, 0.0, 0.4)), np.random.default_rng(0),
        supersample=1,
    )
    assert not view.all_corners_visible


def test_detector_finds_the_board_on_the_true_corners():
    """findChessboardCornersSB finds the rendered board within 0.15 px RMS of the truth; refined, within 0.07."""
    view = render_board_view(d435i_color_camera(), BOARD, POSE, np.random.default_rng(1))
    found, corners = cv2.findChessboardCornersSB(view.image, BOARD.pattern_size, flags=cv2.CALIB_CB_NORMALIZE_IMAGE)
    assert found
    detected_px = matched_order(corners, view.corners_px)
    assert rms_px(detected_px, view.corners_px) < 0.15
    # cornerSubPix is unbiased on a well-sampled edge, so it checks the rendered geometry more tightly than SB.
    refined = cv2.cornerSubPix(
        view.image, detected_px.astype(np.float32).reshape(-1, 1, 2), (7, 7), (-1, -1),
        (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-4),
    )
    assert rms_px(refined.reshape(-1, 2), view.corners_px) < 0.07


def test_sub_sampled_render_equals_brute_force_sampling_of_the_pattern():
    """A clean render equals averaging the analytic pattern over every pixel's n x n sub-samples."""
    full = d435i_color_camera()
    camera = PinholeCamera(np.diag([0.25, 0.25, 1.0]) @ full.K, full.dist, 160, 120)
    T = board_pose((30.0, 20.0), 25.0, (0.0, 0.0, 0.45))
    n = 3
    view = render_board_view(camera, BOARD, T, np.random.default_rng(0), supersample=n, **CLEAN)

    i, j = (g.ravel() for g in np.meshgrid(np.arange(n), np.arange(n)))
    offset_u, offset_v = (i * n + j + 0.5) / n**2 - 0.5, (j * n + i + 0.5) / n**2 - 0.5
    v_px, u_px = np.mgrid[0 : camera.height_px, 0 : camera.width_px]
    x, y = camera.pixel_rays(u_px[..., None] + offset_u, v_px[..., None] + offset_v)
    H = np.linalg.inv(T[:3, [0, 1, 3]])
    w = H[2, 0] * x + H[2, 1] * y + H[2, 2]
    s = BOARD.square_size_m
    ix = np.floor((H[0, 0] * x + H[0, 1] * y + H[0, 2]) / w / s) + 1
    iy = np.floor((H[1, 0] * x + H[1, 1] * y + H[1, 2]) / w / s) + 1
    on_squares = (ix >= 0) & (ix <= BOARD.cols) & (iy >= 0) & (iy <= BOARD.rows)
    q = 2  # white paper quiet zone around the squares, in squares
    on_paper = (ix >= -q) & (ix <= BOARD.cols + q) & (iy >= -q) & (iy <= BOARD.rows + q) & (w > 0)
    reflectance = np.where(on_paper, 1.0, TABLE_REFLECTANCE)
    reflectance[on_squares & ((ix + iy) % 2 == 0) & (w > 0)] = 0.0
    expected = np.rint(DARK_DN + (WHITE_DN - DARK_DN) * reflectance.mean(axis=-1))

    difference = np.abs(view.image.astype(float) - expected)
    assert difference.max() <= 1  # float32 rounding can flip a half grey level
    assert (difference > 0).mean() < 0.002
    assert (view.image == DARK_DN).sum() > 1000 and (view.image == WHITE_DN).sum() > 1000


def test_rendering_is_deterministic_per_seed():
    """The same seed gives the same image; another seed gives different noise."""
    camera = d435i_color_camera()
    first = render_board_view(camera, BOARD, POSE, np.random.default_rng(7), supersample=1)
    again = render_board_view(camera, BOARD, POSE, np.random.default_rng(7), supersample=1)
    other = render_board_view(camera, BOARD, POSE, np.random.default_rng(8), supersample=1)
    np.testing.assert_array_equal(first.image, again.image)
    assert np.count_nonzero(first.image != other.image) > 0.3 * first.image.size


@pytest.mark.parametrize(
    "camera",
    [
        d435i_color_camera(),
        PinholeCamera(
            d435i_color_camera().K, np.array([0.35, -0.6, 0.002, -0.0015, 0.4, 0.1, -0.2, 0.5]), 640, 480
        ),
    ],
    ids=["d435i-plumb_bob", "strong-rational"],
)
def test_pixel_rays_invert_project_over_the_whole_image(camera):
    """pixel_rays followed by project returns every pixel of the image (edges included) to within 1e-4 px."""
    u_px, v_px = np.meshgrid(np.linspace(-0.5, 639.5, 161), np.linspace(-0.5, 479.5, 121))
    x, y = camera.pixel_rays(u_px, v_px)
    assert x.shape == u_px.shape
    reprojected = camera.project(np.stack([x.ravel(), y.ravel(), np.ones(x.size)], axis=1))
    error_px = np.hypot(reprojected[:, 0] - u_px.ravel(), reprojected[:, 1] - v_px.ravel())
    assert error_px.max() < 1e-4
    # The rays are really undistorted: at the image corner the distortion moves a point by several pixels.
    pinhole_px = np.array([x[0, 0], y[0, 0]]) * camera.K[[0, 1], [0, 1]] + camera.K[:2, 2]
    assert np.hypot(*(pinhole_px - [-0.5, -0.5])) > 2.0
