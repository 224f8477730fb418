"""gtsam refinement of the hand-eye chain by reprojection of every board corner in every view.

Unknowns: X and Y of the chain Y = A_i X C_i (see `calib.handeye.chain`), both gtsam Pose3. One factor per
corner compares the detected pixel with the prediction K, dist(X^-1 A_i^-1 Y p_k), under an isotropic pixel noise
(the intrinsics RMS) and a Huber kernel. Optionally:
- per-view robot-pose corrections: A_i becomes an unknown with a prior from the robot's repeatability;
- the intrinsics (fx, fy, cx, cy and the distortion coefficients) become an unknown with a prior from their
  calibration standard deviations.
Jacobians are analytic (gtsam's right perturbation, tangent order [rotation, translation]); the per-pixel
derivatives come from cv2.projectPoints. A view's corners share one projection, cached per linearisation point.
The marginal covariance of X gives its 1-sigma uncertainty.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import gtsam
import numpy as np

from calib.transforms import invert

HUBER_K = 1.345
DEFAULT_PIXEL_SIGMA_PX = 0.3
_X, _Y = gtsam.symbol("x", 0), gtsam.symbol("y", 0)
_K = gtsam.symbol("k", 0)


def _robot_key(i):
    return gtsam.symbol("a", i)


def _intrinsics_from_vector(vector):
    """(K, dist) from the refined intrinsics vector [fx, fy, cx, cy, k1, k2, p1, p2, k3, ...]."""
    K = np.array([[vector[0], 0, vector[2]], [0, vector[1], vector[3]], [0, 0, 1.0]])
    return K, np.asarray(vector[4:])


def _skew(v):
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


@dataclass(frozen=True)
class RefinementOptions:
    """What the refinement estimates besides X and Y, and the priors of the optional unknowns."""

    robot_pose_corrections: bool = True
    robot_sigma_m: float = 1e-4
    robot_sigma_rad: float = np.radians(0.01)
    refine_intrinsics: bool = False
    pixel_sigma_px: float | None = None


@dataclass
class RefinementResult:
    """The refined chain, X's 1-sigma (translation in the X parent frame, m; rotation about X's axes, rad)."""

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
    extra: dict = field(default_factory=dict)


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


def _corner_factor(noise, keys, projection: _ViewProjection, k, measured, robot_key, intrinsics_key):
    p_b = projection.object_points[k]

    def error(this, values, H):
        X = values.atPose3(_X).matrix()
        Y = values.atPose3(_Y).matrix()
        A = values.atPose3(robot_key).matrix() if robot_key is not None else projection.A
        intrinsics = values.atVector(intrinsics_key) if intrinsics_key is not None else None
        pixels, jac, p_cam, q_ee, C, _ = projection.evaluate(X, Y, A, intrinsics)
        if H is not None:
            d_pixel_d_pcam = jac[2 * k : 2 * k + 2, 3:6]
            H[0] = d_pixel_d_pcam @ np.hstack([_skew(p_cam[k]), -np.eye(3)])
            H[1] = d_pixel_d_pcam @ C[:3, :3] @ np.hstack([-_skew(p_b), np.eye(3)])
            slot = 2
            if robot_key is not None:
                H[slot] = d_pixel_d_pcam @ X[:3, :3].T @ np.hstack([_skew(q_ee[k]), -np.eye(3)])
                slot += 1
            if intrinsics_key is not None:
                H[slot] = jac[2 * k : 2 * k + 2, 6:]
        return pixels[k] - measured

    return gtsam.CustomFactor(noise, keys, error)


def refine_chain(views, A_list, X0, Y0, camera, options=RefinementOptions(), camera_std_devs=None) -> RefinementResult:
    """Refine X and Y (4x4, metres) from corner detections (ObservedView per view) and robot poses A_i."""
    sigma = options.pixel_sigma_px or camera.rms_px or DEFAULT_PIXEL_SIGMA_PX
    noise = gtsam.noiseModel.Robust.Create(
        gtsam.noiseModel.mEstimator.Huber.Create(HUBER_K), gtsam.noiseModel.Isotropic.Sigma(2, sigma)
    )
    graph = gtsam.NonlinearFactorGraph()
    initial = gtsam.Values()
    initial.insert(_X, gtsam.Pose3(X0))
    initial.insert(_Y, gtsam.Pose3(Y0))
    intrinsics_key = _K if options.refine_intrinsics else None
    if intrinsics_key is not None:
        start = _ViewProjection.intrinsics_vector(camera.camera_matrix, camera.dist_coeffs)
        initial.insert(_K, start)
        prior_sigmas = _intrinsics_prior_sigmas(camera_std_devs, len(start))
        graph.add(gtsam.PriorFactorVector(_K, start, gtsam.noiseModel.Diagonal.Sigmas(prior_sigmas)))
    robot_noise = gtsam.noiseModel.Diagonal.Sigmas(
        np.array([options.robot_sigma_rad] * 3 + [options.robot_sigma_m] * 3)
    )
    projections = []
    for i, (view, A) in enumerate(zip(views, A_list)):
        robot_key = _robot_key(i) if options.robot_pose_corrections else None
        if robot_key is not None:
            initial.insert(robot_key, gtsam.Pose3(A))
            graph.add(gtsam.PriorFactorPose3(robot_key, gtsam.Pose3(A), robot_noise))
        keys = [_X, _Y] + ([robot_key] if robot_key is not None else []) + ([_K] if intrinsics_key else [])
        projection = _ViewProjection(view.object_points_m, A, camera.camera_matrix, camera.dist_coeffs)
        projections.append(projection)
        for k, measured in enumerate(view.image_points_px):
            graph.add(_corner_factor(noise, keys, projection, k, measured, robot_key, intrinsics_key))
    params = gtsam.LevenbergMarquardtParams()
    params.setRelativeErrorTol(1e-10)
    params.setAbsoluteErrorTol(1e-12)
    params.setMaxIterations(100)
    optimizer = gtsam.LevenbergMarquardtOptimizer(graph, initial, params)
    values = optimizer.optimize()
    return _collect(graph, values, views, A_list, projections, camera, options, optimizer)


def _intrinsics_prior_sigmas(std_devs, count):
    names = ["fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6"][:count]
    defaults = [5.0, 5.0, 5.0, 5.0] + [0.05] * (count - 4)
    std_devs = std_devs or {}
    return np.array([max(float(std_devs.get(n, d)), 1e-9) for n, d in zip(names, defaults)])


def _collect(graph, values, views, A_list, projections, camera, options, optimizer) -> RefinementResult:
    X = values.atPose3(_X).matrix()
    Y = values.atPose3(_Y).matrix()
    covariance = gtsam.Marginals(graph, values).marginalCovariance(_X)
    rotation_sigma = np.sqrt(np.diag(covariance[:3, :3]))
    translation_cov = X[:3, :3] @ covariance[3:, 3:] @ X[:3, :3].T
    intrinsics = values.atVector(_K) if options.refine_intrinsics else None
    robot_poses = [
        values.atPose3(_robot_key(i)).matrix() if options.robot_pose_corrections else A for i, A in enumerate(A_list)
    ]
    per_view = []
    for view, A, projection in zip(views, robot_poses, projections):
        pixels = projection.evaluate(X, Y, A, intrinsics)[0]
        per_view.append(float(np.sqrt(np.mean(np.sum((pixels - view.image_points_px) ** 2, axis=1)))))
    K, dist = (camera.camera_matrix, camera.dist_coeffs) if intrinsics is None else _intrinsics_from_vector(intrinsics)
    return RefinementResult(
        X, Y, np.sqrt(np.diag(translation_cov)), rotation_sigma, per_view, robot_poses, K, dist,
        optimizer.iterations(), graph.error(values),
    )
