"""Every hole of a rack from several calibrated views: is there a tube, and if so its fused top (grasp.tubes.multiview)
with its covariance. One view is the K = 1 case of the same code.

The input per view is a ViewCues: the View (intrinsics, T_base_ee at the capture time, T_ee_cam, their sigmas) and
what its cues show: the transparency mask, the occlusion-boundary probability and the depth (completed or raw, m;
0 = none). The rack is a grasp.pick.layout.RackLayout (its pose through the layout, its grid, its holes).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from grasp.depth.pipeline import CompletionOptions
from grasp.tubes.multiview import Hole, TubeEstimate, View, fuse_tube
from grasp.tubes.sigma_scale import load_sigma_scales, scale_for, scaled
from grasp.tubes.sightings import sightings_in_hole

MIN_DEPTH_M = CompletionOptions.min_depth_m
START_LENGTH_M = 0.1  # the tube length a fit starts from before its sightings say more
REFITS = 1  # after the first fit along the hole's upright axis, the sightings are read again along the fitted one
SIGMA_SCALES = load_sigma_scales()


@dataclass(frozen=True)
class ViewCues:
    """One view and its cues: mask (H x W, [0, 1]), boundary probability (H x W, [0, 1]) and depth (H x W, m, 0 =
    none; the completion's or the sensor's)."""

    view: View
    mask: np.ndarray
    boundary: np.ndarray
    depth_m: np.ndarray | None = None
    source: str = ""

    @classmethod
    def of(cls, view: View, cues, depth_m) -> "ViewCues":
        """The fusion's input from a view, its cues (grasp.depth.cues.Cues) and its completed depth (m)."""
        return cls(view, np.asarray(cues.mask, dtype=np.float32),
                   np.asarray(cues.boundary_probability, dtype=np.float32), np.asarray(depth_m, dtype=np.float32),
                   cues.provider)


@dataclass(frozen=True)
class HoleResult:
    """One hole (row, col) of the rack: the fused tube when any view saw something there (else None), and the
    sightings it was fused from."""

    row: int
    col: int
    hole: Hole
    estimate: TubeEstimate | None
    sightings: list = field(default_factory=list)

    @property
    def present(self) -> bool:
        """Whether a tube stands in the hole."""
        return self.estimate is not None and self.estimate.present

    def as_dict(self) -> dict:
        """JSON-ready: hole, presence and, for a tube, its top (m), sigmas (m), tilt (rad), radius (m), weights."""
        out = {"row": self.row, "col": self.col, "present": self.present}
        if self.present:
            e = self.estimate
            out.update({"top_base_m": [round(float(v), 6) for v in e.top_m],
                        "sigma_horizontal_m": round(e.sigma_horizontal_m, 7),
                        "sigma_vertical_m": round(e.sigma_vertical_m, 7), "tilt_rad": round(e.tilt_rad, 5),
                        "radius_m": round(e.radius_m, 6), "height_m": round(e.height_m, 6),
                        "view_weights": {k: round(v, 3) for k, v in e.view_weights.items()}})
        return out


def rack_hole(rack, row: int, col: int, description=None) -> Hole:
    """Hole (row, col) of a RackLayout in the base frame (description: the rack's, when already at hand)."""
    description = description or rack.description()
    floor = rack.slot_top(row, col) - rack.T_base_rack[:3, 2] * rack.depth_m
    return Hole(floor, description.hole_radius_m, tuple(description.tube_radius_m),
                np.radians(description.max_tilt_deg))


def rack_holes(rack) -> list[tuple[int, int, Hole]]:
    """The holes of a RackLayout in the base frame: (row, col, Hole) row by row."""
    description = rack.description()
    return [(row, col, rack_hole(rack, row, col, description)) for row in range(rack.rows)
            for col in range(rack.cols)]


def locate_tubes(cues: list[ViewCues], rack, min_views: int | None = None, sigma_scales=None) -> list[HoleResult]:
    """Every hole of `rack` (a RackLayout) from the views' cues: one fused estimate per hole that any view shows
    occupied. min_views: how many agreeing views make a tube present (default: 2, or 1 with a single view).
    sigma_scales: {cue source: [k by number of views]} scaling each source's covariance (default: the shipped
    fit, grasp.tubes.sigma_scale; {} for the fusion's own)."""
    return [locate_hole(cues, rack, row, col, min_views, sigma_scales) for row, col, _ in rack_holes(rack)]


def locate_hole(cues: list[ViewCues], rack, row: int, col: int, min_views: int | None = None,
                sigma_scales=None) -> HoleResult:
    """The tube in hole (row, col) of `rack` from the views' cues (see locate_tubes). The sightings are read up
    the hole's upright axis, fused, then read again along the fitted axis and fused from there; a view that sees
    the hole's foot free of glass on the first reading makes the hole empty. The covariance is scaled by the
    largest sigma scale among the views' cue sources."""
    if not cues:
        raise ValueError("locating a tube needs at least one view")
    views = [c.view for c in cues]
    masks = {c.view.name: c.mask for c in cues}
    boundaries = {c.view.name: c.boundary for c in cues if c.boundary is not None}
    depths = {c.view.name: c.depth_m for c in cues if c.depth_m is not None}
    needed = min_views if min_views is not None else min(2, len(cues))
    hole = rack_hole(rack, row, col)
    estimate, empty = None, set()
    for fit in range(1 + REFITS):
        axis_estimate = None if estimate is None else _axis_line(estimate, hole)
        sightings = sightings_in_hole(views, masks, boundaries, hole, rack.top_z, depths, axis_estimate)
        if estimate is None:  # emptiness is the hole's, seen up its own upright axis, not up a fit's
            empty = {s.view for s in sightings if s.sees_empty}
        sightings = [replace(s, sees_empty=s.view in empty) for s in sightings]
        start = None if estimate is None else estimate.theta
        fused = fuse_tube(views, sightings, hole, START_LENGTH_M, start=start, min_views=needed,
                          with_covariance=fit == REFITS)  # the earlier fits only start the next one
        if fused is None:
            break
        estimate = fused
    if estimate is not None:
        scales = SIGMA_SCALES if sigma_scales is None else sigma_scales
        estimate = scaled(estimate, max(scale_for(scales, c.source, len(cues)) for c in cues))
    return HoleResult(row, col, hole, estimate, sightings)


def _axis_line(estimate: TubeEstimate, hole: Hole) -> tuple:
    """(foot on the hole's floor, unit axis, radius) of a fitted tube (base, m)."""
    foot = estimate.top_m - estimate.axis * (estimate.top_m[2] - hole.floor_centre_m[2]) / estimate.axis[2]
    return foot, estimate.axis, estimate.radius_m


def completed_with_cues(method, frame) -> tuple[np.ndarray, object]:
    """The completed depth of a frame (a grasp.depth.frames.RgbdFrame) by a completion `method` (a
    grasp.depth.evaluate.Method; m, 0 below the trusted range: the solver's unanchored regions run towards zero)
    and the method's cues (grasp.depth.cues.Cues; None for a method without)."""
    cache: dict = {}
    depth = np.array(method.run(frame, cache), dtype=np.float32)
    depth[~(depth >= MIN_DEPTH_M)] = 0.0
    return depth, cache.get(method.cues.name) if method.cues is not None else None


def view_cues(method, view: View, frame) -> ViewCues:
    """One view's cues from its capture (a grasp.depth.frames.RgbdFrame): the completion `method` (with a cue
    provider) run on the frame gives the transparency mask, the occlusion-boundary probability and the completed
    depth (m)."""
    if method.cues is None:
        raise ValueError(f"method {method.name} has no cues: tubes are located from a mask and boundaries")
    depth, cues = completed_with_cues(method, frame)
    return ViewCues.of(view, cues, depth)
