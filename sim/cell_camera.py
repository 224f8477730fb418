"""A camera for live captures in the simulated cell: renders the board as the flange-mounted D435i sees it."""

from __future__ import annotations

import numpy as np

from calib.boards import DEFAULT_BOARD_FILE, load_board
from calib.transforms import invert
from sim.board_renderer import render_board_view
from sim.camera_model import d435i_color_camera
from sim.handeye_cell import HANDEYE_IMAGE_NOISE_DN, T_BASE_BOARD_TRUE, T_EE_CAM_TRUE


class SimulatedCellCamera:
    """Grabs frames of the cell's board for a flange pose; `T_ee_cam` is where the camera really sits (metres)."""

    def __init__(self, T_ee_cam=T_EE_CAM_TRUE, camera=None, seed=0):
        self.T_ee_cam = np.asarray(T_ee_cam, dtype=float)
        self.camera = camera or d435i_color_camera()
        self.board = load_board(DEFAULT_BOARD_FILE)
        self.rng = np.random.default_rng(seed)

    def grab(self, T_base_ee) -> np.ndarray:
        """A grey uint8 frame with the flange at T_base_ee (4x4, metres)."""
        T_cam_board = invert(np.asarray(T_base_ee) @ self.T_ee_cam) @ T_BASE_BOARD_TRUE
        return render_board_view(self.camera, self.board, T_cam_board, self.rng, supersample=4, blur_sigma_px=0.9,
                                 noise_sigma_dn=HANDEYE_IMAGE_NOISE_DN).image
