"""How well a solved camera model projects, over the whole image: mrcal-style uncertainty and a cross-validation.

RMS reprojection error says how well the model fits the corners it was solved on, not how well it will project
anything else. Two measures that do (see docs/intrinsics.md):

- `projection_uncertainty`: the 1-sigma of the projection of a point at a working distance, per pixel of a grid
  over the image. The covariance of every parameter (intrinsics and all board poses) comes from the solve's
  Jacobian, scaled by the residuals (sigma^2 = sum r^2 / (2N - P)). As in mrcal, the point is fixed in the board
  frames, not in the camera frame: a perturbed solve moves the camera frame with its board poses, so the point is
  carried through every view's perturbed pose and averaged before it is projected. The value per pixel is the
  standard deviation along the worst direction (sqrt of the larger eigenvalue of the 2x2 covariance).
- `cross_validation`: the views split into two disjoint halves (alternate views), each solved alone; the
  difference between the two models' projections over the image, after the rotation that best aligns their camera
  frames near the image centre (mrcal's projection difference at infinity, with its focus region). Differences
  well above the uncertainty mean the model itself is wrong (too few coefficients) or the data disagree.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from calib.projection import image_grid_px, pixel_rays, project_camera_points

GRID_CELLS = (16, 12)
# The two halves' camera frames are aligned on the rays within this fraction of min(width, height) of the image
# centre (mrcal's focus region): the difference there is the model's, not the frames'.
FOCUS_RADIUS_FRACTION = 1 / 6


@dataclass(frozen=True)
class ImageMap:
    """A value (px) at each point of an image grid: `values_px` (rows x cols) at `grid_px` (rows x cols x 2)."""

    grid_px: np.ndarray
    values_px: np.ndarray

    def at_corners_and_centre(self) -> dict:
        """The values at the image centre (bilinear) and at the four image corners, px."""
        rows, cols = self.values_px.shape
        v = self.values_px
        middle_r, middle_c = (rows - 1) / 2, (cols - 1) / 2
        r0, c0 = int(np.floor(middle_r)), int(np.floor(middle_c))
        fr, fc = middle_r - r0, middle_c - c0
        r1, c1 = min(r0 + 1, rows - 1), min(c0 + 1, cols - 1)
        centre = ((1 - fr) * (1 - fc) * v[r0, c0] + (1 - fr) * fc * v[r0, c1] + fr * (1 - fc) * v[r1, c0]
                  + fr * fc * v[r1, c1])
        return {"centre": float(centre), "top_left": float(v[0, 0]), "top_right": float(v[0, -1]),
                "bottom_left": float(v[-1, 0]), "bottom_right": float(v[-1, -1])}

    def summary(self) -> dict:
        """Centre, corners, median and maximum, px (rounded for records)."""
        values = {key: round(value, 4) for key, value in self.at_corners_and_centre().items()}
        values["median"] = round(float(np.median(self.values_px)), 4)
        values["max"] = round(float(self.values_px.max()), 4)
        return values


def _intrinsic_columns(jacobian: np.ndarray, result) -> tuple[list[str], np.ndarray]:
    """The free intrinsic parameters of the solve and their columns of a cv2.projectPoints Jacobian.

    projectPoints orders its columns rvec(3), tvec(3), fx, fy, cx, cy, distortion; the model options decide which
    are free (fx = fy * aspect under fix_aspect, p1 = p2 = 0 under zero_tangential, k3 = 0 under fix_k3).
    """
    options = result.options
    K = result.camera_matrix
    names, columns = [], []
    if options.fix_aspect:
        names.append("f")
        columns.append(jacobian[:, 6] + (K[1, 1] / K[0, 0]) * jacobian[:, 7])
    else:
        names += ["fx", "fy"]
        columns += [jacobian[:, 6], jacobian[:, 7]]
    names += ["cx", "cy"]
    columns += [jacobian[:, 8], jacobian[:, 9]]
    coefficient_names = ["k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6"][: options.coefficient_count]
    for index, name in enumerate(coefficient_names):
        if (options.zero_tangential and name in ("p1", "p2")) or (options.fix_k3 and name == "k3"):
            continue
        names.append(name)
        columns.append(jacobian[:, 10 + index])
    return names, np.stack(columns, axis=1)


class ViewJacobian:
    """One used view linearised at the solve, and its terms of the normal equations with its pose eliminated.

    `intrinsic` (2m x k) and `pose` (2m x 6, rvec then tvec) are the Jacobian's columns, `residuals` (2m, px) the
    detected minus the projected corners. With D = pose^T pose and B = intrinsic^T pose: `pose_inverse` = D^-1,
    `coupling` = B D^-1, `schur` = intrinsic^T intrinsic - B D^-1 B^T (the view's share of the intrinsics' reduced
    normal matrix) and `gradient` = intrinsic^T r - B D^-1 pose^T r (its share of the reduced right-hand side).
    """

    def __init__(self, intrinsic: np.ndarray, pose: np.ndarray, residuals: np.ndarray):
        self.intrinsic, self.pose, self.residuals = intrinsic, pose, residuals
        self.pose_inverse = np.linalg.inv(pose.T @ pose)
        coupling = intrinsic.T @ pose
        self.coupling = coupling @ self.pose_inverse
        self.schur = intrinsic.T @ intrinsic - self.coupling @ coupling.T
        self.gradient = intrinsic.T @ residuals - self.coupling @ (pose.T @ residuals)


def view_jacobians(result) -> tuple[list[str], list[ViewJacobian]]:
    """The free intrinsic parameters' names and every used view's linearisation at the solve (see ViewJacobian)."""
    names, views = [], []
    for fit in result.used:
        _, jacobian = cv2.projectPoints(fit.view.object_points_m, fit.rvec, fit.tvec_m, result.camera_matrix,
                                        result.dist_coeffs)
        names, intrinsic = _intrinsic_columns(jacobian, result)
        views.append(ViewJacobian(intrinsic, jacobian[:, :6], fit.residuals_px.ravel()))
    return names, views


@dataclass(frozen=True)
class CovarianceBlocks:
    """The parameter covariance of a solve in blocks, unscaled (multiply by `sigma_px`^2): `intrinsic` (k x k) of
    the free intrinsics `names`, `couplings` (k x 6n, each used view's B D^-1 of ViewJacobian) and `pose_inverses`
    (n x 6 x 6, each view's D^-1). The pose block of the covariance is couplings^T intrinsic couplings plus the
    pose inverses on its diagonal; the intrinsic-pose block is -intrinsic couplings. `sigma_px` is the posterior
    pixel sigma, sqrt(sum r^2 / (2N - P))."""

    names: list
    intrinsic: np.ndarray
    couplings: np.ndarray
    pose_inverses: np.ndarray
    sigma_px: float


def covariance_blocks(result) -> CovarianceBlocks:
    """The covariance of the free intrinsics and every used view's (rvec, tvec) of a solve, in blocks (see
    CovarianceBlocks): the inverse of the normal matrix with the poses eliminated view by view, never the whole
    P x P matrix."""
    names, views = view_jacobians(result)
    r = np.concatenate([v.residuals for v in views])
    dof = max(len(r) - (len(names) + 6 * len(views)), 1)
    return CovarianceBlocks(names, np.linalg.pinv(sum(v.schur for v in views)),
                            np.concatenate([v.coupling for v in views], axis=1),
                            np.stack([v.pose_inverse for v in views]), float(np.sqrt(r @ r / dof)))


def parameter_covariance(result) -> tuple[list[str], np.ndarray, float]:
    """Covariance of the free intrinsics followed by each used view's (rvec, tvec), from the solve's Jacobian.

    Returns (intrinsic parameter names, covariance P x P, posterior pixel sigma). Units: px for focal lengths and
    principal point, dimensionless coefficients, radians and metres for the poses. Assembled from
    `covariance_blocks`.
    """
    blocks = covariance_blocks(result)
    k, n = len(blocks.names), len(blocks.pose_inverses)
    intrinsic_covariance, couplings = blocks.intrinsic, blocks.couplings
    covariance = np.zeros((k + 6 * n, k + 6 * n))
    covariance[:k, :k] = intrinsic_covariance
    covariance[:k, k:] = -intrinsic_covariance @ couplings
    covariance[k:, :k] = covariance[:k, k:].T
    covariance[k:, k:] = couplings.T @ intrinsic_covariance @ couplings
    for i, pose_inverse in enumerate(blocks.pose_inverses):
        covariance[k + 6 * i : k + 6 * i + 6, k + 6 * i : k + 6 * i + 6] += pose_inverse
    return blocks.names, blocks.sigma_px**2 * covariance, blocks.sigma_px


def correlations(names, covariance) -> dict:
    """Correlation coefficients between the intrinsic parameters, {(a, b): rho} for a before b in `names`."""
    k = len(names)
    block = covariance[:k, :k]
    scale = np.sqrt(np.diag(block))
    rho = block / np.outer(scale, scale)
    return {(names[a], names[b]): float(rho[a, b]) for a in range(k) for b in range(a + 1, k)}


def default_working_distance_m(result) -> float:
    """The median distance (metres) of the used views' boards from the camera."""
    return float(np.median([np.linalg.norm(f.tvec_m) for f in result.used]))


def _rotations_and_jacobians(rvecs) -> tuple[np.ndarray, np.ndarray]:
    """Rotation matrices (n x 3 x 3) of rotation vectors (n x 3, rad) and their derivatives, n x 3 x 3 x 3 with
    [v, k] = dR_v / d rvec_k (cv2.Rodrigues, analytic)."""
    rotations, jacobians = zip(*(cv2.Rodrigues(np.asarray(r, dtype=np.float64).reshape(3, 1)) for r in rvecs))
    return np.stack(rotations), np.stack(jacobians).reshape(-1, 3, 3, 3)


def projection_uncertainty(result, working_distance_m=None, cells=GRID_CELLS) -> tuple[ImageMap, float]:
    """1-sigma (px, worst direction) of projecting a point at `working_distance_m` (metres along the optical axis;
    default: the median board distance), over a grid of the image. Returns the map and the distance used."""
    distance = working_distance_m or default_working_distance_m(result)
    blocks = covariance_blocks(result)
    grid = image_grid_px(result.image_size_px, cells)
    points_cam = pixel_rays(grid.reshape(-1, 2), result.camera_matrix, result.dist_coeffs) * distance
    _, jacobian = cv2.projectPoints(points_cam, np.zeros(3), np.zeros(3), result.camera_matrix, result.dist_coeffs)
    m, k = len(points_cam), len(blocks.names)
    _, intrinsic = _intrinsic_columns(jacobian, result)
    d_pixel_d_point = jacobian[:, 3:6].reshape(m, 2, 3)  # d q / d tvec = d q / d p at rvec = 0
    fits = result.used
    n = len(fits)
    R, dR = _rotations_and_jacobians([f.rvec for f in fits])
    points_board = (points_cam[None] - np.stack([f.tvec_m for f in fits])[:, None]) @ R  # R^T (p - t), n x m x 3
    # d (R p) / d rvec_k = dR_k p: n x (k, i) x m, then m x n x i x k
    d_point_d_rvec = (dR.reshape(n, 9, 3) @ points_board.transpose(0, 2, 1)).reshape(n, 3, 3, m).transpose(3, 0, 2, 1)
    d_pixel_d_rvec = d_pixel_d_point[:, None] @ d_point_d_rvec
    d_pixel_d_tvec = np.broadcast_to(d_pixel_d_point[:, None], (m, n, 2, 3))
    d_pixel_d_pose = np.concatenate([d_pixel_d_rvec, d_pixel_d_tvec], axis=3) / n  # G_v per view, m x n x 2 x 6
    # G cov G^T by blocks, with G = (G_intr, G_1 ... G_n):
    # (G_intr - G_poses couplings^T) intrinsic (...)^T + sum over the views of G_v D_v^-1 G_v^T, times sigma^2
    all_poses = d_pixel_d_pose.transpose(0, 2, 1, 3).reshape(m, 2, 6 * n)
    reduced = intrinsic.reshape(m, 2, k) - all_poses @ blocks.couplings.T
    own_poses = (d_pixel_d_pose @ blocks.pose_inverses @ d_pixel_d_pose.transpose(0, 1, 3, 2)).sum(axis=1)
    pixel_cov = blocks.sigma_px**2 * (reduced @ blocks.intrinsic @ reduced.transpose(0, 2, 1) + own_poses)
    worst = np.sqrt(np.maximum(np.linalg.eigvalsh(pixel_cov)[:, -1], 0.0))
    return ImageMap(grid, worst.reshape(cells[1], cells[0])), distance


def _focus_pixels(image_size_px) -> np.ndarray:
    """Pixels (N x 2) filling the disc of radius FOCUS_RADIUS_FRACTION x min(width, height) about the image centre."""
    width, height = image_size_px
    radius = FOCUS_RADIUS_FRACTION * min(width, height)
    u, v = np.meshgrid(np.linspace(-radius, radius, 15), np.linspace(-radius, radius, 15))
    inside = u**2 + v**2 <= radius**2
    return np.stack([u[inside] + (width - 1) / 2, v[inside] + (height - 1) / 2], axis=1)


def _unit(rays):
    return rays / np.linalg.norm(rays, axis=1, keepdims=True)


def _aligning_rotation(targets, sources) -> np.ndarray:
    """The rotation R (3 x 3) minimising sum |target - R source|^2 over pairs of unit vectors (N x 3 each): Kabsch's
    solution, the SVD of the vectors' correlation with the sign fixed so that R is proper."""
    u, _, vt = np.linalg.svd(targets.T @ sources)
    return u @ np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))]) @ vt


def projection_difference(model_a, model_b, image_size_px, cells=GRID_CELLS) -> ImageMap:
    """|q_b - q| over an image grid: each pixel q unprojected through model a, turned by the rotation that best
    aligns a's rays with b's near the image centre (see FOCUS_RADIUS_FRACTION), and projected through model b
    (models are (K, dist) pairs; px)."""
    grid = image_grid_px(image_size_px, cells).reshape(-1, 2)
    focus = _focus_pixels(image_size_px)
    R_b_a = _aligning_rotation(_unit(pixel_rays(focus, *model_b)), _unit(pixel_rays(focus, *model_a)))
    rays_a = pixel_rays(grid, *model_a)
    reprojected = project_camera_points(rays_a @ R_b_a.T, *model_b)
    return ImageMap(grid.reshape(cells[1], cells[0], 2),
                    np.linalg.norm(reprojected - grid, axis=1).reshape(cells[1], cells[0]))


def split_halves(fits):
    """Two disjoint halves of the used views: alternate views, in name order."""
    ordered = sorted(fits, key=lambda f: f.view.name)
    return [f.view for f in ordered[0::2]], [f.view for f in ordered[1::2]]


def cross_validation(result, solve, cells=GRID_CELLS) -> ImageMap | None:
    """Projection difference (px) between models solved on two disjoint halves of the used views; `solve(views)`
    returns the model (K, dist) with the same model options (e.g. `calib.intrinsics.zhang.solve_model`). None when
    a half is too small to solve."""
    from calib.intrinsics.zhang import MIN_VIEWS, concurrently

    first, second = split_halves(result.used)
    if min(len(first), len(second)) < MIN_VIEWS:
        return None
    a, b = concurrently(solve, (first, second))
    return projection_difference(a, b, result.image_size_px, cells)
