"""The hand-eye chain for both set-ups, written once as Y = A_i X C_i for every view i.

- eye-in-hand (camera on the flange, board on the table): A_i = T_base_ee, X = T_ee_cam, Y = T_base_board;
- eye-to-hand (camera fixed, board on the flange): A_i = T_ee_base, X = T_base_cam, Y = T_ee_board.
C_i is the board pose in the camera, T_cam_board. All transforms 4x4, metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib.errors import InputError
from calib.transforms import invert, mean_transform, rotation_angle_rad

SETUPS = ("eye-in-hand", "eye-to-hand")


@dataclass(frozen=True)
class ChainNames:
    """Frame names of X and Y for a set-up, as written to handeye.yaml."""

    x: str
    y: str


CHAIN_NAMES = {"eye-in-hand": ChainNames("T_ee_cam", "T_base_board"), "eye-to-hand": ChainNames("T_base_cam", "T_ee_board")}


def require_setup(setup: str) -> None:
    """Raise InputError for a set-up name other than eye-in-hand or eye-to-hand."""
    if setup not in SETUPS:
        raise InputError(f"unknown --setup {setup!r}; choose {' or '.join(SETUPS)}")


def robot_side(T_base_ee, setup: str) -> np.ndarray:
    """A_i for a set-up from the flange pose T_base_ee."""
    require_setup(setup)
    return T_base_ee if setup == "eye-in-hand" else invert(T_base_ee)


def predicted_cam_board(A, X, Y) -> np.ndarray:
    """T_cam_board predicted by the chain for one view: C = X^-1 A^-1 Y."""
    return invert(X) @ invert(A) @ Y


def per_view_constant(A_list, X, C_list) -> np.ndarray:
    """Y_i = A_i X C_i for every view (n x 4 x 4): they would all be equal for a perfect calibration."""
    return np.array([A @ X @ C for A, C in zip(A_list, C_list)])


def pose_deviations(A_list, X, C_list, Y=None):
    """(Y, mm, deg): per-view deviation of Y_i = A_i X C_i from Y (default: their mean), in mm and degrees."""
    Ys = per_view_constant(A_list, X, C_list)
    Y = mean_transform(Ys) if Y is None else Y
    mm = np.linalg.norm(Ys[:, :3, 3] - Y[:3, 3], axis=1) * 1000
    deg = np.degrees([rotation_angle_rad(Y[:3, :3].T @ Yi[:3, :3]) for Yi in Ys])
    return Y, mm, deg


def consistency(A_list, X, C_list) -> dict:
    """Spread of Y_i over the views: RMS and max deviation from their mean, in mm and degrees."""
    Y, dt, dr = pose_deviations(A_list, X, C_list)
    return {
        "translation_rms_mm": float(np.sqrt(np.mean(dt**2))),
        "translation_max_mm": float(dt.max()),
        "rotation_rms_deg": float(np.sqrt(np.mean(dr**2))),
        "rotation_max_deg": float(dr.max()),
        "Y": Y,
        "per_view_mm": dt,
        "per_view_deg": dr,
    }
