"""Variance-component estimation on a gtsam factor graph: how noisy each group of measurements really is.

The graph's measurements fall into groups (pixels, robot translation, robot rotation, ...), each with one sigma.
Starting from a guess, the graph is solved, and each estimated group's sigma is rescaled by the root of its
chi-square over its redundancy (Foerstner): r_g = sum over the group's rows of 1 - h_ii, where h_ii is the diagonal of
the hat matrix J N^-1 J^T of the whitened Jacobian J (N = J^T J). At convergence every estimated group has
chi2/r = 1, so its sigma is what the residuals say. Groups whose sigma the user fixed keep it, and the covariance of
the unknowns is N^-1 scaled by the a-posteriori variance factor (total chi2 over total redundancy): 1-sigma from the
data's own scatter.

A robust kernel, where used, has its threshold in units of the current sigma (`huber_threshold`), so it only
touches residuals that are unlikely under the estimated noise.

`estimate_covariance_components` is the same estimator for factors whose covariance is a sum of components,
Sigma_i = sum_k c_k Q_ik (for example one error source seen through a view-dependent map plus another one seen
directly): with the whitening W_i of Sigma_i and R = I - H, component k has chi2_k = sum_i b_i^T W_i c_k Q_ik W_i^T b_i
and redundancy r_k = sum_i tr(W_i c_k Q_ik W_i^T R_ii), which add up to the totals; c_k <- c_k chi2_k / r_k.
With few measurements per component the estimate overfits: each component follows the chance scatter of the few
residuals it explains, the solve leans on the rows that happen to look precise, and the 1-sigma comes out too small
(six views, twelve components: half the Monte Carlo error). So when the redundancy per estimated component would be
below MIN_REDUNDANCY_PER_COMPONENT, the components named into one pool share one variance (its chi2 and
redundancy summed over its members), and the redundancy per variance is that of the pools.
"""

from __future__ import annotations

from dataclasses import dataclass

import gtsam
import numpy as np
from scipy.linalg import cho_factor, cho_solve
from scipy.stats import chi2

MAX_ROUNDS = 15
TOLERANCE = 0.01
MIN_REDUNDANCY_PER_COMPONENT = 10.0
OUTLIER_QUANTILE = 0.99


def huber_threshold(dimension: int) -> float:
    """Huber threshold (in sigmas of the whitened norm) at the 99 % quantile of chi-square with `dimension` dof."""
    return float(np.sqrt(chi2.ppf(OUTLIER_QUANTILE, dimension)))


def robust_diagonal(sigmas):
    """A diagonal noise model with a Huber kernel whose threshold is in units of `sigmas` (see `huber_threshold`)."""
    sigmas = np.asarray(sigmas, dtype=np.float64)
    return gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Huber.Create(huber_threshold(sigmas.size)),
                                          gtsam.noiseModel.Diagonal.Sigmas(sigmas))


@dataclass
class NoiseEstimate:
    """The solved graph, the sigma of every group, and the evidence: chi2 and redundancy per group."""

    values: gtsam.Values
    sigmas: dict
    chi2: dict
    redundancy: dict
    estimated: tuple
    rounds: int
    covariance: np.ndarray
    variance_factor: float
    graph: gtsam.NonlinearFactorGraph

    def summary(self) -> dict:
        """The sigmas and their evidence as plain data (for RefinementResult.noise)."""
        return {"sigmas": self.sigmas, "estimated": self.estimated, "chi2": self.chi2, "redundancy": self.redundancy,
                "variance_factor": self.variance_factor, "rounds": self.rounds}


def _optimize(graph, values, max_iterations):
    params = gtsam.LevenbergMarquardtParams()
    params.setRelativeErrorTol(1e-10)
    params.setAbsoluteErrorTol(1e-12)
    params.setMaxIterations(max_iterations)
    return gtsam.LevenbergMarquardtOptimizer(graph, values, params).optimize()


def group_statistics(graph, values, ordering, row_groups):
    """(chi2 per group, redundancy per group, N^-1 Cholesky factor) at `values`; row_groups names each whitened row."""
    A, b = graph.linearize(values).jacobian(ordering)
    factor = cho_factor(A.T @ A)
    h = np.sum(A * cho_solve(factor, A.T).T, axis=1)
    chi2_by, redundancy_by = {}, {}
    row_groups = np.asarray(row_groups)
    for group in dict.fromkeys(row_groups):
        rows = row_groups == group
        chi2_by[group] = float(np.sum(b[rows] ** 2))
        redundancy_by[group] = float(np.sum(1.0 - h[rows]))
    return chi2_by, redundancy_by, factor


def _iterate(solve_round, initial, variances, estimated, floors, pools=None) -> NoiseEstimate:
    """The shared iteration: `solve_round(variances, values) -> (values, graph, chi2_by, redundancy_by, factor)`;
    each estimated variance is rescaled by its chi2 / redundancy until every ratio is about 1 (or the variance sits
    at its floor). Fixed groups keep the sigma they were given. `pools` (estimated group -> pool name) ties groups:
    they get the ratio of their pool's summed chi2 over its summed redundancy."""
    given = {k: float(np.sqrt(v)) for k, v in variances.items()}
    variances = dict(variances)
    pools = pools or {k: k for k in estimated}
    values = initial
    for rounds in range(1, MAX_ROUNDS + 1):
        values, graph, chi2_by, redundancy_by, factor = solve_round(variances, values)
        pooled_chi2, pooled_redundancy = {}, {}
        for k in estimated:
            pooled_chi2[pools[k]] = pooled_chi2.get(pools[k], 0.0) + chi2_by[k]
            pooled_redundancy[pools[k]] = pooled_redundancy.get(pools[k], 0.0) + redundancy_by[k]
        ratios = {k: pooled_chi2[pools[k]] / max(pooled_redundancy[pools[k]], 1e-9) for k in estimated}
        converged = all(abs(np.sqrt(r) - 1) < TOLERANCE or variances[k] <= floors.get(k, 0) and r < 1
                        for k, r in ratios.items())
        if converged or rounds == MAX_ROUNDS:
            break
        for k, ratio in ratios.items():
            variances[k] = max(variances[k] * ratio, floors.get(k, 0.0))
    variance_factor = sum(chi2_by.values()) / max(sum(redundancy_by.values()), 1e-9)
    covariance = cho_solve(factor, np.eye(factor[0].shape[0])) * variance_factor
    sigmas = {k: float(np.sqrt(v)) if k in estimated else given[k] for k, v in variances.items()}
    return NoiseEstimate(values, sigmas, chi2_by, redundancy_by, tuple(estimated), rounds, covariance,
                         variance_factor, graph)


def estimate_noise(build, initial, sigmas, estimated, ordering, floors, max_iterations=100) -> NoiseEstimate:
    """Solve `build(sigmas) -> (graph, row_groups)` and re-estimate the `estimated` groups' sigmas until stable.

    `sigmas` maps group names to starting sigmas (fixed ones stay as given), `floors` to the smallest sigma a group
    may take (numerical safety where a group has almost no redundancy). `ordering` must list every unknown.
    """
    def solve_round(variances, values):
        graph, row_groups = build({k: float(np.sqrt(v)) for k, v in variances.items()})
        values = _optimize(graph, values, max_iterations)
        return (values, graph, *group_statistics(graph, values, ordering, row_groups))

    return _iterate(solve_round, initial, {k: float(v) ** 2 for k, v in sigmas.items()}, estimated,
                    {k: float(v) ** 2 for k, v in floors.items()})


def sqrt_information(covariance: np.ndarray) -> np.ndarray:
    """W with W^T W = covariance^-1 (upper triangular), the whitening of a full covariance."""
    return np.linalg.cholesky(np.linalg.inv(covariance)).T


def _component_statistics(graph, values, ordering, whitened):
    """(chi2, redundancy) per component and the N^-1 Cholesky factor; whitened[k][i] = W_i c_k Q_ik W_i^T."""
    A, b = graph.linearize(values).jacobian(ordering)
    factor = cho_factor(A.T @ A)
    influence = cho_solve(factor, A.T)
    dimension = next(iter(whitened.values()))[0].shape[0]
    chi2_by = dict.fromkeys(whitened, 0.0)
    redundancy_by = dict.fromkeys(whitened, 0.0)
    for i in range(A.shape[0] // dimension):
        rows = slice(i * dimension, (i + 1) * dimension)
        residual_block = np.eye(dimension) - A[rows] @ influence[:, rows]
        for name, blocks in whitened.items():
            chi2_by[name] += float(b[rows] @ blocks[i] @ b[rows])
            redundancy_by[name] += float(np.sum(blocks[i] * residual_block.T))
    return chi2_by, redundancy_by, factor


def pools_for_redundancy(redundancy, estimated, pools) -> dict:
    """Estimated component -> the variance it is estimated with: itself, or its pool (`pools`: component -> pool
    name) when `redundancy` (measurement rows less unknowns) per estimated component is below
    MIN_REDUNDANCY_PER_COMPONENT (module docstring)."""
    if not pools or redundancy >= MIN_REDUNDANCY_PER_COMPONENT * len(estimated):
        return {k: k for k in estimated}
    return {k: pools[k] for k in estimated}


def estimate_covariance_components(build, initial, components, variances, estimated, ordering, floors,
                                   max_iterations=100, pools=None) -> NoiseEstimate:
    """Solve `build(covariances) -> graph` (one factor per covariance, in order, each whitened by
    `sqrt_information` of it) and re-estimate the `estimated` components' variances until stable (module docstring).

    `components` maps names to per-factor unit shapes Q_ik (d x d), `variances` to starting (or fixed) c_k,
    `floors` to the smallest variance a component may take. `pools` (component -> pool name) names the components
    that share one variance when the data are too few to estimate each (`pools_for_redundancy`); pooled components
    start from their pool's mean variance. The estimate's `sigmas` are sqrt(c_k).
    """
    count = len(next(iter(components.values())))
    dimension = next(iter(components.values()))[0].shape[0]
    pools = pools_for_redundancy(count * dimension - initial.dim(), estimated, pools)
    variances = dict(variances)
    for pool in set(pools.values()):
        members = [k for k in estimated if pools[k] == pool]
        start = float(np.mean([variances[k] for k in members]))
        variances.update(dict.fromkeys(members, start))

    def solve_round(variances, values):
        covariances = [sum(variances[k] * components[k][i] for k in components) for i in range(count)]
        whitening = [sqrt_information(c) for c in covariances]
        graph = build(covariances)
        values = _optimize(graph, values, max_iterations)
        whitened = {k: [W @ (variances[k] * Q) @ W.T for W, Q in zip(whitening, components[k])] for k in components}
        return (values, graph, *_component_statistics(graph, values, ordering, whitened))

    return _iterate(solve_round, initial, variances, estimated, floors, pools)
