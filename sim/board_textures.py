"""The printed appearance of id boards (ChArUco, AprilGrid, a single AprilTag) as exact texel maps, for the renderer.

Every edge of these boards (squares, marker bits, tag gaps) falls on a whole number of texels, so looking a board
point up in the texel map gives the printed pattern exactly: the texel size only has to divide every feature size,
it does not limit the accuracy of the rendered edges. Reflectance is 0 for black ink and 1 for white paper; paper
extends `QUIET_ZONE_M` beyond the pattern, the table (TABLE_REFLECTANCE) beyond the paper.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from calib.marker_boards import AprilGrid, CharucoBoard, aruco_dictionary
from calib.single_tag import SingleTag

QUIET_ZONE_M = 0.015
TAG_MARGIN_BITS = 2  # a single tag's white plate beyond its black border (12 mm for a 48 mm tag)
_MAX_SUBDIVISION = 64


@dataclass(frozen=True)
class BoardTexture:
    """Reflectance texels (rows x cols float32, row 0 at the top as printed), each `texel_m` square; board point
    (x, y) lies in texel column (x - x_min_m) / texel_m and, for a y-down board frame, row (y - y_edge_m) / texel_m,
    for a y-up frame row (y_edge_m - y) / texel_m."""

    texels: np.ndarray
    texel_m: float
    x_min_m: float
    y_edge_m: float
    y_up: bool

    def lookup(self, x_m: np.ndarray, y_m: np.ndarray, outside: float) -> np.ndarray:
        """Reflectance at board points (metres, arrays of one shape); `outside` beyond the texels."""
        col = np.floor((x_m - self.x_min_m) / self.texel_m)
        row = np.floor(((self.y_edge_m - y_m) if self.y_up else (y_m - self.y_edge_m)) / self.texel_m)
        rows, cols = self.texels.shape
        inside = (col >= 0) & (col < cols) & (row >= 0) & (row < rows)
        values = np.full(x_m.shape, outside, dtype=np.float32)
        values[inside] = self.texels[row[inside].astype(np.intp), col[inside].astype(np.intp)]
        return values


def _common_texel(*lengths_m) -> float:
    """The largest texel (metres) that divides every length into whole texels: the first length / k."""
    for k in range(1, _MAX_SUBDIVISION + 1):
        texel = lengths_m[0] / k
        if all(abs(length / texel - round(length / texel)) < 1e-6 for length in lengths_m):
            return texel
    raise ValueError(f"no texel up to 1/{_MAX_SUBDIVISION} of {lengths_m[0]} divides {lengths_m}")


def _marker_texels(dictionary, marker_id: int, side_texels: int) -> np.ndarray:
    """A marker as reflectance texels (side x side float32), from OpenCV's own marker image (border of 1 bit)."""
    return cv2.aruco.generateImageMarker(dictionary, marker_id, side_texels, borderBits=1).astype(np.float32) / 255


def charuco_texture(board: CharucoBoard) -> BoardTexture:
    """The ChArUco board as printed: markers in the white squares, the other squares black, paper around."""
    dictionary = aruco_dictionary(board.dictionary)
    bit = board.marker_size_m / (dictionary.markerSize + 2)
    margin = (board.square_size_m - board.marker_size_m) / 2
    texel = _common_texel(bit, board.square_size_m, margin, QUIET_ZONE_M)
    square, quiet = round(board.square_size_m / texel), round(QUIET_ZONE_M / texel)
    marker = round(board.marker_size_m / texel)
    texels = np.ones((board.squares_y * square + 2 * quiet, board.squares_x * square + 2 * quiet), np.float32)
    texels[quiet:-quiet, quiet:-quiet] = 0.0
    opencv_board = board.opencv_board
    for corners, marker_id in zip(opencv_board.getObjPoints(), opencv_board.getIds().ravel()):
        left, top = np.asarray(corners).reshape(-1, 3)[:, :2].min(axis=0)
        col, row = quiet + round(left / texel), quiet + round(top / texel)
        cell_col, cell_row = quiet + (col - quiet) // square * square, quiet + (row - quiet) // square * square
        texels[cell_row : cell_row + square, cell_col : cell_col + square] = 1.0
        texels[row : row + marker, col : col + marker] = _marker_texels(dictionary, int(marker_id), marker)
    return BoardTexture(texels, texel, -quiet * texel, -quiet * texel, y_up=False)


def aprilgrid_texture(board: AprilGrid) -> BoardTexture:
    """Kalibr's AprilGrid as printed: tag36h11 tags with black squares at the gap crossings, paper around."""
    dictionary = aruco_dictionary(board.dictionary)
    gap = board.tag_spacing * board.tag_size_m
    texel = _common_texel(board.tag_size_m / 8, gap, QUIET_ZONE_M)
    tag, gap_t, quiet = round(board.tag_size_m / texel), round(gap / texel), round(QUIET_ZONE_M / texel)
    pitch = tag + gap_t
    width = board.tag_cols * pitch + gap_t + 2 * quiet  # gap squares reach one gap beyond the outer tags
    height = board.tag_rows * pitch + gap_t + 2 * quiet
    texels = np.ones((height, width), np.float32)
    for i in range(board.tag_cols + 1):
        for j in range(board.tag_rows + 1):
            texels[quiet + j * pitch : quiet + j * pitch + gap_t, quiet + i * pitch : quiet + i * pitch + gap_t] = 0
    for tag_id in range(board.tag_cols * board.tag_rows):
        tag_row, tag_col = divmod(tag_id, board.tag_cols)
        top = quiet + gap_t + (board.tag_rows - 1 - tag_row) * pitch  # y up: tag row 0 is printed at the bottom
        left = quiet + gap_t + tag_col * pitch
        texels[top : top + tag, left : left + tag] = _marker_texels(dictionary, tag_id, tag)
    x_min = -(quiet + gap_t) * texel
    y_top = (board.tag_rows * pitch - gap_t) * texel + (gap_t + quiet) * texel
    return BoardTexture(texels, texel, x_min, y_top, y_up=True)


def single_tag_texture(tag: SingleTag) -> BoardTexture:
    """One AprilTag as printed on a plate: the tag (8 x 8 bits, black border included) with `TAG_MARGIN_BITS` bits
    of white plate around it, the table beyond. The tag frame has its origin at the centre and y up."""
    bit = tag.tag_size_m / 8
    margin = TAG_MARGIN_BITS
    texels = np.ones((8 + 2 * margin, 8 + 2 * margin), np.float32)
    texels[margin:-margin, margin:-margin] = _marker_texels(aruco_dictionary(tag.dictionary), tag.tag_id, 8)
    edge = (4 + margin) * bit
    return BoardTexture(texels, bit, -edge, edge, y_up=True)


def board_y_up(board) -> bool:
    """True for boards whose frame has y up and z out of the printed face (Kalibr's AprilGrid): a camera sees them
    from +z, where it sees a checkerboard or a ChArUco board from -z."""
    return board.y_up


def board_texture(board) -> BoardTexture:
    """The texel map of an id board (ChArUco, AprilGrid or a single AprilTag)."""
    if isinstance(board, CharucoBoard):
        return charuco_texture(board)
    if isinstance(board, AprilGrid):
        return aprilgrid_texture(board)
    if isinstance(board, SingleTag):
        return single_tag_texture(board)
    raise TypeError(f"no texture for {type(board).__name__}")
