"""The geometric Jacobian of a revolute chain from its DH frames."""

from __future__ import annotations

import numpy as np


def geometric_jacobian(frames, p_base_tcp) -> np.ndarray:
    """6x6 Jacobian [v; w] of the TCP in the base frame, from the DH frames T_base_0..6 (7, 4, 4) and the TCP point.

    Column i maps joint i's rate (rad/s) to the TCP linear velocity (m/s, rows 0-2) and the angular velocity (rad/s,
    rows 3-5): joint i turns about z of frame i-1 through that frame's origin.
    """
    axes = frames[:6, :3, 2]
    origins = frames[:6, :3, 3]
    J = np.empty((6, 6))
    J[:3] = np.cross(axes, np.asarray(p_base_tcp) - origins).T
    J[3:] = axes.T
    return J
