"""Calibration-target models and board files.

A board knows its geometry (object points in metres, in the board frame) and how to find itself in a grey image.
The solvers only ever see (object_points, image_points) pairs, so a new target type is a new class with the same
methods: the plain checkerboard here, ChArUco and AprilGrid in `calib.marker_boards`, one AprilTag in
`calib.single_tag`. `symmetric` says whether the detector's corner order can flip or turn between views (only a
checkerboard's can); `y_up` whether the frame has y up and z out of the printed face (Kalibr's AprilGrid, a single
tag), so that a camera sees the board from +z, not from -z.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
import re

import numpy as np

from calib.errors import InputError
from calib.files import load_mapping
from calib.limits import BOARD_CORNERS, BOARD_FEATURE_M

DEFAULT_BOARD_FILE = Path(__file__).resolve().parent.parent / "data" / "sample_boards" / "checkerboard_9x7_20mm.yaml"


@dataclass(frozen=True)
class BoardDetection:
    """Corners found in one image: `image_points_px` (N x 2) and the matching `object_points_m` (N x 3), with the
    corners' ids on boards whose corners carry them."""

    image_points_px: np.ndarray
    object_points_m: np.ndarray
    method: str
    corner_ids: np.ndarray | None = None


@dataclass(frozen=True)
class Checkerboard:
    """A plain checkerboard with `cols` x `rows` inner corners and square side `square_size_m` (metres).

    Board frame: origin at the first inner corner, x along a row (cols direction), y along a column, z into the
    board (so the board plane is z = 0 and a camera in front of it sees +z pointing away). Corner k sits at
    ((k % cols) * s, (k // cols) * s, 0), the order OpenCV's detectors return.
    """

    cols: int
    rows: int
    square_size_m: float

    type_name = "checkerboard"
    symmetric = True  # a half turn (and a mirrored detector order) looks the same
    y_up = False  # y down and z into the printed face, so a camera sees it from -z

    @property
    def pattern_size(self) -> tuple[int, int]:
        """OpenCV's patternSize: (inner corners per row, inner corners per column)."""
        return (self.cols, self.rows)

    @property
    def corner_count(self) -> int:
        return self.cols * self.rows

    def object_points(self) -> np.ndarray:
        """All inner corners in the board frame, metres, shape (cols*rows, 3), OpenCV order."""
        grid = np.mgrid[0 : self.cols, 0 : self.rows].T.reshape(-1, 2).astype(np.float64)
        return np.hstack([grid * self.square_size_m, np.zeros((grid.shape[0], 1))])

    def centre_m(self) -> np.ndarray:
        """The middle of the corner grid, board frame (metres)."""
        return np.array([(self.cols - 1) / 2, (self.rows - 1) / 2, 0.0]) * self.square_size_m

    def outline_m(self) -> np.ndarray:
        """The inner-corner grid's outline in the board frame (metres), a closed 5 x 3 polygon."""
        w, h = (self.cols - 1) * self.square_size_m, (self.rows - 1) * self.square_size_m
        return np.array([[0, 0, 0], [w, 0, 0], [w, h, 0], [0, h, 0], [0, 0, 0]], dtype=np.float64)

    def detect(self, gray: np.ndarray, detector: str = "sb") -> BoardDetection | None:
        """Find every inner corner in a grey uint8 image with sub-pixel accuracy, or return None.

        See `calib.checkerboard_detection` for the detector strategies.
        """
        from calib.checkerboard_detection import detect_checkerboard_corners

        found = detect_checkerboard_corners(gray, self.pattern_size, detector)
        if found is None:
            return None
        corners_px, method = found
        return BoardDetection(corners_px, self.object_points(), method)

    def implausibility(self, gray: np.ndarray, detection: BoardDetection) -> str | None:
        """Why a detection cannot be this board (a false or partial grid, see `calib.detection_checks`), or None."""
        from calib import detection_checks as checks

        return (
            checks.grid_order_cause(detection.image_points_px, self.pattern_size)
            or checks.projective_residual_cause(detection.object_points_m, detection.image_points_px)
            or checks.board_continues_cause(gray, detection.image_points_px, self.pattern_size)
        )

    def describe(self) -> dict:
        """The board as stored in board files and calibration records."""
        return {"type": self.type_name, "inner_corners": [self.cols, self.rows], "square_size_m": self.square_size_m}

    def label(self) -> str:
        return f"{self.cols}x{self.rows} checkerboard, {self.square_size_m * 1000:g} mm squares"


def _positive_ints(data, key, count, minimum, source, hint):
    """`count` integers in minimum..BOARD_CORNERS.high (a board side's corners, squares or tags); InputError
    naming `key` and the source otherwise."""
    values = data.get(key)
    if (
        not isinstance(values, (list, tuple))
        or len(values) != count
        or not all(isinstance(v, int) and not isinstance(v, bool) for v in values)
        or min(values) < minimum
        or max(values) > BOARD_CORNERS.high
    ):
        raise InputError(f"{key} must be {count} integers in {minimum}..{BOARD_CORNERS.high}: {hint}", source)
    return [int(v) for v in values]


def _length_m(data, key, source) -> float:
    """A board feature's side (m) within BOARD_FEATURE_M; a value in millimetres is named as such."""
    return BOARD_FEATURE_M.check(data.get(key), key, source)


def _charuco_from_description(data, source):
    from calib.marker_boards import CharucoBoard, dictionary_names

    squares = _positive_ints(data, "squares", 2, 3, source, "[squares along x, squares along y]")
    square = _length_m(data, "square_size_m", source)
    marker = _length_m(data, "marker_size_m", source)
    if marker >= square:
        raise InputError(f"marker_size_m {marker} must be smaller than square_size_m {square}", source)
    dictionary = data.get("dictionary")
    if dictionary not in dictionary_names():
        raise InputError(f"dictionary {dictionary!r} is not an OpenCV aruco dictionary (e.g. DICT_5X5_100)", source)
    return CharucoBoard(squares[0], squares[1], square, marker, dictionary)


def _aprilgrid_from_description(data, source):
    """An AprilGrid from our keys (tags, tag_size_m, tag_spacing) or Kalibr's (tagCols, tagRows, tagSize,
    tagSpacing)."""
    from calib.marker_boards import AprilGrid

    if "tagCols" in data or "tagRows" in data:
        data = {"tags": [data.get("tagCols"), data.get("tagRows")], "tag_size_m": data.get("tagSize"),
                "tag_spacing": data.get("tagSpacing"), "dictionary": data.get("tagFamily", "tag36h11")}
    if data.get("dictionary", "tag36h11") not in ("tag36h11", "t36h11", "DICT_APRILTAG_36h11"):
        raise InputError("an AprilGrid uses tag36h11 tags", source)
    tags = _positive_ints(data, "tags", 2, 1, source, "[tag columns, tag rows]")
    size = _length_m(data, "tag_size_m", source)
    spacing = data.get("tag_spacing")
    if not isinstance(spacing, (int, float)) or isinstance(spacing, bool) or not 0 < spacing < 2:
        raise InputError("tag_spacing must be the gap between tags as a fraction of the tag size (e.g. 0.3)", source)
    return AprilGrid(tags[0], tags[1], size, float(spacing))


def board_from_description(data: dict, source="board description"):
    """Build a board from its stored mapping; errors name `source`.

    `type: checkerboard` (`inner_corners`, `square_size_m`), `type: charuco` (`squares`, `square_size_m`,
    `marker_size_m`, `dictionary`), `type: aprilgrid` (`tags`, `tag_size_m`, `tag_spacing`; Kalibr's
    `target_type: aprilgrid` file with tagCols/tagRows/tagSize/tagSpacing is read as well) or `type: apriltag`
    (one tag: `family`, `id`, `tag_size_m`; see `calib.single_tag`).
    """
    board_type = data.get("type", data.get("target_type"))
    if board_type == "charuco":
        return _charuco_from_description(data, source)
    if board_type == "aprilgrid":
        return _aprilgrid_from_description(data, source)
    if board_type == "apriltag":
        from calib.single_tag import tag_from_description

        return tag_from_description(data, source)
    if board_type != "checkerboard":
        raise InputError(f"unsupported board type {board_type!r} (supported: checkerboard, charuco, aprilgrid, "
                         "apriltag)", source)
    corners = _positive_ints(data, "inner_corners", 2, 2, source, "[cols, rows]")
    return Checkerboard(corners[0], corners[1], _length_m(data, "square_size_m", source))


def load_board(path):
    """Read a board YAML file."""
    return board_from_description(load_mapping(path, "board file"), path)


def board_from_pattern(pattern: str, square_size_m: float) -> Checkerboard:
    """Build a checkerboard from a `COLSxROWS` inner-corner pattern string and a square size in metres."""
    match = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", pattern or "")
    if not match:
        raise InputError(f"--pattern {pattern!r} must look like 9x6 (inner corners per row x per column)")
    return board_from_description(
        {"type": "checkerboard", "inner_corners": [int(match[1]), int(match[2])], "square_size_m": square_size_m},
        "--pattern/--square",
    )


def resolve_board(board_file=None, pattern=None, square_size_m=None, tag=None):
    """Pick the board from command-line style options: a file, a pattern + square size, a single tag's
    `FAMILY:ID:SIZE` (`calib.single_tag.parse_tag_spec`), or the default board."""
    if tag is not None:
        if board_file or pattern or square_size_m is not None:
            raise InputError("give one of --board, --pattern/--square or --tag, not several")
        from calib.single_tag import parse_tag_spec

        return parse_tag_spec(tag)
    if board_file and pattern:
        raise InputError("give either --board or --pattern/--square, not both")
    if pattern:
        if square_size_m is None:
            raise InputError("--pattern needs --square (the square size in metres)")
        return board_from_pattern(pattern, square_size_m)
    if square_size_m is not None:
        raise InputError("--square needs --pattern")
    return load_board(board_file or DEFAULT_BOARD_FILE)
