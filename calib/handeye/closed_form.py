"""The five closed-form AX=XB solvers of OpenCV's calibrateHandEye, run side by side."""

from __future__ import annotations

import cv2
import numpy as np

from calib.handeye.chain import consistency
from calib.transforms import make_transform, orthonormality_error


METHODS = {
    "TSAI": cv2.CALIB_HAND_EYE_TSAI,
    "PARK": cv2.CALIB_HAND_EYE_PARK,
    "HORAUD": cv2.CALIB_HAND_EYE_HORAUD,
    "ANDREFF": cv2.CALIB_HAND_EYE_ANDREFF,
    "DANIILIDIS": cv2.CALIB_HAND_EYE_DANIILIDIS,
}


def solve_closed_form(A_list, C_list, method="TSAI") -> np.ndarray:
    """X (4x4) of Y = A_i X C_i with one OpenCV method; A_i plays OpenCV's gripper2base, C_i its target2cam."""
    R_x, t_x = cv2.calibrateHandEye(
        [A[:3, :3] for A in A_list], [A[:3, 3] for A in A_list],
        [C[:3, :3] for C in C_list], [C[:3, 3] for C in C_list],
        method=METHODS[method],
    )
    return make_transform(R_x, t_x.ravel())


def compare_methods(A_list, C_list) -> dict:
    """{method: {"X": 4x4, "consistency": spread of Y}} for all five methods; a method that fails maps to None."""
    table = {}
    for name in METHODS:
        try:
            X = solve_closed_form(A_list, C_list, name)
        except cv2.error:
            table[name] = None
            continue
        if not np.all(np.isfinite(X)) or orthonormality_error(X[:3, :3]) > 1e-6:
            table[name] = None  # some methods return a reflection on inconsistent data
            continue
        table[name] = {"X": X, "consistency": consistency(A_list, X, C_list)}
    return table


def board_from_x(A_list, X, C_list) -> np.ndarray:
    """The mean Y given X: the board (eye-in-hand) or flange-board (eye-to-hand) pose."""
    return consistency(A_list, X, C_list)["Y"]
