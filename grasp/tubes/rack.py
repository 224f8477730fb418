"""What the cell knows about its rack, and where that rack is in completed depth.

The rack's top is an opaque plane that the D435 measures well, with a grid of holes (rows x cols at a known pitch
and hole radius) and tubes of a known radius range standing in them. locate_rack finds it in the camera frame:

1. candidates for the rack top: the support plane and the densest layers parallel to it and 1-15 cm above it
   that hold a quarter of the points the top should give (a box or another object's top may be denser than a
   small rack), each refitted to the points within band_m of it; steps 2-3 run on each, and the layer the grid
   fits best is the rack's top;
2. in that plane, the largest connected patch of the layer's points gives the rack's outline (a minimum-area
   rectangle: its centre and its direction);
3. the hole grid is slid over the patch (1 mm steps, up to a pitch each way, both ways round): the offset where the
   holes are emptiest and the solid top between them fullest places the grid.
The rack frame (T_cam_rack) has its origin at the centre of the top, z out of the top, x along a row.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from calib.errors import InputError
from calib.files import load_mapping
from calib.limits import RACK_HOLES, RACK_PITCH_M, TUBE_RADIUS_M, TUBE_TILT_DEG
from grasp.tubes.cloud import SupportPlane, fit_plane

RASTER_M = 0.001  # cell of the in-plane occupancy raster
MIN_RACK_HEIGHT_M = 0.01
MAX_RACK_HEIGHT_M = 0.15
MIN_TOP_FRACTION = 0.25  # of the points a fully seen rack top gives
LAYER_CANDIDATES = 3


@dataclass(frozen=True)
class RackDescription:
    """The rack the cell works with: hole pitch (m), rows, cols (holes along a row), hole radius (m), the outer
    radius range of its tubes at the top (m; a cap's radius when capped), and the largest tilt of a tube in its
    hole (deg). The default is the cell's 5 x 10 rack of 16 mm tubes."""

    pitch_m: float = 0.022
    rows: int = 5
    cols: int = 10
    hole_radius_m: float = 0.0095
    tube_radius_m: tuple[float, float] = (0.0055, 0.0105)
    max_tilt_deg: float = 8.0

    @classmethod
    def from_mapping(cls, data: dict, where: str = "rack description") -> "RackDescription":
        """A description from a mapping with pitch_m, rows, cols, hole_radius_m and optionally
        tube_radius_range_m [min, max] and max_tilt_deg (the rack entry of a P-tubes.yaml qualifies), each within
        its range (see rack_fields)."""
        missing = [key for key in ("pitch_m", "rows", "cols", "hole_radius_m") if not isinstance(data, dict)
                   or key not in data]
        if missing:
            raise InputError(f"needs pitch_m, rows, cols and hole_radius_m (no {missing[0]})", where)
        fields = rack_fields(data, where)
        default = cls()
        top = min(fields["hole_radius_m"], default.tube_radius_m[1])
        return cls(fields["pitch_m"], fields["rows"], fields["cols"], fields["hole_radius_m"],
                   fields.get("tube_radius_range_m", (default.tube_radius_m[0], top + 0.001)),
                   fields.get("max_tilt_deg", default.max_tilt_deg))

    def hole_grid(self) -> np.ndarray:
        """The hole centres in the rack frame's x-y plane (m), row by row: (rows * cols) x 2."""
        cols, rows = np.meshgrid(np.arange(self.cols), np.arange(self.rows))
        return np.column_stack([((cols - (self.cols - 1) / 2) * self.pitch_m).ravel(),
                                ((rows - (self.rows - 1) / 2) * self.pitch_m).ravel()])

    def solid_area_m2(self) -> float:
        """Area of the top between the holes (m^2), margins left out."""
        return self.rows * self.cols * (self.pitch_m ** 2 - np.pi * self.hole_radius_m ** 2)


def rack_fields(data, where, prefix: str = "") -> dict:
    """The rack fields of a mapping: pitch_m, rows, cols and those of hole_radius_m (or hole_side_m, halved),
    tube_radius_range_m [min, max] and max_tilt_deg that are present, each a number within its range of
    calib.limits (a pitch of 20 is named as millimetres), the hole narrower than half the pitch and the tube radius
    range min < max. InputError naming `where` and the field (`prefix` + its key) otherwise."""
    missing = [key for key in ("pitch_m", "rows", "cols") if not isinstance(data, dict) or key not in data]
    if missing:
        raise InputError(f"{prefix.strip() or 'the rack'} needs pitch_m, rows and cols (no {missing[0]})", where)
    fields = {"pitch_m": RACK_PITCH_M.check(data["pitch_m"], f"{prefix}pitch_m", where),
              "rows": RACK_HOLES.check(data["rows"], f"{prefix}rows", where),
              "cols": RACK_HOLES.check(data["cols"], f"{prefix}cols", where)}
    if "hole_radius_m" in data:
        fields["hole_radius_m"] = TUBE_RADIUS_M.check(data["hole_radius_m"], f"{prefix}hole_radius_m", where)
    elif "hole_side_m" in data:
        fields["hole_radius_m"] = TUBE_RADIUS_M.check(data["hole_side_m"], f"{prefix}hole_side_m", where) / 2
    if "tube_radius_range_m" in data:
        radii = data["tube_radius_range_m"]
        if not isinstance(radii, (list, tuple)) or len(radii) != 2:
            raise InputError(f"{prefix}tube_radius_range_m must be [min, max] in metres, got {radii!r}", where)
        fields["tube_radius_range_m"] = tuple(TUBE_RADIUS_M.check(r, f"{prefix}tube_radius_range_m", where)
                                              for r in radii)
    if "max_tilt_deg" in data:
        fields["max_tilt_deg"] = TUBE_TILT_DEG.check(data["max_tilt_deg"], f"{prefix}max_tilt_deg", where)
    if fields.get("hole_radius_m", 0) >= fields["pitch_m"] / 2:
        raise InputError(f"implausible rack: {prefix}hole_radius_m {fields['hole_radius_m']:g} m must be below half "
                         f"the pitch ({fields['pitch_m'] / 2:g} m)", where)
    low, high = fields.get("tube_radius_range_m", (0, 1))
    if low >= high:
        raise InputError(f"implausible rack: {prefix}tube_radius_range_m must be [min, max] with min < max", where)
    return fields


def read_rack_description(path) -> RackDescription:
    """A rack description from a YAML file (see RackDescription.from_mapping); InputError naming the file."""
    return RackDescription.from_mapping(load_mapping(path, "rack description"), str(path))


@dataclass(frozen=True)
class RackPose:
    """A rack found in the camera frame: T_cam_rack (origin at the centre of the top, z out of it, x along a
    row), its description, and how many points of its top were seen."""

    T_cam_rack: np.ndarray
    description: RackDescription
    top_points: int

    @property
    def plane(self) -> SupportPlane:
        """The rack top as a plane (normal toward the camera side)."""
        normal = self.T_cam_rack[:3, 2]
        return SupportPlane(normal, float(-normal @ self.T_cam_rack[:3, 3]))

    def holes_cam(self) -> np.ndarray:
        """The hole centres on the top, camera frame (m): (rows * cols) x 3."""
        grid = self.description.hole_grid()
        return self.T_cam_rack[:3, 3] + grid[:, :1] * self.T_cam_rack[:3, 0] + grid[:, 1:] * self.T_cam_rack[:3, 1]


def plane_basis(normal: np.ndarray) -> np.ndarray:
    """Two unit vectors spanning the plane orthogonal to normal (2 x 3)."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(normal, helper)
    e1 /= np.linalg.norm(e1)
    return np.stack([e1, np.cross(normal, e1)])


def _top_layers(points, support: SupportPlane, expected_points: float, band_m: float) -> list[SupportPlane]:
    """Candidates for the rack top: the support plane itself and the up to LAYER_CANDIDATES densest layers 1-15 cm
    above it that hold MIN_TOP_FRACTION of the points the top should give, each refitted to its points."""
    heights = support.heights(points)
    bins = np.arange(MIN_RACK_HEIGHT_M, MAX_RACK_HEIGHT_M + band_m, band_m)
    counts, edges = np.histogram(heights, bins)
    levels = [0.0]
    for index in np.argsort(counts)[::-1][:3 * LAYER_CANDIDATES]:
        centre = 0.5 * (edges[index] + edges[index + 1])
        if counts[index] < MIN_TOP_FRACTION * expected_points or len(levels) > LAYER_CANDIDATES:
            break
        if all(abs(centre - level) > 2 * band_m for level in levels):
            levels.append(float(np.median(heights[np.abs(heights - centre) <= band_m])))
    planes = []
    for level in levels:
        plane = fit_plane(points[np.abs(heights - level) <= band_m], support.normal)
        planes.append(fit_plane(points[np.abs(plane.heights(points)) <= band_m], support.normal))
    return planes


def _occupancy(xy: np.ndarray, origin: np.ndarray, shape) -> np.ndarray:
    """A RASTER_M occupancy image (of `shape`) of 2-D points (m); `origin` is the plane point of pixel (0, 0)."""
    cells = np.floor((xy - origin) / RASTER_M).astype(int)
    inside = np.all((cells >= 0) & (cells < np.array(shape)[::-1]), axis=1)
    image = np.zeros(shape, np.uint8)
    image[cells[inside, 1], cells[inside, 0]] = 1
    return cv2.dilate(image, np.ones((3, 3), np.uint8))


def _largest_patch(image: np.ndarray) -> np.ndarray:
    """The largest 8-connected patch of a binary image, as a binary image."""
    count, labels, stats, _ = cv2.connectedComponentsWithStats(image, connectivity=8)
    if count < 2:
        return image
    return (labels == 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))).astype(np.uint8)


def _outline_px(patch: np.ndarray) -> np.ndarray:
    """The (u, v) pixels on the outer boundary of a binary patch, in row-major order: the pixels whose hull is the
    hull of the whole patch, in the order np.nonzero gives them (so a hull of them is the very same)."""
    boundary = np.concatenate(cv2.findContours(patch, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)[0]).reshape(-1, 2)
    return np.unique(boundary[:, ::-1], axis=0)[:, ::-1]


def _grid_templates(description: RackDescription, angle: float):
    """Hole and solid-top templates (float32, RASTER_M cells, each summing to 1) of the grid turned by angle (rad),
    and the template pixel of the grid centre."""
    R = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    half = np.array([description.cols, description.rows]) * description.pitch_m / 2
    corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * half @ R.T
    size = np.ceil(2 * np.abs(corners).max(axis=0) / RASTER_M).astype(int) + 3
    centre = size // 2
    to_px = lambda xy: np.round(centre + xy / RASTER_M).astype(np.int32)  # noqa: E731
    solid = np.zeros((size[1], size[0]), np.uint8)
    cv2.fillPoly(solid, [to_px(corners)], 1)
    hole = np.zeros_like(solid)
    for h in description.hole_grid() @ R.T:
        cv2.circle(solid, tuple(int(v) for v in to_px(h)), int(round((description.hole_radius_m + 0.001) / RASTER_M)),
                   0, -1)
        cv2.circle(hole, tuple(int(v) for v in to_px(h)), int(round((description.hole_radius_m - 0.001) / RASTER_M)),
                   1, -1)
    hole, solid = hole.astype(np.float32), solid.astype(np.float32)
    return hole / max(hole.sum(), 1.0), solid / max(solid.sum(), 1.0), centre


def _place_grid(patch: np.ndarray, centre_px: np.ndarray, angle: float, description: RackDescription):
    """Best grid centre (pixel of the patch image) near centre_px for the grid turned by angle, and its score: the
    solid top seen between the holes less the top seen in them."""
    hole, solid, t_centre = _grid_templates(description, angle)
    reach = int(np.ceil(description.pitch_m / RASTER_M))
    height, width = hole.shape
    pad = max(height, width) + reach
    top_left = np.round(centre_px).astype(int) + pad - t_centre - reach
    padded = cv2.copyMakeBorder(patch.astype(np.float32), pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=0)
    window = padded[top_left[1]:top_left[1] + height + 2 * reach, top_left[0]:top_left[0] + width + 2 * reach]
    score = cv2.matchTemplate(window, solid, cv2.TM_CCORR) - cv2.matchTemplate(window, hole, cv2.TM_CCORR)
    best = np.unravel_index(int(np.argmax(score)), score.shape)
    offset = np.array([best[1], best[0]]) - reach
    return np.round(centre_px) + offset, float(score[best])


def locate_rack(points: np.ndarray, description: RackDescription, support: SupportPlane, expected_density: float,
                band_m: float = 0.002) -> RackPose:
    """The rack in N x 3 camera-frame points (m) of completed depth, given the support plane and the points per
    m^2 a surface at the rack's distance gives (see the module docstring): of the candidate layers, the one the
    hole grid fits best."""
    best = None
    for plane in _top_layers(points, support, expected_density * description.solid_area_m2(), band_m):
        pose, score = _grid_on(points, plane, description, band_m)
        if best is None or score > best[1]:
            best = (pose, score)
    return best[0]


def _grid_on(points: np.ndarray, plane: SupportPlane, description: RackDescription, band_m: float):
    """The rack pose with its grid placed on the largest patch of the layer `plane`, and the grid's score."""
    basis = plane_basis(plane.normal)
    on_top = points[np.abs(plane.heights(points)) <= band_m] @ basis.T
    origin = on_top.min(axis=0) - 0.05
    shape = tuple(np.ceil((on_top.max(axis=0) - origin + 0.05) / RASTER_M).astype(int)[::-1])
    patch = _largest_patch(_occupancy(on_top, origin, shape))
    (cu, cv), _, angle_deg = cv2.minAreaRect(_outline_px(patch).astype(np.float32))
    best = None
    for angle in (np.radians(angle_deg), np.radians(angle_deg) + np.pi / 2):
        centre_px, score = _place_grid(patch, np.array([cu, cv]), angle, description)
        if best is None or score > best[2]:
            best = (centre_px, angle, score)
    centre_px, angle, score = best
    centre_xy = origin + (centre_px + 0.5) * RASTER_M
    x_axis = np.cos(angle) * basis[0] + np.sin(angle) * basis[1]
    T = np.eye(4)
    T[:3, 0], T[:3, 2] = x_axis, plane.normal
    T[:3, 1] = np.cross(plane.normal, x_axis)
    T[:3, 3] = centre_xy @ basis - plane.offset * plane.normal
    return RackPose(T, description, int(patch.sum())), score
