"""The global optimisation of ClearGrasp / Deep Depth Completion: depth from observed depth, normals and
occlusion boundaries, as one sparse linear least-squares problem with one unknown depth per pixel.

Squared residuals (depth in metres, pixels p and their 4-neighbours q):
  inertia     * (D_p - D0_p)                          on every observed pixel (D0_p > 0);
  smoothness  * (D_q - D_p)                           for each pixel and each of its 4 neighbours;
  tangent * fx * B_p * <P_q - P_p, n_p>               for each pixel and each of its 4 neighbours,
where P = D * ((u - cx)/fx, (cy - v)/fy, -1) is the back-projected point and n_p the normal, both in the camera
frame of ClearGrasp's normals (x right, y up, z toward the camera), and B_p = (1 - p_boundary)^3 the occlusion
weight. Pixels with an unknown normal or one facing away (n_z <= 0) carry no tangent residual. With
midpoint=True (ours) the residual of a pair uses the normalised mean normal of p and q instead of n_p: the
first-order version is biased on surfaces that curve within a few pixels (a test tube is 10 px wide at 320x240),
the midpoint one much less (measured in docs); midpoint=False is ClearGrasp's exact formulation. The normal
equations form a symmetric positive definite 5-point-stencil matrix, assembled directly from its 5 diagonals.

Solvers: "pcg" (default) runs conjugate gradients preconditioned by an exact sparse LDL^T factorisation (QDLDL,
AMD ordering: 20-30 % faster than SuperLU's LU on these blocks) of the unobserved-pixel block and the diagonal of
the observed block (the inertia term makes that block strongly diagonally dominant, so a dozen iterations reach
1e-8), started from the observed depth with the prior's depth in the holes (a third fewer iterations); "direct"
factors the whole matrix with SuperLU (minimum-degree ordering).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import qdldl
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from threadpoolctl import threadpool_limits

from grasp.depth.camera import Intrinsics
from grasp.depth.geometry import normalised, pixel_rays

MIN_OCCLUSION_WEIGHT = 0.001  # ClearGrasp stores 1000 * (1 - p)^3 in a uint16 PNG clipped to 1..999
MAX_OCCLUSION_WEIGHT = 0.999
PCG_RTOL = 1e-8  # 12 iterations on the 42 %-holes sample, within 0.3 um of a 1e-12 solve (1e-10: 15)
PCG_MAX_ITERATIONS = 200
_DIRECTIONS = ((0, 1), (1, 0), (0, -1), (-1, 0))


@dataclass(frozen=True)
class SolverWeights:
    """The weights of the three terms (ClearGrasp's defaults: inertia 1000, smoothness 0.001, tangent 1)."""

    inertia: float = 1000.0
    smoothness: float = 0.001
    tangent: float = 1.0


def occlusion_weight(boundary_probability: np.ndarray) -> np.ndarray:
    """The tangent-term weight (1 - p)^3 of an occlusion-boundary probability p, clipped as ClearGrasp stores it."""
    p = np.clip(np.nan_to_num(np.asarray(boundary_probability, dtype=np.float64), nan=0.0), 0.0, 1.0)
    return np.clip((1.0 - p) ** 3, MIN_OCCLUSION_WEIGHT, MAX_OCCLUSION_WEIGHT)


def _shifted(shape, dr: int, dc: int):
    """Slices (own, neighbour) selecting the pixels whose neighbour at (dr, dc) lies inside an image of shape."""
    rows, cols = shape
    own = (slice(max(0, -dr), rows - max(0, dr)), slice(max(0, -dc), cols - max(0, dc)))
    other = (slice(max(0, dr), rows - max(0, -dr)), slice(max(0, dc), cols - max(0, -dc)))
    return own, other


def build_system(depth_m, normals, weight, intrinsics: Intrinsics, weights: SolverWeights = SolverWeights(),
                 midpoint: bool = False, prior_m=None, prior_weight: float = 0.0):
    """The normal equations (N, g) of the least-squares problem; N is CSR, n = H*W unknowns in row-major order.

    depth_m: H x W metres (0 = unobserved); normals: H x W x 3 (x right, y up, z toward camera; unknown = zero or
    NaN); weight: H x W occlusion weights B in [0, 1]; prior_m: optional H x W metres (0 = none) that the
    unobserved pixels are kept near with prior_weight (a term like the inertia's, for regions the normals and
    boundaries leave without an anchor: the tangent term alone is satisfied by any scale of such a region).
    """
    depth = np.nan_to_num(np.asarray(depth_m, dtype=np.float64), nan=0.0)
    shape = depth.shape
    normals = np.nan_to_num(np.asarray(normals, dtype=np.float64), nan=0.0)
    rays = pixel_rays(intrinsics)
    diag = np.zeros(shape)
    right = np.zeros(shape)  # coupling of (r, c) and (r, c + 1)
    down = np.zeros(shape)  # coupling of (r, c) and (r + 1, c)
    observed = depth > 0
    diag[observed] += weights.inertia ** 2
    rhs = np.where(observed, weights.inertia ** 2 * depth, 0.0)
    if prior_m is not None and prior_weight > 0:
        prior = np.nan_to_num(np.asarray(prior_m, dtype=np.float64), nan=0.0)
        kept = ~observed & (prior > 0)
        diag[kept] += prior_weight ** 2
        rhs[kept] += prior_weight ** 2 * prior[kept]
    s2 = 2.0 * weights.smoothness ** 2  # each neighbour pair appears once from each side
    diag[:, 1:] += s2
    diag[:, :-1] += s2
    diag[1:, :] += s2
    diag[:-1, :] += s2
    right[:, :-1] -= s2
    down[:-1, :] -= s2
    w = weights.tangent * intrinsics.fx * np.asarray(weight, dtype=np.float64)
    w = np.where((normals[..., 2] > 0) & (w != 0), w, 0.0)
    beta = np.einsum("ijk,ijk->ij", normals, rays)  # <n_p, ray_p>
    # The midpoint normal of a pair and its products with the pair's two rays serve both directions along an axis.
    midpoint_products = {}
    for dr, dc in _DIRECTIONS:
        own, other = _shifted(shape, dr, dc)
        if midpoint:
            wp2 = np.where(normals[other][..., 2] > 0, w[own], 0.0) ** 2
            axis = (abs(dr), abs(dc))
            if axis in midpoint_products:
                alpha, b = midpoint_products[axis]  # the way back: own and other swap
            else:
                n = normalised(normals[own] + normals[other])
                b, alpha = np.einsum("ijk,ijk->ij", n, rays[own]), np.einsum("ijk,ijk->ij", n, rays[other])
                midpoint_products[axis] = b, alpha
        else:
            b = beta[own]
            alpha = np.einsum("ijk,ijk->ij", normals[own], rays[other])  # <n, ray_q>
            wp2 = w[own] ** 2
        diag[own] += wp2 * b ** 2
        diag[other] += wp2 * alpha ** 2
        coupling = -wp2 * alpha * b
        if dc == 1:
            right[own] += coupling
        elif dc == -1:
            right[other] += coupling
        elif dr == 1:
            down[own] += coupling
        else:
            down[other] += coupling
    cols = shape[1]
    r = right.ravel()[:-1]
    d = down.ravel()[:-cols]
    N = sp.diags([d, r, diag.ravel(), r, d], [-cols, -1, 0, 1, cols], format="csr")
    return N, rhs.ravel()


def _block_preconditioner(N, observed: np.ndarray) -> spla.LinearOperator:
    """Exact LDL^T on the unobserved block (symmetric positive definite, as a principal block of N), the inverse
    diagonal on the observed block."""
    holes = np.flatnonzero(~observed)
    seen = np.flatnonzero(observed)
    inverse_diag = 1.0 / N.diagonal()[seen]
    factor = None
    if holes.size:
        factor = qdldl.Solver(sp.triu(N[holes][:, holes], format="csc"), upper=True)

    def apply(residual):
        """M^-1 r: the LDL^T solve on the unobserved block, the inverse diagonal elsewhere."""
        out = np.empty_like(residual)
        out[seen] = inverse_diag * residual[seen]
        if factor is not None:
            out[holes] = factor.solve(residual[holes])
        return out

    return spla.LinearOperator(N.shape, matvec=apply, dtype=np.float64)


def solve_system(N, g, observed: np.ndarray, method: str = "pcg", x0=None) -> np.ndarray:
    """Solve N x = g; `observed` (flat bool) marks the pixels with a data term, x0 (flat, metres) is where
    conjugate gradients starts (None: zero). Falls back to the direct solve if conjugate gradients has not
    converged after PCG_MAX_ITERATIONS.

    BLAS runs on one thread: the vectors are short, and a multi-threaded OpenBLAS spends more time waking its
    threads (several times over on a busy machine) than computing.
    """
    with threadpool_limits(limits=1, user_api="blas"):
        return _solve(N, g, observed, method, x0)


def _solve(N, g, observed: np.ndarray, method: str, x0) -> np.ndarray:
    """solve_system without the thread limit."""
    if method == "pcg":
        x, info = spla.cg(N, g, x0=x0, M=_block_preconditioner(N, observed), rtol=PCG_RTOL,
                          maxiter=PCG_MAX_ITERATIONS)
        if info == 0:
            return x
    elif method != "direct":
        raise ValueError(f"unknown solver {method!r} (pcg or direct)")
    lu = spla.splu(N.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
    return lu.solve(g)


def optimise_depth(depth_m, normals, weight, intrinsics: Intrinsics, weights: SolverWeights = SolverWeights(),
                   method: str = "pcg", midpoint: bool = False, prior_m=None, prior_weight: float = 0.0) -> np.ndarray:
    """Solve for a dense depth image (metres, H x W float64) at the resolution of the inputs.

    See build_system for the inputs; at least one pixel must be observed.
    """
    depth = np.nan_to_num(np.asarray(depth_m, dtype=np.float64), nan=0.0)
    intrinsics.check_image(depth.shape)
    observed = depth.ravel() > 0
    if not observed.any():
        raise ValueError("the global optimisation needs at least one observed depth pixel")
    N, g = build_system(depth, normals, weight, intrinsics, weights, midpoint, prior_m, prior_weight)
    start = depth if prior_m is None else np.where(depth > 0, depth, np.nan_to_num(prior_m, nan=0.0))
    return solve_system(N, g, observed, method, start.ravel()).reshape(depth.shape)
