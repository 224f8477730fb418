"""The fast `calib intrinsics`: what it imports, and that the faster solve, maps and report give today's numbers.

References are computed here by plain OpenCV calls (calibrateCameraExtended on the same corners), by the dense
formulas the block-wise ones replace, and by scipy for the rotation that aligns the cross-validation halves. No
timing is asserted (the machine is shared); bench/intrinsics.py and bench/startup.py measure it.
"""

from __future__ import annotations

import json
import subprocess
import sys

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from calib.boards import DEFAULT_BOARD_FILE, load_board
from calib.intrinsics.detect_views import detect_board_in_images
from calib.intrinsics.image_set import list_images
from calib.intrinsics.pipeline import IntrinsicsRun, solve_and_assess
from calib.intrinsics.report import REPORT_SIZE_PX, intrinsics_report_png
from calib.intrinsics.uncertainty import (_aligning_rotation, _intrinsic_columns, parameter_covariance,
                                          projection_uncertainty, split_halves)
from calib.intrinsics.zhang import calibrate_zhang, solve_model
from calib.projection import image_grid_px, pixel_rays
from conftest import REPO, SAMPLE_BOARDS

SAMPLES = SAMPLE_BOARDS / "intrinsics"
CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 30, 1e-7)  # zhang's, written out as a user would


@pytest.fixture(scope="module")
def detection():
    return detect_board_in_images(list_images(SAMPLES), load_board(DEFAULT_BOARD_FILE))


@pytest.fixture(scope="module")
def result(detection):
    return calibrate_zhang(detection.views, detection.image_size_px)


def _opencv(views, image_size_px):
    """The plain OpenCV call on the same corners, plumb_bob: (rms px, K, dist, 1-sigma of the intrinsics)."""
    rms, K, dist, _, _, std_intr, _, _ = cv2.calibrateCameraExtended(
        [v.object_points_m.astype(np.float32) for v in views],
        [v.image_points_px.astype(np.float32).reshape(-1, 1, 2) for v in views],
        tuple(image_size_px), None, None, criteria=CRITERIA)
    return rms, K, dist.ravel()[:5], std_intr.ravel()


def _calib_modules(tmp_path, *options) -> list[str]:
    """Run `calib intrinsics` on the sample boards in a fresh interpreter (it must succeed); the matplotlib and
    scipy modules it loaded."""
    argv = ["calib", "intrinsics", "--images", str(SAMPLES), "--out", str(tmp_path / "camera.yaml"), *options]
    code = (f"import json, sys, cli\nsys.argv = {argv!r}\ncode = cli.main()\n"
            "print(json.dumps([m for m in sys.modules if m.split('.')[0] in ('matplotlib', 'scipy')]))\n"
            "sys.exit(code)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=240, cwd=REPO)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_no_report_loads_neither_matplotlib_nor_scipy(tmp_path):
    loaded = _calib_modules(tmp_path, "--no-report")
    assert (tmp_path / "camera.yaml").stat().st_size > 1000
    assert not (tmp_path / "camera_report.png").exists()
    assert loaded == []


def test_the_report_is_drawn_without_matplotlib(tmp_path):
    assert _calib_modules(tmp_path) == []
    image = cv2.imread(str(tmp_path / "camera_report.png"))
    assert image.shape == (REPORT_SIZE_PX[1], REPORT_SIZE_PX[0], 3)


def test_the_solve_is_opencvs_bit_for_bit(detection, result):
    rms, K, dist, std_intr = _opencv(detection.views, detection.image_size_px)
    assert not result.rejected
    assert result.rms_px == rms
    assert np.array_equal(result.camera_matrix, K) and np.array_equal(result.dist_coeffs, dist)
    assert [result.std_devs[n] for n in ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3")] == list(std_intr[:9])


def test_the_cross_validation_halves_are_opencvs_bit_for_bit(detection, result):
    for half in split_halves(result.used):
        _, K, dist, _ = _opencv(half, detection.image_size_px)
        K_half, dist_half = solve_model(half, detection.image_size_px, result.options)
        assert np.array_equal(K_half, K) and np.array_equal(dist_half, dist)


def _dense_projection_uncertainty(result, distance_m, cells=(16, 12)):
    """The projection uncertainty (px) by the dense formula: the full P x P covariance, and each view's part of the
    gradient by central differences of cv2.Rodrigues, one view at a time."""
    names, covariance, _ = parameter_covariance(result)
    k, fits = len(names), result.used
    grid = image_grid_px(result.image_size_px, cells).reshape(-1, 2)
    points = pixel_rays(grid, result.camera_matrix, result.dist_coeffs) * distance_m
    _, jacobian = cv2.projectPoints(points, np.zeros(3), np.zeros(3), result.camera_matrix, result.dist_coeffs)
    m = len(points)
    gradient = np.zeros((m, 2, covariance.shape[0]))
    gradient[:, :, :k] = _intrinsic_columns(jacobian, result)[1].reshape(m, 2, k)
    d_pixel = jacobian[:, 3:6].reshape(m, 2, 3)
    step = 1e-6
    for i, fit in enumerate(fits):
        R = cv2.Rodrigues(fit.rvec)[0]
        board_points = (points - fit.tvec_m) @ R
        for axis in range(3):
            delta = np.eye(3)[axis] * step
            moved = (board_points @ cv2.Rodrigues(fit.rvec + delta)[0].T
                     - board_points @ cv2.Rodrigues(fit.rvec - delta)[0].T) / (2 * step)
            gradient[:, :, k + 6 * i + axis] = np.einsum("mij,mj->mi", d_pixel, moved) / len(fits)
        gradient[:, :, k + 6 * i + 3 : k + 6 * i + 6] = d_pixel / len(fits)
    pixel_cov = gradient @ covariance @ gradient.transpose(0, 2, 1)
    return np.sqrt(np.linalg.eigvalsh(pixel_cov)[:, -1]).reshape(cells[1], cells[0])


def test_the_block_wise_uncertainty_equals_the_dense_formula(result):
    image_map, distance = projection_uncertainty(result)
    reference = _dense_projection_uncertainty(result, distance)
    assert image_map.values_px.shape == reference.shape
    np.testing.assert_allclose(image_map.values_px, reference, rtol=1e-6)


def test_the_aligning_rotation_is_scipys():
    rng = np.random.default_rng(5)
    sources = rng.normal(size=(40, 3))
    sources /= np.linalg.norm(sources, axis=1, keepdims=True)
    turn = Rotation.from_rotvec([0.02, -0.03, 0.01])
    targets = turn.apply(sources) + rng.normal(scale=1e-3, size=sources.shape)
    ours = _aligning_rotation(targets, sources)
    scipys = Rotation.align_vectors(targets, sources)[0].as_matrix()
    np.testing.assert_allclose(ours, scipys, atol=1e-12)
    assert np.isclose(np.linalg.det(ours), 1.0)


def _inked_fraction(image, box) -> float:
    left, top, width, height = box
    return float(np.mean(np.any(image[top : top + height, left : left + width] < 250, axis=2)))


def test_the_report_draws_every_panel_and_says_when_views_are_too_few(detection):
    from calib.intrinsics import report

    boxes = [(left, top, *report._PANEL_SIZE) for top in report._ROWS for left in report._COLUMNS]
    for views, cross_validated in ((detection.views, True), (detection.views[:7], False)):
        run = IntrinsicsRun(board=None, inputs={}, **solve_and_assess(views, detection.image_size_px))
        assert (run.cross_validation is not None) == cross_validated
        image = cv2.imdecode(np.frombuffer(intrinsics_report_png(run, "worst view text", "title"), np.uint8),
                             cv2.IMREAD_COLOR)
        inked = [_inked_fraction(image, box) for box in boxes]
        assert min(inked[:4] + inked[5:]) > 0.02, inked
        assert (inked[4] > 0.2) == cross_validated, inked  # the map fills its panel; without it, a title alone
