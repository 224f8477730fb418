"""The intrinsics views' evidence on every parameter of the camera model, held ones included, for a later joint
solve (`calib handeye` refines the intrinsics with the hand-eye chain, see `calib.handeye.joint_intrinsics`).

At the solve, each used view is linearised (cv2.projectPoints Jacobian) and its board pose eliminated (Schur
complement, `calib.intrinsics.uncertainty.ViewJacobian`); summed over the views this gives the reduced normal
matrix N and right-hand side b of [fx, fy, cx, cy, k1, k2, p1, p2, k3(, k4, k5, k6)], divided by the residual
variance sigma^2 = sum r^2 / (2N_corners - P). Coefficients the model held (fixed k3, zeroed p1, p2) are included:
to first order the views say that the parameters lie N^-1 b from the solve, with information N, so a later solve
that frees a held coefficient still uses everything these views know about it.
"""

from __future__ import annotations

import cv2
import numpy as np

from calib.intrinsics.uncertainty import ViewJacobian

PARAMETER_NAMES = ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6")


def _free_count(result) -> int:
    options, count = result.options, 4 + len(result.dist_coeffs)
    return count - options.fix_aspect - 2 * options.zero_tangential - (options.fix_k3 and len(result.dist_coeffs) > 4)


def views_information(result) -> dict:
    """{"parameters": names, "normal_matrix": N / sigma^2, "gradient": b / sigma^2} of `result`'s used views (module
    docstring; units: the inverse squares of px and the dimensionless coefficients)."""
    names = PARAMETER_NAMES[:4 + len(result.dist_coeffs)]
    normal, gradient, squared, rows = 0.0, 0.0, 0.0, 0
    for fit in result.used:
        _, jacobian = cv2.projectPoints(fit.view.object_points_m, fit.rvec, fit.tvec_m, result.camera_matrix,
                                        result.dist_coeffs)
        residuals = fit.residuals_px.ravel()
        view = ViewJacobian(jacobian[:, 6:6 + len(names)], jacobian[:, :6], residuals)
        normal, gradient = normal + view.schur, gradient + view.gradient
        squared, rows = squared + float(residuals @ residuals), rows + residuals.size
    variance = squared / max(rows - _free_count(result) - 6 * len(result.used), 1)
    return {"parameters": list(names), "normal_matrix": (np.asarray(normal) / variance).tolist(),
            "gradient": (np.asarray(gradient) / variance).tolist()}
