"""A glass tube's top from several calibrated views: one robust least-squares problem per hole of the rack.

A view is a capture with its camera pose through the calibrated chain, T_base_cam = T_base_ee @ T_ee_cam, and the
uncertainty of both factors: the hand-eye's 1-sigma (shared by every view through the same T_ee_cam) and the
robot's repeatability (each view its own). What a view shows of a tube in one hole is a TubeSighting: points on
the silhouette's two side edges (each labelled left or right of the axis as the image shows it), points on the
rim's ellipse, and top-centre points from depth where depth is trustworthy, each with its 1-sigma.

The tube is a cylinder: top centre (base frame, m), axis tilt (tan of the lean along base x and y), radius (m),
its foot on the hole's floor and inside the hole. Residuals, each divided by its 1-sigma:
- a side-edge point's signed distance (px) to the projection of that side's limb (the generator of the cylinder
  that the camera sees as its outline);
- a rim point's distance (m) from the top centre, in the top plane where its ray meets it, minus the radius,
  turned into pixels at the point's depth;
- a depth point's 3-D offset from the top centre;
- the foot's distance outside the hole (a hinge, 0 inside).
A Cauchy loss bounds every residual's pull: a view in which a neighbour hides the tube, or whose edges are weak,
gets a small weight by its own residuals, and its weight is reported, never silently dropped.

The covariance of (top centre, tilt, radius) is the fit's (from its Jacobian) plus the pose uncertainty carried
through the fit, both scaled by the a-posteriori variance factor when the views disagree more than their sigmas
say: so a weak calibration (a large 1-sigma) or a stale one (views that disagree) shows as a larger sigma.
`predicted_covariance` gives what a further view would leave, for choosing the next one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from calib.transforms import from_ur_pose, invert
from grasp.depth.camera import Intrinsics

CAUCHY_SCALE = 2.5  # residuals are in sigmas: beyond about 2.5 sigmas a residual's pull is cut down
POSE_STEP = (1e-6, 1e-6)  # finite-difference steps of a pose perturbation: translation (m), rotation (rad)
UR_REPEATABILITY_M, UR_REPEATABILITY_RAD = 1e-4, 1e-4  # a UR5's pose repeatability (+-0.1 mm) as a 1-sigma
FIT_TOLERANCE = 1e-6  # relative change of the cost and the parameters that ends a fit (scaled: 10 nm in the top)
PARAMETERS = ("top_x_m", "top_y_m", "top_z_m", "tilt_x", "tilt_y", "radius_m")


@dataclass(frozen=True)
class View:
    """One capture: a name, the intrinsics of its undistorted image, the flange pose at the capture time
    (T_base_ee, from the joint state) and the hand-eye T_ee_cam, with their 1-sigmas: the hand-eye's translation
    (m) and rotation (rad), shared by every view through the same T_ee_cam, and the robot's repeatability (m, rad),
    each view its own. `frame` is the capture itself (an RgbdFrame) when there is one."""

    name: str
    intrinsics: Intrinsics
    T_base_ee: np.ndarray
    T_ee_cam: np.ndarray
    handeye_sigma_m: float = 0.0
    handeye_sigma_rad: float = 0.0
    robot_sigma_m: float = 0.0
    robot_sigma_rad: float = 0.0
    frame: object = None

    def __post_init__(self):
        object.__setattr__(self, "_T_base_cam", np.asarray(self.T_base_ee) @ np.asarray(self.T_ee_cam))

    @classmethod
    def calibrated(cls, name: str, intrinsics: Intrinsics, T_base_ee, T_ee_cam, sigma_translation_m,
                   sigma_rotation_rad, frame=None) -> "View":
        """A capture through a hand-eye calibration: its flange pose at the capture time, T_ee_cam with its
        1-sigmas (per axis or scalar; the largest is taken, m and rad) and a UR5's repeatability as the robot's."""
        return cls(name, intrinsics, np.asarray(T_base_ee, dtype=float), np.asarray(T_ee_cam, dtype=float),
                   float(np.max(sigma_translation_m)), float(np.max(sigma_rotation_rad)), UR_REPEATABILITY_M,
                   UR_REPEATABILITY_RAD, frame)

    @property
    def T_base_cam(self) -> np.ndarray:
        """The camera's pose in the base frame (4x4)."""
        return self._T_base_cam


@dataclass(frozen=True)
class TubeSighting:
    """What one view shows of the tube in one hole: side-edge points (n, 2 px) with their sides (n,: +1 right,
    -1 left of the axis, looking along the image's +u), rim points (m, 2 px), top-centre points from depth (k, 3;
    base frame, m), the top's height where the view's silhouette ends (base z, m; None: not seen), the 1-sigma
    of each kind (px, px, m, m), and whether the view sees the hole empty (its foot free of glass)."""

    view: str
    edge_px: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    edge_side: np.ndarray = field(default_factory=lambda: np.zeros(0))
    rim_px: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    top_points_base_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    edge_sigma_px: float = 1.0
    rim_sigma_px: float = 1.0
    depth_sigma_m: float = 0.003
    top_height_m: float | None = None
    top_height_sigma_m: float = 0.001
    sees_empty: bool = False

    @property
    def residual_count(self) -> int:
        """How many residuals it adds to the fit."""
        return len(self.edge_px) + len(self.rim_px) + 3 * len(self.top_points_base_m) + \
            (self.top_height_m is not None)

    @property
    def count(self) -> int:
        """How many measurements it holds."""
        return len(self.edge_px) + len(self.rim_px) + len(self.top_points_base_m) + (self.top_height_m is not None)


@dataclass(frozen=True)
class Hole:
    """A hole of the rack in the base frame: its centre on the floor (m, 3), its half side (m; square), and the
    ranges of the tubes it can hold: radius (m) and largest tilt (rad)."""

    floor_centre_m: np.ndarray
    half_side_m: float
    radius_range_m: tuple[float, float] = (0.005, 0.0095)
    max_tilt_rad: float = np.radians(8.0)


@dataclass(frozen=True)
class TubeEstimate:
    """A fused tube: its top centre (base, m), unit axis (base, pointing up), radius (m), height of the top above
    the hole's floor (m), the covariance (6 x 6) of PARAMETERS, the 1-sigma of the top horizontally (largest
    axis of its ellipse) and vertically (m), each view's mean robust weight (1: fully used), the a-posteriori
    variance factor, and whether enough views agree on it for it to count as a tube."""

    top_m: np.ndarray
    axis: np.ndarray
    radius_m: float
    height_m: float
    covariance: np.ndarray
    sigma_horizontal_m: float
    sigma_vertical_m: float
    view_weights: dict
    variance_factor: float
    present: bool

    @property
    def theta(self) -> np.ndarray:
        """The fit's parameters (PARAMETERS) of the estimate."""
        return np.array([*self.top_m, self.axis[0] / self.axis[2], self.axis[1] / self.axis[2], self.radius_m])

    @property
    def tilt_rad(self) -> float:
        """The axis's angle from vertical (rad)."""
        return float(np.arccos(np.clip(self.axis[2], -1.0, 1.0)))


def _axis(tilt) -> np.ndarray:
    direction = np.array([tilt[0], tilt[1], 1.0])
    return direction / np.linalg.norm(direction)


def project_points(intrinsics: Intrinsics, T_cam_base, points_base) -> np.ndarray:
    """Pixels (n, 2) of base-frame points (n, 3) in an undistorted pinhole camera."""
    p = np.asarray(points_base) @ T_cam_base[:3, :3].T + T_cam_base[:3, 3]
    return np.column_stack([intrinsics.fx * p[:, 0] / p[:, 2] + intrinsics.cx,
                            intrinsics.fy * p[:, 1] / p[:, 2] + intrinsics.cy])


def limb_lines(intrinsics: Intrinsics, T_base_cam, top, axis, radius_m: float, length_m: float) -> dict:
    """The image lines of the cylinder's two outline generators as (unit normal n pointing away from the axis,
    offset c; n . x = c on the line, px), keyed +1 and -1 for the side of larger and smaller u across the
    projected axis; length_m is how far down from the top they are projected. (Scalar arithmetic: the fit calls
    it thousands of times on 3-vectors.)"""
    T = np.asarray(T_base_cam)
    R, centre = T[:3, :3].tolist(), T[:3, 3].tolist()
    tx, ty, tz = (float(v) for v in top)
    ax, ay, az = (float(v) for v in axis)
    wx, wy, wz = centre[0] - tx, centre[1] - ty, centre[2] - tz
    along = wx * ax + wy * ay + wz * az
    ex, ey, ez = wx - along * ax, wy - along * ay, wz - along * az
    distance = math.sqrt(ex * ex + ey * ey + ez * ez)
    ex, ey, ez = ex / distance, ey / distance, ez / distance
    fx_, fy_, fz_ = ay * ez - az * ey, az * ex - ax * ez, ax * ey - ay * ex
    ratio = min(radius_m / distance, 1.0)
    side = math.sqrt(1.0 - ratio * ratio)
    K = intrinsics

    def pixel(x, y, z):
        dx, dy, dz = x - centre[0], y - centre[1], z - centre[2]
        cx = dx * R[0][0] + dy * R[1][0] + dz * R[2][0]
        cy = dx * R[0][1] + dy * R[1][1] + dz * R[2][1]
        cz = dx * R[0][2] + dy * R[1][2] + dz * R[2][2]
        return K.fx * cx / cz + K.cx, K.fy * cy / cz + K.cy

    down = (length_m * ax, length_m * ay, length_m * az)
    a0 = pixel(tx, ty, tz)
    a1 = pixel(tx - down[0], ty - down[1], tz - down[2])
    nx, ny = a0[1] - a1[1], a1[0] - a0[0]
    norm = math.hypot(nx, ny)
    nx, ny = nx / norm, ny / norm
    if nx < 0:
        nx, ny = -nx, -ny  # +1 side: larger u across the axis
    found = []
    for sign in (1.0, -1.0):
        ox = radius_m * (ratio * ex + sign * side * fx_)
        oy = radius_m * (ratio * ey + sign * side * fy_)
        oz = radius_m * (ratio * ez + sign * side * fz_)
        p0 = pixel(tx + ox, ty + oy, tz + oz)
        p1 = pixel(tx + ox - down[0], ty + oy - down[1], tz + oz - down[2])
        dx, dy = p1[0] - p0[0], p1[1] - p0[1]
        length = max(math.hypot(dx, dy), 1e-12)
        n = (-dy / length, dx / length)
        c = n[0] * p0[0] + n[1] * p0[1]
        if n[0] * a0[0] + n[1] * a0[1] - c > 0:  # the outward normal: the axis on the line's negative side
            n, c = (-n[0], -n[1]), -c
        found.append(((p0[0] - a0[0]) * nx + (p0[1] - a0[1]) * ny, np.array(n), c))
    low, high = sorted(found, key=lambda line: line[0])
    return {1: high[1:], -1: low[1:]}


def _rim_residuals(view: View, sighting: TubeSighting, top, axis, radius_m: float) -> np.ndarray:
    """Rim points: where each pixel's ray meets the top plane, its distance from the top centre minus the radius,
    in pixels at that depth."""
    if not len(sighting.rim_px):
        return np.zeros(0)
    K = view.intrinsics
    T = view.T_base_cam
    rays_cam = np.column_stack([(sighting.rim_px[:, 0] - K.cx) / K.fx, (sighting.rim_px[:, 1] - K.cy) / K.fy,
                                np.ones(len(sighting.rim_px))])
    rays = rays_cam @ T[:3, :3].T
    origin = T[:3, 3]
    along = ((top - origin) @ axis) / (rays @ axis)
    hits = origin + along[:, None] * rays
    off_plane = hits - top
    radial = np.linalg.norm(off_plane - np.outer(off_plane @ axis, axis), axis=1)
    depth = along * rays_cam[:, 2]
    return (radial - radius_m) * K.fx / depth / sighting.rim_sigma_px


def _residuals(theta, views: dict, sightings: list, hole: Hole, length_m: float) -> np.ndarray:
    top, axis, radius = theta[:3], _axis(theta[3:5]), theta[5]
    parts = []
    for sighting in sightings:
        view = views[sighting.view]
        if len(sighting.edge_px):
            lines = limb_lines(view.intrinsics, view.T_base_cam, top, axis, radius, length_m)
            right = sighting.edge_side > 0
            distance = np.where(right, sighting.edge_px @ lines[1][0] - lines[1][1],
                                sighting.edge_px @ lines[-1][0] - lines[-1][1])
            parts.append(distance / sighting.edge_sigma_px)
        parts.append(_rim_residuals(view, sighting, top, axis, radius))
        if len(sighting.top_points_base_m):
            parts.append(((sighting.top_points_base_m - top) / sighting.depth_sigma_m).ravel())
        if sighting.top_height_m is not None:
            parts.append(np.array([(top[2] - sighting.top_height_m) / sighting.top_height_sigma_m]))
    foot = top - axis * (top[2] - hole.floor_centre_m[2]) / axis[2]
    outside = np.abs(foot[:2] - hole.floor_centre_m[:2]) - (hole.half_side_m - radius)
    parts.append(np.maximum(outside, 0.0) / 1e-4)
    return np.concatenate(parts)


def _perturbed(view: View, handeye_delta=None, robot_delta=None) -> View:
    """The view with its hand-eye and/or flange pose moved by [dx, dy, dz, rx, ry, rz] (m, rad)."""
    T_ee_cam = view.T_ee_cam if handeye_delta is None else view.T_ee_cam @ from_ur_pose(handeye_delta)
    T_base_ee = view.T_base_ee if robot_delta is None else view.T_base_ee @ from_ur_pose(robot_delta)
    return View(view.name, view.intrinsics, T_base_ee, T_ee_cam, view.handeye_sigma_m, view.handeye_sigma_rad,
                view.robot_sigma_m, view.robot_sigma_rad, view.frame)


def _prior_information(hole: Hole) -> np.ndarray:
    """A weak prior (information matrix, 6 x 6) on the parameters from what the hole allows: the top within the
    hole's half side across, within the tallest tube up, the tilt within its largest, the radius within its
    range. It keeps a direction the views do not observe at the prior's sigma rather than at zero."""
    sigmas = [hole.half_side_m, hole.half_side_m, 0.1, np.tan(hole.max_tilt_rad), np.tan(hole.max_tilt_rad),
              (hole.radius_range_m[1] - hole.radius_range_m[0]) / 2]
    return np.diag(1.0 / np.square(sigmas))


def _robust_scale(residuals) -> np.ndarray:
    """The rows' scale of the covariance: the square roots of scipy's robust Gauss-Newton factor sqrt(rho' +
    2 rho'' z) (0 beyond one CAUCHY_SCALE) and of the Cauchy weight 1 / (1 + z), z = (r / CAUCHY_SCALE)^2.
    Weighing twice is conservative: residuals that the loss has cut down inform the covariance little, so that
    views which disagree (a stale mount) leave a larger sigma."""
    z = (np.asarray(residuals) / CAUCHY_SCALE) ** 2
    return np.sqrt(np.maximum((1.0 - z) / (1.0 + z) ** 2, 0.0) / (1.0 + z))


def _jacobian(theta, views: dict, sightings: list, hole: Hole, length_m: float, base) -> np.ndarray:
    """The residuals' Jacobian (forward differences) at theta."""
    steps = np.array([1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-7])
    return np.column_stack([(_residuals(theta + np.eye(6)[k] * steps[k], views, sightings, hole, length_m) - base)
                            / steps[k] for k in range(6)])


def _fit_covariance(J_weighted, hole: Hole) -> np.ndarray:
    """The parameters' covariance from the weighted Jacobian and the hole's prior."""
    return np.linalg.inv(J_weighted.T @ J_weighted + _prior_information(hole))


def _pose_covariance(theta, views: dict, sightings: list, hole: Hole, length_m: float, J_weighted) -> np.ndarray:
    """The parameters' covariance from the views' pose uncertainty, through the fit's weighted normal equations
    (J_weighted: the Jacobian with its rows scaled by _robust_scale): the hand-eye error is one perturbation
    shared by every view, the robot's one per view."""
    used = {s.view for s in sightings}
    H_inv = _fit_covariance(J_weighted, hole)
    covariance = np.zeros((6, 6))
    base = _residuals(theta, views, sightings, hole, length_m)

    def sensitivity(changed: dict, step: float) -> np.ndarray:
        r = _residuals(theta, {**views, **changed}, sightings, hole, length_m)
        return -H_inv @ (J_weighted.T @ ((r - base) / step))

    sample = views[next(iter(used))]
    handeye_sigmas = [sample.handeye_sigma_m] * 3 + [sample.handeye_sigma_rad] * 3
    for k, sigma in enumerate(handeye_sigmas):
        if sigma > 0:
            delta = np.zeros(6)
            delta[k] = POSE_STEP[k // 3]
            d = sensitivity({name: _perturbed(views[name], handeye_delta=delta) for name in used}, delta[k])
            covariance += sigma ** 2 * np.outer(d, d)
    for name in used:
        view = views[name]
        for k, sigma in enumerate([view.robot_sigma_m] * 3 + [view.robot_sigma_rad] * 3):
            if sigma > 0:
                delta = np.zeros(6)
                delta[k] = POSE_STEP[k // 3]
                d = sensitivity({name: _perturbed(view, robot_delta=delta)}, delta[k])
                covariance += sigma ** 2 * np.outer(d, d)
    return covariance


def _initial(sightings: list, views: dict, hole: Hole, length_m: float) -> np.ndarray:
    """A start: upright over the hole's centre, the mean radius, the top at the depth points' mean height when
    there are any, else length_m above the floor."""
    top = hole.floor_centre_m + [0.0, 0.0, length_m]
    depth = [s.top_points_base_m for s in sightings if len(s.top_points_base_m)]
    if depth:
        top = np.concatenate(depth).mean(axis=0)
    return np.array([*top, 0.0, 0.0, float(np.mean(hole.radius_range_m))])


def fuse_tube(views, sightings, hole: Hole, length_m: float, start=None, min_views: int = 2,
              min_weight: float = 0.5, max_empty_views: int = 0, with_covariance: bool = True) -> TubeEstimate | None:
    """The tube in one hole from its sightings in several views (views: View list; length_m: the tube length the
    start assumes, m). None when nothing was seen. `present` needs min_views views whose mean robust weight is at
    least min_weight, and at most max_empty_views views that see the hole's foot free of glass: an outline that
    only one view shows, that the views place inconsistently, or that a view sees through, is no tube. Without
    with_covariance (a fit only to start another from) the covariance is the hole's prior alone."""
    views = {view.name: view for view in views}
    seen_empty = sum(s.sees_empty for s in sightings)
    sightings = [s for s in sightings if s.count > 0]
    if not sightings:
        return None
    theta0 = _initial(sightings, views, hole, length_m) if start is None else np.asarray(start, dtype=float)
    max_tan = np.tan(hole.max_tilt_rad)
    lower = [-np.inf, -np.inf, -np.inf, -max_tan, -max_tan, hole.radius_range_m[0]]
    upper = [np.inf, np.inf, np.inf, max_tan, max_tan, hole.radius_range_m[1]]
    theta0 = np.clip(theta0, np.array(lower) + 1e-9, np.array(upper) - 1e-9)
    fit = least_squares(_residuals, theta0, args=(views, sightings, hole, length_m), bounds=(lower, upper),
                        loss="cauchy", f_scale=CAUCHY_SCALE, x_scale=[0.01, 0.01, 0.01, 0.05, 0.05, 0.001],
                        ftol=FIT_TOLERANCE, xtol=FIT_TOLERANCE)
    theta = fit.x
    residuals = _residuals(theta, views, sightings, hole, length_m)
    weights = 1.0 / (1.0 + (residuals / CAUCHY_SCALE) ** 2)
    dof = max(len(residuals) - len(theta), 1)
    variance_factor = float(np.sum(weights * residuals ** 2) / dof)
    if with_covariance:
        scale = _robust_scale(residuals)
        J = _jacobian(theta, views, sightings, hole, length_m, residuals) * scale[:, None]
        # Views that disagree more than their sigmas say (a stale hand-eye, a loose mount) scale every part.
        covariance = (_fit_covariance(J, hole) + _pose_covariance(theta, views, sightings, hole, length_m, J)) \
            * max(variance_factor, 1.0)
    else:
        covariance = np.linalg.inv(_prior_information(hole))
    view_weights, start_index = {}, 0
    for sighting in sightings:
        count = sighting.residual_count
        chunk = weights[start_index:start_index + count]
        view_weights[sighting.view] = float(chunk.mean()) if count else 0.0
        start_index += count
    horizontal = float(np.sqrt(np.linalg.eigvalsh(covariance[:2, :2]).max()))
    axis = _axis(theta[3:5])
    present = sum(w >= min_weight for w in view_weights.values()) >= min_views and seen_empty <= max_empty_views
    return TubeEstimate(theta[:3].copy(), axis, float(theta[5]), float(theta[2] - hole.floor_centre_m[2]),
                        covariance, horizontal, float(np.sqrt(covariance[2, 2])), view_weights, variance_factor,
                        present)


def predicted_covariance(estimate: TubeEstimate, views, sightings, hole: Hole, length_m: float) -> np.ndarray:
    """The covariance the fit would have at the estimate with these views and sightings (sightings predicted
    from the estimate for views not yet captured): the next-best view is the one that shrinks it most."""
    views = {view.name: view for view in views}
    theta = estimate.theta
    base = _residuals(theta, views, sightings, hole, length_m)
    scale = _robust_scale(base)
    J = _jacobian(theta, views, sightings, hole, length_m, base) * scale[:, None]
    return _fit_covariance(J, hole) + _pose_covariance(theta, views, sightings, hole, length_m, J)


def sighting_of(view: View, top, axis, radius_m: float, length_m: float, visible_m: float, samples: int = 12,
                edge_sigma_px: float = 0.5, rim_sigma_px: float = 0.5, rng=None) -> TubeSighting:
    """What a view would show of a tube (top centre, unit axis, radius, length, all m, base frame): points on
    its two outline generators over the top visible_m of it and on its rim, with Gaussian pixel noise of the given
    1-sigmas when rng is given. For predicting views and for tests."""
    lines = limb_lines(view.intrinsics, view.T_base_cam, top, axis, radius_m, length_m)
    T_cam_base = invert(view.T_base_cam)
    along = np.linspace(0.0, visible_m, samples)
    axis_px = project_points(view.intrinsics, T_cam_base, top[None] - along[:, None] * axis[None])
    edge, side = [], []
    for s, (n, c) in lines.items():
        edge.append(axis_px - np.outer(n @ axis_px.T - c, n))  # the axis samples moved onto the limb line
        side.append(np.full(samples, s))
    e1 = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    angles = np.linspace(0, 2 * np.pi, samples, endpoint=False)
    rim = project_points(view.intrinsics, T_cam_base, top + radius_m * (np.outer(np.cos(angles), e1)
                                                                + np.outer(np.sin(angles), e2)))
    edge = np.vstack(edge)
    if rng is not None:
        edge = edge + rng.normal(0.0, edge_sigma_px, edge.shape)
        rim = rim + rng.normal(0.0, rim_sigma_px, rim.shape)
    return TubeSighting(view.name, edge, np.concatenate(side), rim, edge_sigma_px=edge_sigma_px,
                        rim_sigma_px=rim_sigma_px)
