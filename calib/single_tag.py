"""One AprilTag as the calibration target: a tag36h11 tag of a given id and size, e.g. a 48 mm tag on a flange.

The tag follows the board protocol of `calib.boards.Checkerboard` (`object_points()`, `detect(gray)`,
`implausibility(gray, detection)`, `describe()`, `label()`), with its four corners as the points. It is named on the
command line as `--tag FAMILY:ID:SIZE` (`--tag 36h11:3:0.048`) or in a board file as
`type: apriltag, family: 36h11, id: 3, tag_size_m: 0.048`; `tag_size_m` is the black square's edge in metres (the
AprilTag convention: the 8 x 8 bit square with its black border, without the white margin around it).

Tag frame: OpenCV's for a square marker (the one cv2.SOLVEPNP_IPPE_SQUARE expects), origin at the tag's centre, x to
the right and y up as printed, z out of the printed face (a camera sees the tag from +z). Corner k, in the order
aruco returns (top-left, top-right, bottom-right, bottom-left as printed), sits at
(-s/2, s/2, 0), (s/2, s/2, 0), (s/2, -s/2, 0), (-s/2, -s/2, 0) for s = tag_size_m.

Four corners of one square give a pose that is nearly ambiguous (IPPE's two solutions, one the other tilted back
through the line of sight); `calib.handeye.tag_poses` picks between them with the robot's motion.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from calib.errors import InputError
from calib.limits import BOARD_FEATURE_M, Range

# family as written -> OpenCV's dictionary; tag36h11 is the one AprilTag family the cell's fixtures use
TAG_FAMILIES = {"36h11": "DICT_APRILTAG_36h11"}
TAG_IDS = Range(0, 586, integer=True)  # tag36h11 has 587 codes
MIN_TAG_SIDE_PX = 24  # 3 px per bit: the edge profiles reach beyond the blur into the border and the margin
# The edge measurement of `refine_tag_corners`: profiles across each border edge.
EDGE_SPAN = (0.12, 0.88)  # the part of an edge profiled, as fractions from its start (the corners are blurred)
EDGE_SAMPLES = 8  # profiles per edge at least (one per pixel of edge length otherwise)
PROFILE_BITS = 0.6  # a profile reaches this many bits inside and outside: in the border, in the white margin
PROFILE_STEPS = 49
MIN_EDGE_CONTRAST_DN = 20.0  # grey levels between a profile's dark and light ends
MIN_EDGE_POINTS = 5
EDGE_OUTLIER_PX = 0.75  # an edge point farther off the fitted line is dropped (a speck, a glint)


def _family_name(family) -> str:
    """'36h11' from '36h11' or 'tag36h11' (any case); InputError for another family."""
    text = str(family).strip().lower()
    text = text[3:] if text.startswith("tag") else text
    if text not in TAG_FAMILIES:
        raise InputError(f"unknown tag family {family!r} (supported: {', '.join(TAG_FAMILIES)})")
    return text


@dataclass(frozen=True)
class SingleTag:
    """One AprilTag: `family` (36h11), `tag_id` and `tag_size_m` (the black square's edge, metres)."""

    family: str
    tag_id: int
    tag_size_m: float

    type_name = "apriltag"
    symmetric = False  # the tag's code fixes its corner order
    y_up = True  # OpenCV's square-marker frame: y up, z out of the printed face
    corner_count = 4

    @property
    def dictionary(self) -> str:
        """OpenCV's aruco dictionary of the family."""
        return TAG_FAMILIES[self.family]

    def object_points(self) -> np.ndarray:
        """The four corners in the tag frame (metres), 4 x 3, in aruco's order (see the module docstring)."""
        h = self.tag_size_m / 2
        return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])

    def centre_m(self) -> np.ndarray:
        """The tag's centre in its frame (metres): the origin."""
        return np.zeros(3)

    def outline_m(self) -> np.ndarray:
        """The tag's edge in its frame (metres), a closed 5 x 3 polygon."""
        return np.vstack([self.object_points(), self.object_points()[:1]])

    def detect(self, gray: np.ndarray, detector: str | None = None):
        """The tag's four corners in a grey uint8 image (pixels, aruco's order), refined to sub-pixel, or None when
        the tag is not seen, is seen more than once (which one is the target?) or its edges cannot be measured
        (`refine_tag_corners`). Other tags are ignored; `detector` is ignored (one detector).

        aruco (DICT_APRILTAG_36h11) decodes the tag and gives its outline; the corners are then where the lines
        fitted to the four edges of the black border meet. On the simulated cell's views these are 0.09 px from
        the truth on average, against 0.5 px for aruco's CORNER_REFINE_SUBPIX (cornerSubPix pulls the corner of a
        blurred square inward) and 0.7 px for its CORNER_REFINE_APRILTAG (half a pixel off along both axes).
        """
        from calib.boards import BoardDetection
        from calib.marker_boards import aruco_dictionary

        aruco = cv2.aruco.ArucoDetector(aruco_dictionary(self.dictionary), cv2.aruco.DetectorParameters())
        corners, ids, _rejected = aruco.detectMarkers(gray)
        if ids is None:
            return None
        quads = [quad.reshape(4, 2) for quad, tag_id in zip(corners, ids.ravel()) if tag_id == self.tag_id]
        if len(quads) != 1:
            return None
        refined = refine_tag_corners(gray, quads[0])
        if refined is None:
            return None
        return BoardDetection(refined, self.object_points(), "apriltag", np.arange(4))

    def implausibility(self, gray: np.ndarray, detection) -> str | None:
        """Why the corners cannot serve as the tag: too small in the image (`MIN_TAG_SIDE_PX`), or None."""
        side = _side_px(detection.image_points_px)
        if side < MIN_TAG_SIDE_PX:
            return f"the tag is {side:.1f} px across, too small for its corners (at least {MIN_TAG_SIDE_PX} px)"
        return None

    def describe(self) -> dict:
        """The tag as stored in board files and calibration records."""
        return {"type": self.type_name, "family": self.family, "id": self.tag_id, "tag_size_m": self.tag_size_m}

    def label(self) -> str:
        return f"tag{self.family} AprilTag id {self.tag_id}, {self.tag_size_m * 1000:g} mm"


def _bilinear(gray: np.ndarray, points_px: np.ndarray) -> np.ndarray:
    """Grey levels at sub-pixel positions (..., 2, pixels; pixel centres at integers), bilinear."""
    flat = points_px.reshape(-1, 1, 2).astype(np.float32)
    values = cv2.remap(gray.astype(np.float32), flat[..., 0], flat[..., 1], cv2.INTER_LINEAR,
                       borderMode=cv2.BORDER_REPLICATE)
    return values.reshape(points_px.shape[:-1])


def _edge_line(gray: np.ndarray, start_px, end_px, outward, bit_px: float):
    """The line (unit normal n, offset c: n . p = c, pixels) of the tag's border edge from `start_px` to `end_px`,
    or None when fewer than `MIN_EDGE_POINTS` points along it show a clear dark-to-light step.

    Across the edge at `EDGE_SAMPLES` points of its middle (`EDGE_SPAN`, away from the blurred corners), a profile
    from `PROFILE_BITS` bits inside (the black border) to as far outside (the white margin) is read; the edge point
    is where it crosses halfway between its dark and its light end, which a symmetric blur leaves in place. The
    line is fitted by total least squares, once more without points off it by more than `EDGE_OUTLIER_PX`.
    """
    along = np.linspace(*EDGE_SPAN, max(EDGE_SAMPLES, int(np.linalg.norm(end_px - start_px))))
    across = np.linspace(-PROFILE_BITS * bit_px, PROFILE_BITS * bit_px, PROFILE_STEPS)
    base = start_px + np.outer(along, end_px - start_px)
    profiles = _bilinear(gray, base[:, None, :] + across[None, :, None] * outward)
    end = PROFILE_STEPS // 4
    dark, light = profiles[:, :end].mean(axis=1), profiles[:, -end:].mean(axis=1)
    level = (dark + light) / 2
    above = profiles > level[:, None]
    first = np.argmax(above, axis=1)  # the first sample past halfway, from inside
    usable = (light - dark > MIN_EDGE_CONTRAST_DN) & (first > 0) & above.any(axis=1)
    if usable.sum() < MIN_EDGE_POINTS:
        return None
    rows, first = np.nonzero(usable)[0], first[usable]
    low, high = profiles[rows, first - 1], profiles[rows, first]
    offset = across[first - 1] + (level[rows] - low) / (high - low) * (across[1] - across[0])
    points = base[rows] + offset[:, None] * outward
    for _ in range(2):
        centre = points.mean(axis=0)
        normal = np.linalg.svd(points - centre)[2][1]
        keep = np.abs((points - centre) @ normal) <= EDGE_OUTLIER_PX
        if keep.sum() < MIN_EDGE_POINTS:
            return None
        points = points[keep]
    return normal, float(normal @ points.mean(axis=0))


def refine_tag_corners(gray: np.ndarray, quad_px: np.ndarray, rounds: int = 2) -> np.ndarray | None:
    """The corners (4 x 2, pixels) where the lines fitted to the tag's four border edges meet (`_edge_line`),
    starting from aruco's outline `quad_px` and measured again from the new corners `rounds` times; None when an
    edge cannot be measured or the profiles would leave the image."""
    quad = np.asarray(quad_px, dtype=np.float64).reshape(4, 2)
    height, width = gray.shape
    for _ in range(rounds):
        bit_px = _side_px(quad) / 8
        reach = PROFILE_BITS * bit_px + 1
        if np.any(quad < reach) or np.any(quad > np.array([width - 1, height - 1]) - reach):
            return None
        centre = quad.mean(axis=0)
        lines = []
        for k in range(4):
            start, end = quad[k], quad[(k + 1) % 4]
            direction = (end - start) / np.linalg.norm(end - start)
            outward = np.array([direction[1], -direction[0]])
            if outward @ ((start + end) / 2 - centre) < 0:
                outward = -outward
            line = _edge_line(gray, start, end, outward, bit_px)
            if line is None:
                return None
            lines.append(line)
        corners = []
        for k in range(4):  # corner k joins the edge before it (k-1 -> k) and the edge after it (k -> k+1)
            (n1, c1), (n2, c2) = lines[k - 1], lines[k]
            matrix = np.array([n1, n2])
            if abs(np.linalg.det(matrix)) < 1e-6:
                return None
            corners.append(np.linalg.solve(matrix, [c1, c2]))
        quad = np.array(corners)
    return quad


def _side_px(quad) -> float:
    """The mean side of a 4 x 2 quad (pixels)."""
    return float(np.linalg.norm(np.diff(quad, axis=0, append=quad[:1]), axis=1).mean())


def tag_from_description(data: dict, source=None) -> SingleTag:
    """A SingleTag from its board-file mapping (`family`, `id`, `tag_size_m`); InputError naming `source`."""
    try:
        family = _family_name(data.get("family"))
    except InputError as error:
        raise InputError(error.cause, source) from None
    tag_id = TAG_IDS.check(data.get("id"), "id", source)
    return SingleTag(family, tag_id, BOARD_FEATURE_M.check(data.get("tag_size_m"), "tag_size_m", source))


def parse_tag_spec(text: str) -> SingleTag:
    """A SingleTag from `--tag FAMILY:ID:SIZE` (size in metres), e.g. 36h11:3:0.048; InputError otherwise."""
    parts = str(text).split(":")
    if len(parts) != 3:
        raise InputError(f"--tag {text!r} must be FAMILY:ID:SIZE_M, e.g. 36h11:3:0.048")
    family, tag_id, size = (part.strip() for part in parts)
    try:
        tag_id, size = int(tag_id), float(size)
    except ValueError:
        raise InputError(f"--tag {text!r}: the id must be an integer and the size a number in metres, "
                         "e.g. 36h11:3:0.048") from None
    return tag_from_description({"family": family, "id": tag_id, "tag_size_m": size}, f"--tag {text}")
