"""The Fourier-series approximation of the kinematics: a truncated multivariate Fourier series of the FK.

Each output (TCP position x, y, z in metres and the 9 rotation-matrix entries) is a least-squares fit on the
tensor-product features prod_j b_j[k_j](q_j), with b_j = [1, cos q, sin q, ..., cos n_j q, sin n_j q]. A DH chain
is trigonometric of first order in every joint, so harmonics (1,...,1) reproduce the nominal FK to rounding; higher
harmonics absorb calibration residuals that are periodic in a joint (gear or encoder errors). The analytic
derivative of the series is the model's Jacobian, which `grasp.kinematics.dls_ik.solve_dls` uses.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import reduce

import numpy as np
import scipy.linalg



@dataclass(frozen=True)
class FourierKinematics:
    """Fitted series: `harmonics` (6 ints, the highest harmonic per joint) and `coefficients` (features, 12)."""

    harmonics: tuple
    coefficients: np.ndarray

    @classmethod
    def fit(cls, forward, harmonics=(1, 1, 1, 1, 1, 1), sample_count=None, seed=0) -> "FourierKinematics":
        """Least-squares fit to `forward(Q (N, 6)) -> T_base_tcp (N, 4, 4)` on uniform random q in [-pi, pi)^6.

        `sample_count` defaults to twice the number of features (prod of 2 n_j + 1).
        """
        harmonics = tuple(int(n) for n in harmonics)
        if len(harmonics) != 6 or min(harmonics) < 0:
            raise ValueError("harmonics must be 6 non-negative integers")
        count = sample_count or 2 * int(np.prod([2 * n + 1 for n in harmonics]))
        Q = np.random.default_rng(seed).uniform(-np.pi, np.pi, (count, 6))
        T = np.asarray(forward(Q))
        targets = np.concatenate([T[:, :3, 3], T[:, :3, :3].reshape(count, 9)], axis=1)
        coefficients = scipy.linalg.lstsq(_features(Q, harmonics), targets, lapack_driver="gelsy")[0]
        return cls(harmonics, coefficients)

    @property
    def feature_count(self) -> int:
        """Number of tensor-product features (rows of `coefficients`)."""
        return self.coefficients.shape[0]

    def term_counts(self, tolerance=1e-12) -> np.ndarray:
        """Per output (x, y, z, R00..R22) the number of coefficients whose magnitude exceeds `tolerance`."""
        return np.count_nonzero(np.abs(self.coefficients) > tolerance, axis=0)

    def raw(self, q) -> tuple[np.ndarray, np.ndarray]:
        """The series itself at q (..., 6): position (..., 3) in metres and rotation matrix (..., 3, 3), unprojected."""
        q = np.asarray(q, dtype=np.float64)
        values = _features(q.reshape(-1, 6), self.harmonics) @ self.coefficients
        values = values.reshape(q.shape[:-1] + (12,))
        return values[..., :3], values[..., 3:].reshape(q.shape[:-1] + (3, 3))

    def forward(self, q) -> np.ndarray:
        """T_base_tcp (..., 4, 4): the series' position and its rotation projected onto SO(3) (polar factor)."""
        p, R = self.raw(q)
        U, _, Vt = np.linalg.svd(R)
        D = np.ones(R.shape[:-1])
        D[..., 2] = np.sign(np.linalg.det(U @ Vt))
        T = np.zeros(R.shape[:-2] + (4, 4))
        T[..., :3, :3] = (U * D[..., None, :]) @ Vt
        T[..., :3, 3] = p
        T[..., 3, 3] = 1.0
        return T

    def jacobian(self, q) -> np.ndarray:
        """6x6 Jacobian [v; w] at q (6,) from the series' analytic derivative: v = dp/dq, [w]x = skew(dR/dq R^T)."""
        q = np.asarray(q, dtype=np.float64)
        bases = [_basis(q[j], n) for j, n in enumerate(self.harmonics)]
        slopes = [_basis_derivative(q[j], n) for j, n in enumerate(self.harmonics)]
        features = _outer(bases)
        p_R = features @ self.coefficients
        R = p_R[3:].reshape(3, 3)
        J = np.empty((6, 6))
        for j in range(6):
            d = _outer(bases[:j] + [slopes[j]] + bases[j + 1:]) @ self.coefficients
            W = d[3:].reshape(3, 3) @ R.T
            J[:3, j] = d[:3]
            J[3:, j] = 0.5 * np.array([W[2, 1] - W[1, 2], W[0, 2] - W[2, 0], W[1, 0] - W[0, 1]])
        return J


def _basis(angle, order) -> np.ndarray:
    """[1, cos q, sin q, ..., cos nq, sin nq] for one joint angle (rad)."""
    k = np.arange(1, order + 1)
    return np.concatenate([[1.0], np.column_stack([np.cos(k * angle), np.sin(k * angle)]).ravel()])


def _basis_derivative(angle, order) -> np.ndarray:
    """Derivative of `_basis` with respect to the angle (per rad)."""
    k = np.arange(1, order + 1)
    return np.concatenate([[0.0], np.column_stack([-k * np.sin(k * angle), k * np.cos(k * angle)]).ravel()])


def _outer(vectors) -> np.ndarray:
    """Flattened outer product of the per-joint bases: the feature vector of one q."""
    return reduce(np.multiply.outer, vectors).ravel()


def _features(Q, harmonics) -> np.ndarray:
    """Tensor-product features (N, F) of joint angles Q (N, 6), in the same order as `_outer`."""
    features = np.ones((Q.shape[0], 1))
    for j, order in enumerate(harmonics):
        k = np.arange(1, order + 1)
        angles = Q[:, j, None] * k
        basis = np.concatenate([np.ones((Q.shape[0], 1)),
                                np.stack([np.cos(angles), np.sin(angles)], axis=2).reshape(Q.shape[0], -1)], axis=1)
        features = (features[:, :, None] * basis[:, None, :]).reshape(Q.shape[0], -1)
    return features
