"""More views of the pick's target: after the first look, the arm looks again from the candidate pose that shrinks
the target's top uncertainty most, until the fused top is as sure as a grasp needs or the view budget is spent.

Each capture becomes a ViewCues (grasp.tubes.locate) through the calibrated chain at its capture-time joint state:
T_base_cam = T_base_ee(q) @ T_ee_cam, with the hand-eye's 1-sigma from handeye.yaml and the robot's repeatability.
The target's hole is fused over every view so far (grasp.tubes.locate.locate_hole). A candidate pose's worth is the
covariance the fusion would have with it (grasp.tubes.multiview.predicted_covariance, the tube's outline predicted
from the current estimate; neighbours that could hide it are not predicted). Candidates are look-at poses around the
source rack; one that cannot be reached without collision is skipped with the reason.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from calib.transforms import invert, make_transform
from grasp.pick.layout import RackLayout
from grasp.tubes.locate import HoleResult, ViewCues, locate_hole, rack_holes
from grasp.tubes.multiview import View, predicted_covariance, sighting_of

MAX_VIEWS = 4  # `--views auto` looks at most this often
SIGMA_GOAL_M = (0.0003, 0.0005)  # the target's top 1-sigma that ends the looking: horizontal, vertical
CANDIDATE_DISTANCE_M = 0.36  # camera to the rack's top centre
CANDIDATE_ELEVATIONS_RAD = (np.radians(55.0), np.radians(70.0))
CANDIDATE_AZIMUTHS_RAD = tuple(np.radians(np.arange(0.0, 360.0, 45.0)))
AGREEMENT_SIGMAS = 3.0  # a fused top further than this from the first view's detection does not replace it
PREDICTED_VISIBLE_M = 0.03  # how much of the target's outline a further view is predicted to see


def look_at(eye, target) -> np.ndarray:
    """T_base_cam of a camera at eye (m) looking at target (m), its x axis horizontal (OpenCV axes)."""
    z = np.asarray(target, dtype=float) - np.asarray(eye, dtype=float)
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    return make_transform(np.column_stack([x, np.cross(z, x), z]), np.asarray(eye, dtype=float))


def candidate_poses(rack: RackLayout, T_ee_cam) -> list[tuple[str, np.ndarray]]:
    """(name, T_base_ee) of the candidate views: the camera CANDIDATE_DISTANCE_M from the rack's top centre at
    each elevation and azimuth (from the rack's x axis), looking at it."""
    centre = rack.T_base_rack[:3, 3]
    out = []
    for elevation in CANDIDATE_ELEVATIONS_RAD:
        for azimuth in CANDIDATE_AZIMUTHS_RAD:
            heading = rack.yaw_rad + azimuth
            eye = centre + CANDIDATE_DISTANCE_M * np.array([np.cos(elevation) * np.cos(heading),
                                                            np.cos(elevation) * np.sin(heading), np.sin(elevation)])
            name = f"el{np.degrees(elevation):.0f}-az{np.degrees(azimuth):.0f}"
            out.append((name, look_at(eye, centre) @ invert(T_ee_cam)))
    return out


def nearest_hole(rack: RackLayout, point_base_m) -> tuple[int, int]:
    """The (row, col) of the hole whose opening is nearest (horizontally) to a base-frame point (m)."""
    holes = [(row, col) for row, col, _ in rack_holes(rack)]
    tops = np.array([rack.slot_top(row, col)[:2] for row, col in holes])
    return holes[int(np.argmin(np.linalg.norm(tops - np.asarray(point_base_m)[:2], axis=1)))]


def goal_met(result: HoleResult) -> bool:
    """Whether the fused top is present and as sure as SIGMA_GOAL_M asks."""
    return result.present and result.estimate.sigma_horizontal_m <= SIGMA_GOAL_M[0] \
        and result.estimate.sigma_vertical_m <= SIGMA_GOAL_M[1]


def _worst_sigma(covariance) -> float:
    """The larger of the top's horizontal and vertical 1-sigmas (m), each relative to its goal."""
    horizontal = np.sqrt(np.linalg.eigvalsh(covariance[:2, :2]).max()) / SIGMA_GOAL_M[0]
    return float(max(horizontal, np.sqrt(covariance[2, 2]) / SIGMA_GOAL_M[1]))


def ranked_candidates(result: HoleResult, cues: list[ViewCues], candidates, intrinsics, T_ee_cam,
                      sigma_translation_m, sigma_rotation_rad) -> list[tuple[str, np.ndarray, float]]:
    """The candidate poses (name, T_base_ee) not yet used, best first, with the predicted worst top 1-sigma
    relative to its goal. Without an estimate yet (nothing fused), the candidates farthest in azimuth from the
    views so far come first (their worth is then the negative angle, m-free)."""
    used = {c.view.name for c in cues}
    views = [c.view for c in cues]
    ranked = []
    for name, T_base_ee in candidates:
        if name in used:
            continue
        view = View.calibrated(name, intrinsics, T_base_ee, T_ee_cam, sigma_translation_m, sigma_rotation_rad)
        if result.estimate is None:
            centre_dirs = [c.view.T_base_cam[:3, 2][:2] for c in cues]
            mine = view.T_base_cam[:3, 2][:2]
            spread = min(np.arccos(np.clip(mine @ d / (np.linalg.norm(mine) * np.linalg.norm(d) + 1e-12), -1, 1))
                         for d in centre_dirs)
            ranked.append((name, T_base_ee, -float(spread)))
            continue
        e = result.estimate
        extra = sighting_of(view, e.top_m, e.axis, e.radius_m, e.height_m, PREDICTED_VISIBLE_M)
        covariance = predicted_covariance(e, [*views, view], [*result.sightings, extra], result.hole, e.height_m)
        ranked.append((name, T_base_ee, _worst_sigma(covariance)))
    return sorted(ranked, key=lambda item: item[2])


@dataclass
class LookLog:
    """What the looking did, for the pick's log: each view taken (name, q_rad, the camera's position in the base
    frame), each candidate skipped with its reason, and the target's fused top after each view."""

    views: list = field(default_factory=list)
    skipped: list = field(default_factory=list)
    fused: list = field(default_factory=list)

    def as_dict(self) -> dict:
        """JSON-ready (m, rad)."""
        return {"views": self.views, "skipped": self.skipped, "fused": self.fused}


def fused_entry(result: HoleResult, views: int) -> dict:
    """The log's line of one fusion: the hole, the view count, and the top with its 1-sigmas (m) and horizontal
    covariance (m^2) when present."""
    entry = {"row": result.row, "col": result.col, "views": views, "present": result.present}
    if result.present:
        entry.update({"top_base_m": [round(float(v), 5) for v in result.estimate.top_m],
                      "sigma_horizontal_m": round(result.estimate.sigma_horizontal_m, 6),
                      "sigma_vertical_m": round(result.estimate.sigma_vertical_m, 6),
                      "covariance_xy_m2": [[float(f"{v:.4g}") for v in row]
                                           for row in result.estimate.covariance[:2, :2]]})
    return entry


def confirms(result: HoleResult, detected) -> bool:
    """Whether the fused top is present and agrees with the first view's detection (a DetectedTube) within
    AGREEMENT_SIGMAS of their combined 1-sigmas, per base axis: then it replaces the detection."""
    if not result.present:
        return False
    sigma = np.sqrt(np.diag(result.estimate.covariance)[:3] + np.square(detected.sigma_base_m))
    return bool(np.all(np.abs(result.estimate.top_m - detected.top_base_m) <= AGREEMENT_SIGMAS * sigma))


def fuse_target(cues: list[ViewCues], rack: RackLayout, row: int, col: int) -> HoleResult:
    """The target's hole fused over the views so far (one view alone counts)."""
    return locate_hole(cues, rack, row, col, min_views=min(2, len(cues)))
