"""gtsam refinement of the chain Y = A_i X C_i when only board poses are known (no corners, e.g. another detector).

One factor per view with the 6-vector error Log(Y^-1 A_i X C_i) (rotation first, radians, then metres), a prior
noise of `ROTATION_SIGMA_RAD` and `TRANSLATION_SIGMA_M`, and a Huber kernel. The marginal covariance of X is scaled by
the a-posteriori variance factor (chi-square over degrees of freedom), so its 1-sigma reflects the data's own scatter.
"""

from __future__ import annotations

import gtsam
import numpy as np

from calib.handeye.refine import RefinementResult, HUBER_K

ROTATION_SIGMA_RAD = np.radians(0.1)
TRANSLATION_SIGMA_M = 1e-3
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


def refine_chain_from_poses(A_list, C_list, X0, Y0) -> RefinementResult:
    """Refine X and Y (4x4, metres) from robot poses A_i and board poses C_i alone."""
    sigmas = np.array([ROTATION_SIGMA_RAD] * 3 + [TRANSLATION_SIGMA_M] * 3)
    noise = gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Huber.Create(HUBER_K),
                                           gtsam.noiseModel.Diagonal.Sigmas(sigmas))
    graph = gtsam.NonlinearFactorGraph()
    for A, C in zip(A_list, C_list):
        graph.add(_view_factor(noise, A, C))
    initial = gtsam.Values()
    initial.insert(_X, gtsam.Pose3(X0))
    initial.insert(_Y, gtsam.Pose3(Y0))
    params = gtsam.LevenbergMarquardtParams()
    params.setRelativeErrorTol(1e-12)
    params.setAbsoluteErrorTol(1e-20)
    optimizer = gtsam.LevenbergMarquardtOptimizer(graph, initial, params)
    values = optimizer.optimize()
    X, Y = values.atPose3(_X).matrix(), values.atPose3(_Y).matrix()
    dof = max(6 * len(A_list) - 12, 1)
    variance_factor = 2.0 * graph.error(values) / dof
    covariance = gtsam.Marginals(graph, values).marginalCovariance(_X) * variance_factor
    translation_cov = X[:3, :3] @ covariance[3:, 3:] @ X[:3, :3].T
    return RefinementResult(
        X, Y, np.sqrt(np.diag(translation_cov)), np.sqrt(np.diag(covariance[:3, :3])), [], list(A_list),
        None, None, optimizer.iterations(), graph.error(values),
    )
