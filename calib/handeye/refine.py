"""gtsam refinement of the hand-eye chain by reprojection of every board corner in every view.

Unknowns: X and Y of the chain Y = A_i X C_i (see `calib.handeye.chain`), both gtsam Pose3. One factor per
corner compares the detected pixel with the prediction K, dist(X^-1 A_i^-1 Y p_k), under an isotropic pixel noise
and a Huber kernel whose threshold is in units of that noise. Optionally:
- per-view robot-pose corrections: A_i becomes an unknown with a prior centred on the measured pose;
- the intrinsics (fx, fy, cx, cy and the distortion coefficients) become an unknown with a prior from their
  calibration standard deviations (a parameter without one is held). When the camera file carries the
  calibration views' information on every parameter (`calib.intrinsics.information`), the prior is that instead:
  a Gaussian with their full information matrix, held coefficients (standard deviation 0) held, and those named in
  `RefinementOptions.freed_intrinsics` free, with an extra loose prior (FREED_PRIOR_SIGMAS) that only keeps the
  normal equations regular; the intrinsics views and the hand-eye views are then solved as one data set.
The pixel sigma and the robot's translation and rotation sigmas are estimated from the data by variance-component
estimation (`calib.handeye.variance_components`) unless given; a real arm's pose readings are often off by
millimetres, far more than its repeatability, and a prior that is too tight pushes that error into X.
Jacobians are analytic (gtsam's right perturbation, tangent order [rotation, translation]); the per-pixel
derivatives come from cv2.projectPoints. A view's corners form one factor (vectorised), whose Huber weights are
applied per corner.
The covariance of X, scaled by the a-posteriori variance factor, gives its 1-sigma uncertainty.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import gtsam
import numpy as np

from calib.handeye.variance_components import estimate_noise, huber_threshold
from calib.transforms import invert

DEFAULT_PIXEL_SIGMA_PX = 0.3
ROBOT_SIGMA_START_M, ROBOT_SIGMA_START_RAD = 5e-4, np.radians(0.05)
PIXEL_SIGMA_FLOOR_PX, ROBOT_SIGMA_FLOOR_M, ROBOT_SIGMA_FLOOR_RAD = 0.005, 1e-6, np.radians(1e-4)
HELD_SIGMA = 1e-6
INTRINSICS_NAMES = ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6")
# Loose priors of freed coefficients (dimensionless): wide against any lens, narrow enough to keep the normal
# equations regular.
FREED_PRIOR_SIGMAS = {"p1": 0.01, "p2": 0.01, "k3": 1.0, "k4": 1.0, "k5": 1.0, "k6": 1.0}
_X, _Y = gtsam.symbol("x", 0), gtsam.symbol("y", 0)
_K = gtsam.symbol("k", 0)


def _robot_key(i):
    return gtsam.symbol("a", i)


def _intrinsics_from_vector(vector):
    """(K, dist) from the refined intrinsics vector [fx, fy, cx, cy, k1, k2, p1, p2, k3, ...]."""
    K = np.array([[vector[0], 0, vector[2]], [0, vector[1], vector[3]], [0, 0, 1.0]])
    return K, np.asarray(vector[4:])


@dataclass(frozen=True)
class RefinementOptions:
    """What the refinement estimates besides X and Y. A sigma left None is estimated from the data (see
    `calib.handeye.variance_components`); a given one (robot per axis in m / rad, pixel per coordinate in px) is kept.

    `refine_intrinsics`: True refines them, False holds them, None lets `calib.handeye.joint_intrinsics` decide by
    the data (`refine_chain` itself treats None as False). `freed_intrinsics` names held coefficients to free
    (module docstring)."""

    robot_pose_corrections: bool = True
    robot_sigma_m: float | None = None
    robot_sigma_rad: float | None = None
    refine_intrinsics: bool | None = None
    pixel_sigma_px: float | None = None
    freed_intrinsics: tuple = ()


@dataclass
class RefinementResult:
    """The refined chain and its evidence.

    X's 1-sigma: translation in the X parent frame (m), rotation about X's axes (rad); `covariance_X` is the 6x6
    covariance in gtsam's tangent order [rotation, translation] (right perturbation of X). `per_view_rms_px` is the
    reprojection through the measured robot poses, `per_view_corrected_rms_px` through the corrected ones. `noise`
    holds the sigmas used and which were estimated. `covariance_intrinsics` is the covariance of the refined
    [fx, fy, cx, cy, k1, ...] (px, dimensionless), scaled like X's, when the intrinsics were refined.
    """

    X: np.ndarray
    Y: np.ndarray
    sigma_translation_m: np.ndarray
    sigma_rotation_rad: np.ndarray
    per_view_rms_px: list
    robot_poses: list
    camera_matrix: np.ndarray
    dist_coeffs: np.ndarray
    iterations: int
    final_error: float
    covariance_X: np.ndarray | None = None
    per_view_corrected_rms_px: list = field(default_factory=list)
    noise: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)
    covariance_intrinsics: np.ndarray | None = None


class _ViewProjection:
    """Projects one view's corners for given (X, Y, A, intrinsics) and caches the result with its Jacobians."""

    def __init__(self, object_points, A, camera_matrix, dist_coeffs):
        self.object_points = object_points
        self.A = A
        self.K0 = camera_matrix
        self.dist0 = dist_coeffs
        self._key = None
        self._value = None

    @staticmethod
    def intrinsics_vector(K, dist):
        return np.concatenate([[K[0, 0], K[1, 1], K[0, 2], K[1, 2]], dist])

    def evaluate(self, X, Y, A, intrinsics):
        key = (X.tobytes(), Y.tobytes(), A.tobytes(), None if intrinsics is None else intrinsics.tobytes())
        if key == self._key:
            return self._value
        K, dist = (self.K0, self.dist0) if intrinsics is None else _intrinsics_from_vector(intrinsics)
        AX = A @ X
        C = invert(AX) @ Y
        p_cam = self.object_points @ C[:3, :3].T + C[:3, 3]
        pixels, jac = cv2.projectPoints(p_cam, np.zeros(3), np.zeros(3), K, dist)
        board_in_a = invert(A) @ Y
        q_ee = self.object_points @ board_in_a[:3, :3].T + board_in_a[:3, 3]
        self._key = key
        self._value = (pixels.reshape(-1, 2), jac, p_cam, q_ee, C, X)
        return self._value


def _skews(points):
    """The cross-product matrices of N points (N x 3 x 3)."""
    out = np.zeros((len(points), 3, 3))
    out[:, 0, 1], out[:, 0, 2], out[:, 1, 2] = -points[:, 2], points[:, 1], -points[:, 0]
    out[:, 1, 0], out[:, 2, 0], out[:, 2, 1] = points[:, 2], -points[:, 1], points[:, 0]
    return out


def _view_factor(sigma_px, keys, projection: _ViewProjection, measured, robot_key, intrinsics_key):
    """All corners of one view in one factor: the whitened residuals (px / sigma, 2 per corner), each corner
    reweighted by Huber at `huber_threshold(2)` sigmas, as gtsam's robust models do at each linearisation."""
    threshold = huber_threshold(2)
    identity = np.broadcast_to(np.eye(3), (len(measured), 3, 3))
    skew_board = _skews(projection.object_points)

    def error(this, values, H):
        X = values.atPose3(_X).matrix()
        Y = values.atPose3(_Y).matrix()
        A = values.atPose3(robot_key).matrix() if robot_key is not None else projection.A
        intrinsics = values.atVector(intrinsics_key) if intrinsics_key is not None else None
        pixels, jac, p_cam, q_ee, C, _ = projection.evaluate(X, Y, A, intrinsics)
        residual = (pixels - measured) / sigma_px
        norms = np.linalg.norm(residual, axis=1)
        scale = np.sqrt(np.where(norms > threshold, threshold / np.maximum(norms, 1e-12), 1.0)) / sigma_px
        if H is not None:
            d_pixel = jac[:, 3:6].reshape(-1, 2, 3) * scale[:, None, None]
            H[0] = (d_pixel @ np.concatenate([_skews(p_cam), -identity], axis=2)).reshape(-1, 6)
            H[1] = (d_pixel @ C[:3, :3] @ np.concatenate([-skew_board, identity], axis=2)).reshape(-1, 6)
            slot = 2
            if robot_key is not None:
                H[slot] = (d_pixel @ X[:3, :3].T @ np.concatenate([_skews(q_ee), -identity], axis=2)).reshape(-1, 6)
                slot += 1
            if intrinsics_key is not None:
                H[slot] = (jac[:, 6:].reshape(len(measured), 2, -1) * scale[:, None, None]).reshape(2 * len(measured), -1)
        return (residual * scale[:, None] * sigma_px).ravel()

    return gtsam.CustomFactor(gtsam.noiseModel.Unit.Create(2 * len(measured)), keys, error)


def _sigma_start(options, camera) -> dict:
    """Starting (or fixed) sigmas of the noise groups: pixel (px per coordinate), robot translation (m), rotation
    (rad)."""
    return {"pixel": options.pixel_sigma_px or camera.rms_px or DEFAULT_PIXEL_SIGMA_PX,
            "robot_translation": options.robot_sigma_m or ROBOT_SIGMA_START_M,
            "robot_rotation": options.robot_sigma_rad or ROBOT_SIGMA_START_RAD}


def _estimated_groups(options) -> tuple:
    groups = [] if options.pixel_sigma_px else ["pixel"]
    if options.robot_pose_corrections:
        groups += [g for g, fixed in (("robot_translation", options.robot_sigma_m),
                                      ("robot_rotation", options.robot_sigma_rad)) if not fixed]
    return tuple(groups)


def refine_chain(views, A_list, X0, Y0, camera, options=RefinementOptions(), camera_std_devs=None) -> RefinementResult:
    """Refine X and Y (4x4, metres) from corner detections (ObservedView per view) and robot poses A_i.

    The pixel and robot noise are estimated from the residuals unless `options` fixes them; see the module docstring.
    """
    initial = gtsam.Values()
    initial.insert(_X, gtsam.Pose3(X0))
    initial.insert(_Y, gtsam.Pose3(Y0))
    ordering = gtsam.Ordering()
    for key in (_X, _Y):
        ordering.push_back(key)
    intrinsics_key = _K if options.refine_intrinsics else None
    projections = [_ViewProjection(v.object_points_m, A, camera.camera_matrix, camera.dist_coeffs)
                   for v, A in zip(views, A_list)]
    if options.robot_pose_corrections:
        for i, A in enumerate(A_list):
            initial.insert(_robot_key(i), gtsam.Pose3(A))
            ordering.push_back(_robot_key(i))
    if intrinsics_key is not None:
        start = _ViewProjection.intrinsics_vector(camera.camera_matrix, camera.dist_coeffs)
        initial.insert(_K, start)
        ordering.push_back(_K)
        if camera.information is not None:
            held = held_parameters(camera_std_devs, len(start), options.freed_intrinsics)
            prior = _information_prior(start, camera.information, held, options.freed_intrinsics)
        else:
            prior = gtsam.PriorFactorVector(_K, start, gtsam.noiseModel.Diagonal.Sigmas(
                intrinsics_prior_sigmas(camera_std_devs, len(start))))

    def build(sigmas):
        graph, groups = gtsam.NonlinearFactorGraph(), []
        robot_noise = gtsam.noiseModel.Diagonal.Sigmas(
            np.array([sigmas["robot_rotation"]] * 3 + [sigmas["robot_translation"]] * 3))
        if intrinsics_key is not None:
            graph.add(prior)
            groups += ["intrinsics_prior"] * len(start)
        for i, (view, A, projection) in enumerate(zip(views, A_list, projections)):
            robot_key = _robot_key(i) if options.robot_pose_corrections else None
            if robot_key is not None:
                graph.add(gtsam.PriorFactorPose3(robot_key, gtsam.Pose3(A), robot_noise))
                groups += ["robot_rotation"] * 3 + ["robot_translation"] * 3
            keys = [_X, _Y] + ([robot_key] if robot_key is not None else []) + ([_K] if intrinsics_key else [])
            graph.add(_view_factor(sigmas["pixel"], keys, projection, view.image_points_px, robot_key,
                                   intrinsics_key))
            groups += ["pixel"] * (2 * len(view.image_points_px))
        return graph, groups

    floors = {"pixel": PIXEL_SIGMA_FLOOR_PX, "robot_translation": ROBOT_SIGMA_FLOOR_M,
              "robot_rotation": ROBOT_SIGMA_FLOOR_RAD}
    estimate = estimate_noise(build, initial, _sigma_start(options, camera), _estimated_groups(options), ordering,
                              floors)
    return _collect(estimate, views, A_list, projections, camera, options)


def intrinsics_prior_sigmas(std_devs, count):
    """Prior sigmas of [fx, fy, cx, cy, k1, ...] from the camera file's std_devs; a parameter without one is held."""
    return np.array([max(float(std_devs.get(n, HELD_SIGMA)), HELD_SIGMA) for n in INTRINSICS_NAMES[:count]])


def held_parameters(std_devs, count, freed=()) -> np.ndarray:
    """Which of [fx, fy, cx, cy, k1, ...] the prior holds: no standard deviation (or 0) and not `freed`."""
    return np.array([float(std_devs.get(n, 0.0)) <= 0.0 and n not in freed for n in INTRINSICS_NAMES[:count]])


def _information_prior(start, information, held, freed):
    """The calibration views' Gaussian on the intrinsics (module docstring) as one factor on _K: whitened rows of
    the free parameters about the mean the views imply with the held ones at their start values, then one row per
    held parameter (HELD_SIGMA)."""
    free = ~held
    normal = information["normal_matrix"][np.ix_(free, free)].copy()
    names = [n for n, f in zip(INTRINSICS_NAMES, free) if f]
    normal += np.diag([1.0 / FREED_PRIOR_SIGMAS[n] ** 2 if n in freed else 0.0 for n in names])
    mean = start[free] + np.linalg.solve(normal, information["gradient"][free])
    whitening = np.linalg.cholesky(normal).T
    jacobian = np.zeros((len(start), len(start)))
    jacobian[:free.sum(), free] = whitening
    jacobian[free.sum():, held] = np.eye(held.sum()) / HELD_SIGMA

    def error(this, values, H):
        vector = values.atVector(_K)
        if H is not None:
            H[0] = jacobian
        return np.concatenate([whitening @ (vector[free] - mean), (vector[held] - start[held]) / HELD_SIGMA])

    return gtsam.CustomFactor(gtsam.noiseModel.Unit.Create(len(start)), [_K], error)


def _view_rms(projection, view, X, Y, A, intrinsics) -> float:
    pixels = projection.evaluate(X, Y, A, intrinsics)[0]
    return float(np.sqrt(np.mean(np.sum((pixels - view.image_points_px) ** 2, axis=1))))


def _collect(estimate, views, A_list, projections, camera, options) -> RefinementResult:
    values = estimate.values
    X = values.atPose3(_X).matrix()
    Y = values.atPose3(_Y).matrix()
    covariance = estimate.covariance[:6, :6]
    rotation_sigma = np.sqrt(np.diag(covariance[:3, :3]))
    translation_cov = X[:3, :3] @ covariance[3:, 3:] @ X[:3, :3].T
    intrinsics = values.atVector(_K) if options.refine_intrinsics else None
    robot_poses = [
        values.atPose3(_robot_key(i)).matrix() if options.robot_pose_corrections else A for i, A in enumerate(A_list)
    ]
    measured = [_view_rms(p, v, X, Y, A, intrinsics) for v, A, p in zip(views, A_list, projections)]
    corrected = [_view_rms(p, v, X, Y, A, intrinsics) for v, A, p in zip(views, robot_poses, projections)]
    K, dist = (camera.camera_matrix, camera.dist_coeffs) if intrinsics is None else _intrinsics_from_vector(intrinsics)
    covariance_intrinsics = None if intrinsics is None else estimate.covariance[-len(intrinsics):, -len(intrinsics):]
    return RefinementResult(
        X, Y, np.sqrt(np.diag(translation_cov)), rotation_sigma, measured, robot_poses, K, dist,
        estimate.rounds, estimate.graph.error(values), covariance, corrected, estimate.summary(),
        covariance_intrinsics=covariance_intrinsics,
    )
