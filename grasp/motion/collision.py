"""Per-configuration and along-path collision checking with coal (through pinocchio's geometry model).

The arm's DH chain is built as a pinocchio model of six z-revolute joints; every robot part (arm capsules, gripper,
a held tube) is a coal shape on its DH frame, every scene shape is fixed in the base frame. Checked pairs: each
robot part against each scene shape, and robot parts two or more links apart (minus pairs that touch by design).

A configuration is free when every checked pair is at least `clearance_m` apart (coal's security margin). A path
is checked by conservative advancement: with per-pair distance d and a bound on how fast the pair can approach
(each joint's rate times the largest lever arm from its axis to the moving part), the path is safe for the next
(d - clearance) / rate of its parameter, so it is proven free everywhere, not only at samples. Each checked point
must keep `advance_slack_m` above the clearance so that the advancement makes progress. Pairs are grouped by their
moving part (one coal query per group returns the group's nearest pair), each group bounded by that part's own
lever arms; along a path a group is queried again only when its bound has used up half its slack, so the parts far
from everything (most of the arm, most of the time) are queried rarely.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import pinocchio as pin

from grasp.kinematics.dh import DHParameters
from grasp.motion.robot_geometry import ALWAYS_TOUCHING, RobotPart
from grasp.motion.shapes import Shape

ADVANCE_SLACK_M = 0.0005
SAMPLE_SPACING_M = 0.02


@dataclass(frozen=True)
class PathCheck:
    """Outcome of a path check: free or not, the smallest pair distance seen (m) and the path parameter where it was
    seen, where the check failed (None when free) and how many configurations were evaluated."""

    free: bool
    min_distance_m: float
    min_at: float
    failed_at: float | None
    evaluations: int


class LinearPath:
    """The straight joint-space segment q(u) = a + u (b - a), u in [0, 1] (radians)."""

    def __init__(self, q_a, q_b):
        self.q_a = np.asarray(q_a, dtype=np.float64)
        self.delta = np.asarray(q_b, dtype=np.float64) - self.q_a
        self.start, self.end = 0.0, 1.0
        self._speed = np.abs(self.delta)

    def position(self, u) -> np.ndarray:
        """q at parameter u (rad)."""
        return self.q_a + u * self.delta

    def speed_bound(self, u):
        """(|dq/du| bound per joint, parameter up to which it holds)."""
        return self._speed, self.end


class CollisionChecker:
    """Collision and clearance queries for one arrangement of robot parts and scene shapes."""

    def __init__(self, dh: DHParameters, robot_parts: list[RobotPart], environment: list[Shape], clearance_m: float,
                 ignored_pairs=frozenset(), advance_slack_m: float = ADVANCE_SLACK_M):
        self.clearance_m = float(clearance_m)
        self.advance_slack_m = float(advance_slack_m)
        self.model, link_frames = _chain_model(dh)
        self.data = self.model.createData()
        self.geometry = pin.GeometryModel()
        robot_ids = [self._add(part.shape, *_placement(link_frames, part)) for part in robot_parts]
        scene_ids = [self._add(shape, 0, pin.SE3(shape.T_frame_shape)) for shape in environment]
        ignored = {frozenset(pair) for pair in ignored_pairs} | ALWAYS_TOUCHING
        levers = [_lever_arms(dh, part) for part in robot_parts]
        pairs, moving = [], []
        for i, part in enumerate(robot_parts):
            for j, shape in enumerate(environment):
                if frozenset({part.shape.name, shape.name}) not in ignored:
                    pairs.append((robot_ids[i], scene_ids[j]))
                    moving.append(i)
            for k in range(i):
                high = i if part.link >= robot_parts[k].link else k
                apart = abs(part.link - robot_parts[k].link)
                if apart >= 2 and frozenset({part.shape.name, robot_parts[k].shape.name}) not in ignored:
                    pairs.append((robot_ids[k], robot_ids[i]))
                    moving.append(high)
        for a, b in pairs:
            self.geometry.addCollisionPair(pin.CollisionPair(a, b))
        self.pair_names = [(self.geometry.geometryObjects[a].name, self.geometry.geometryObjects[b].name)
                           for a, b in pairs]
        # One query group per moving part; its lever arms bound every pair in it (a self pair's relative motion
        # involves only some of the moving part's joints).
        self.groups, group_levers = [], []
        for part in sorted(set(moving)):
            self.groups.append(self._group([pairs[p] for p, m in enumerate(moving) if m == part]))
            group_levers.append(levers[part])
        self.group_levers = np.array(group_levers).reshape(-1, 6)

    def with_clearance(self, clearance_m: float) -> "CollisionChecker":
        """The same checker at another clearance (m), sharing the geometry and the distance query groups (distance
        queries do not depend on the clearance): cheaper than building a second checker."""
        other = copy.copy(self)
        other.clearance_m = float(clearance_m)
        other.__dict__.pop("geometry_data", None)  # its own, at its clearance
        return other

    @cached_property
    def geometry_data(self):
        """A GeometryData of every pair whose collision requests carry the clearance as security margin (what
        `is_free` and `pair_distances` need; the groups' distance queries do not), built on first use: many
        checkers only prove paths."""
        data = pin.GeometryData(self.geometry)
        for request in data.collisionRequests:
            request.security_margin = self.clearance_m
        return data

    def _group(self, pairs) -> tuple:
        """(GeometryModel, GeometryData) holding only the given pairs (object ids of self.geometry) and their
        objects: a GeometryData's cost grows with its model's pairs, and a group has a tenth of them."""
        model = pin.GeometryModel()
        ids = {}
        for a, b in pairs:
            for index in (a, b):
                if index not in ids:
                    ids[index] = model.addGeometryObject(self.geometry.geometryObjects[index])
            model.addCollisionPair(pin.CollisionPair(ids[a], ids[b]))
        return model, pin.GeometryData(model)

    def _add(self, shape: Shape, joint: int, placement) -> int:
        """Add a shape to the geometry model on a joint (0: the base frame); returns its id."""
        return self.geometry.addGeometryObject(pin.GeometryObject(shape.name, joint, placement, shape.coal_geometry()))

    @property
    def pair_count(self) -> int:
        """Number of checked pairs."""
        return len(self.pair_names)

    def is_free(self, q) -> bool:
        """True when every checked pair is at least the clearance apart at q (6, rad)."""
        return not pin.computeCollisions(self.model, self.data, self.geometry, self.geometry_data,
                                         np.asarray(q, dtype=np.float64), True)

    def pair_distances(self, q) -> np.ndarray:
        """Distance (m) of every checked pair at q (negative: penetration depth), in `pair_names` order."""
        pin.computeDistances(self.model, self.data, self.geometry, self.geometry_data, np.asarray(q, dtype=np.float64))
        return np.fromiter((r.min_distance for r in self.geometry_data.distanceResults), float, self.pair_count)

    def group_distances(self, q, groups=None) -> np.ndarray:
        """Smallest pair distance (m) of each moving-part group at q (or of the listed group indices): their
        minimum is the configuration's clearance."""
        q = np.asarray(q, dtype=np.float64)
        chosen = self.groups if groups is None else [self.groups[g] for g in groups]
        return np.array([data.distanceResults[pin.computeDistances(self.model, self.data, model, data, q)]
                         .min_distance for model, data in chosen])

    def closest_pair(self, q) -> tuple[float, str, str]:
        """(smallest pair distance in metres, the two part names) at q."""
        distances = self.pair_distances(q)
        index = int(np.argmin(distances))
        return float(distances[index]), *self.pair_names[index]

    def check_path(self, path) -> PathCheck:
        """Conservative advancement along `path` (start, end, position(u), speed_bound(u)); see the module doc.
        A group is queried again only once its distance bound (its last distance less the most its pairs can
        have closed since) has used up half of its slack; the others advance on their bounds, so far-off groups
        are rarely queried. Every group is queried at the path's end."""
        u, evaluations, smallest, smallest_at = path.start, 0, np.inf, path.start
        bound = np.full(len(self.groups), -np.inf)  # lower bound of each group's distance at u (m)
        refresh_below = np.full(len(self.groups), np.inf)  # its bound's slack at which a group is queried again
        while True:
            stale = np.flatnonzero((bound - self.clearance_m < refresh_below) | (u >= path.end))
            if stale.size:
                fresh = self.group_distances(path.position(u), stale)
                evaluations += 1
                if fresh.min() < smallest:
                    smallest, smallest_at = float(fresh.min()), float(u)
                if fresh.min() - self.clearance_m < self.advance_slack_m:
                    return PathCheck(False, smallest, smallest_at, float(u), evaluations)
                bound[stale] = fresh
                refresh_below[stale] = (fresh - self.clearance_m) / 2
            if u >= path.end:
                return PathCheck(True, smallest, smallest_at, None, evaluations)
            speed, valid_until = path.speed_bound(u)
            rate = self.group_levers @ speed
            moving = rate > 0
            slack = bound - self.clearance_m
            step = float(np.min(slack[moving] / rate[moving])) if moving.any() else np.inf
            step = min(step, valid_until - u, path.end - u)
            bound = bound - rate * step
            u = u + step

    def segment_is_free(self, q_a, q_b) -> bool:
        """True when the straight joint-space segment q_a -> q_b keeps the clearance everywhere."""
        return self.is_free(q_b) and self.check_path(LinearPath(q_a, q_b)).free

    def segment_seems_free(self, q_a, q_b, spacing_m: float = SAMPLE_SPACING_M) -> bool:
        """True when configurations along q_a -> q_b, spaced so that no robot point moves more than `spacing_m`
        (metres, by the lever-arm bound) between neighbours, all keep the clearance. Points are tried in bisection
        order (midpoint first), so a blocked segment is usually rejected after a few cheap queries. A sampled test,
        not a proof: a path built from such segments is proven afterwards (see `check_path`)."""
        q_a, q_b = np.asarray(q_a, dtype=np.float64), np.asarray(q_b, dtype=np.float64)
        sweep = float((self.group_levers @ np.abs(q_b - q_a)).max(initial=0.0))
        count = max(1, int(np.ceil(sweep / spacing_m)))
        return all(self.is_free(q_a + (q_b - q_a) * u) for u in _bisection_order(count))


def _bisection_order(count: int) -> np.ndarray:
    """The parameters k / count, k = 1..count, coarse to fine: indices with more factors of two first (for a power
    of two: the end point, the midpoint, the quarter points, ...)."""
    k = np.arange(1, count + 1)
    levels = np.zeros(count, dtype=np.int64)
    odd = k.copy()
    while np.any(odd % 2 == 0):
        even = odd % 2 == 0
        odd[even] //= 2
        levels[even] += 1
    return k[np.lexsort((k, -levels))] / count


def _chain_model(dh: DHParameters):
    """A pinocchio model of the DH chain and, per DH frame 1..6, (joint id, placement of the frame on the joint)."""
    model = pin.Model()
    parent, placement = 0, pin.SE3.Identity()
    link_frames = {}
    for i in range(6):
        offset = pin.SE3(pin.utils.rotate("z", dh.theta_offset[i]), np.zeros(3))
        parent = model.addJoint(parent, pin.JointModelRZ(), placement * offset, f"joint_{i + 1}")
        placement = pin.SE3(pin.utils.rotate("x", dh.alpha[i]), np.array([dh.a[i], 0.0, dh.d[i]]))
        link_frames[i + 1] = (parent, placement)
    return model, link_frames


def _placement(link_frames, part: RobotPart):
    """(pinocchio joint id, placement on it) of a part attached to DH frame `part.link`."""
    if part.link == 0:
        return 0, pin.SE3(part.shape.T_frame_shape)
    joint, frame = link_frames[part.link]
    return joint, frame * pin.SE3(part.shape.T_frame_shape)


def _lever_arms(dh: DHParameters, part: RobotPart) -> np.ndarray:
    """Per joint i, a bound (m) on the distance from joint i's axis to any point of the part (0 if i does not move
    it): the DH hops from frame i-1 to the part's frame plus the part's reach in that frame."""
    hops = np.hypot(dh.a, dh.d)
    lever = np.zeros(6)
    for i in range(part.link):
        lever[i] = hops[i:part.link].sum() + part.shape.reach()
    return lever
