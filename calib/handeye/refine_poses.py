"""gtsam refinement of the chain Y = A_i X C_i when only board poses are known (no corners, e.g. another detector).

One factor per view with the 6-vector discrepancy Log(Y^-1 A_i X C_i) of Y_i = A_i X C_i from Y, at the board
(rotation first, radians, then metres), under a full covariance with a Huber kernel in units of it. The
discrepancy has two sources, each with one sigma per axis:
- errors that turn or shift the camera (the robot's orientation error, a pose read at the wrong time, the mount):
  at the camera they are a small 6-vector e, at the board Ad(C_i^-1) e, so a turn swings the board by its distance
  and the covariance depends on the view;
- the detector's error of the board pose, about the board itself (its depth axis usually the worst).
So Sigma_i = Ad(C_i^-1) diag(camera) Ad(C_i^-1)^T + diag(board), and the twelve variances are estimated from the
residuals by variance-component estimation (`estimate_covariance_components`); with too few views for twelve
(below MIN_REDUNDANCY_PER_COMPONENT redundant rows each: fewer than 22 views) four, one per source and kind shared
by its three axes (POOLS). The covariance of X is scaled by
the a-posteriori variance factor, so its 1-sigma reflects the data's own scatter.
"""

from __future__ import annotations

import gtsam
import numpy as np

from calib.handeye.refine import RefinementResult
from calib.handeye.variance_components import estimate_covariance_components, huber_threshold, sqrt_information

SIDES = ("camera", "board")
GROUPS = tuple(f"{side}_{kind}_{axis}" for side in SIDES for kind in ("rotation", "translation") for axis in "xyz")
ROTATION_SIGMA_START_RAD = np.radians(0.1)
TRANSLATION_SIGMA_START_M = 1e-3
FLOORS = {g: (1e-7 if "rotation" in g else 1e-8) ** 2 for g in GROUPS}  # variances (rad^2, m^2)
# With few views the three axes of each source and kind share one variance (`pools_for_redundancy`).
POOLS = {g: g[:-2] for g in GROUPS}
_X, _Y = gtsam.symbol("x", 0), gtsam.symbol("y", 0)
_STEP = 1e-7


def _chain_error(X, Y, A, C) -> np.ndarray:
    return gtsam.Pose3.Logmap(Y.between(gtsam.Pose3(A) * X * gtsam.Pose3(C)))


def _view_factor(noise, A, C):
    def error(this, values, H):
        X, Y = values.atPose3(_X), values.atPose3(_Y)
        e = _chain_error(X, Y, A, C)
        if H is not None:
            for slot, moved in ((0, lambda d: (X.retract(d), Y)), (1, lambda d: (X, Y.retract(d)))):
                J = np.zeros((6, 6))
                for k in range(6):
                    d = np.zeros(6)
                    d[k] = _STEP
                    J[:, k] = (_chain_error(*moved(d), A, C) - _chain_error(*moved(-d), A, C)) / (2 * _STEP)
                H[slot] = J
        return e

    return gtsam.CustomFactor(noise, [_X, _Y], error)


def _components(C_list) -> dict:
    """Per group, the unit covariance shape it adds to each view's discrepancy at the board (6 x 6)."""
    shapes = {g: [] for g in GROUPS}
    for C in C_list:
        to_board = gtsam.Pose3(C).inverse().AdjointMap()
        for axis in range(6):
            shapes[GROUPS[axis]].append(np.outer(to_board[:, axis], to_board[:, axis]))
            shapes[GROUPS[6 + axis]].append(np.diag(np.eye(6)[axis]))
    return shapes


def refine_chain_from_poses(A_list, C_list, X0, Y0, sigmas=None) -> RefinementResult:
    """Refine X and Y (4x4, metres) from robot poses A_i and board poses C_i alone.

    `sigmas` ({group in GROUPS: rad or m}) fixes the noise instead of estimating it.
    """
    kernel = gtsam.noiseModel.mEstimator.Huber.Create(huber_threshold(6))

    def build(covariances):
        graph = gtsam.NonlinearFactorGraph()
        for A, C, covariance in zip(A_list, C_list, covariances):
            noise = gtsam.noiseModel.Robust.Create(
                kernel, gtsam.noiseModel.Gaussian.SqrtInformation(sqrt_information(covariance)))
            graph.add(_view_factor(noise, A, C))
        return graph

    initial = gtsam.Values()
    initial.insert(_X, gtsam.Pose3(X0))
    initial.insert(_Y, gtsam.Pose3(Y0))
    ordering = gtsam.Ordering()
    ordering.push_back(_X)
    ordering.push_back(_Y)
    start = sigmas or {g: ROTATION_SIGMA_START_RAD if "rotation" in g else TRANSLATION_SIGMA_START_M for g in GROUPS}
    components = _components(C_list)
    estimate = estimate_covariance_components(build, initial, components, {g: s**2 for g, s in start.items()},
                                              () if sigmas else GROUPS, ordering, FLOORS, pools=POOLS)
    X, Y = estimate.values.atPose3(_X).matrix(), estimate.values.atPose3(_Y).matrix()
    covariance = estimate.covariance[:6, :6]
    translation_cov = X[:3, :3] @ covariance[3:, 3:] @ X[:3, :3].T
    noise = {**estimate.summary(), "chain_rms_at_board": _chain_rms_at_board(components, estimate.sigmas)}
    return RefinementResult(
        X, Y, np.sqrt(np.diag(translation_cov)), np.sqrt(np.diag(covariance[:3, :3])), [], list(A_list),
        None, None, estimate.rounds, estimate.graph.error(estimate.values), covariance, [], noise,
    )


def _chain_rms_at_board(components, sigmas) -> dict:
    """RMS magnitude over the views of the discrepancy both sources make at the board (mm, deg)."""
    covariances = [sum(sigmas[g] ** 2 * components[g][i] for g in GROUPS) for i in range(len(components[GROUPS[0]]))]
    return {"translation_mm": float(np.sqrt(np.mean([np.trace(c[3:, 3:]) for c in covariances])) * 1000),
            "rotation_deg": float(np.degrees(np.sqrt(np.mean([np.trace(c[:3, :3]) for c in covariances]))))}
