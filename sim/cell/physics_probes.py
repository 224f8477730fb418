"""Scripted experiments on the cell's physics without an arm or a network: a hand that lifts a gripped tube, grips
one off its axis, or sweeps one over. tests/test_sim_physics.py asserts what they must show, and
bench/physics_sensitivity.py measures how far their figures move under settings that differ as two CPUs do.

Every length is in metres, every angle in degrees where the name says so; poses are 4x4 T_base_x.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from calib.transforms import make_transform
from grasp.kinematics.dh import UR5
from sim.cell.physics import TIMESTEP_S, CellPhysics
from sim.cell.physics_world import tube_record
from sim.cell.world import draw_world

SEED = 5
HOME_Q = [0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]
# Flange pointing down, the fingers closing along the rack's diagonal (clear of the neighbouring tubes).
DOWN = np.diag([1.0, -1.0, -1.0]) @ np.array([[np.cos(np.pi / 4), -np.sin(np.pi / 4), 0],
                                              [np.sin(np.pi / 4), np.cos(np.pi / 4), 0], [0, 0, 1]])
PAD_CLEARANCE_M = 0.002  # the open pads' gap to the tube on either side before a close
GRIP_FORCE_N = 28.0  # 20 % of the PGI-140's force


def settled_cell(alone: bool = False, nudge_m: float = 0.0, nudge_seed: int = 0, tolerance: float | None = None):
    """The seeded world in physics, the arm at home, the tubes settled; alone keeps only its first uncapped tube
    (no neighbours for the pads to brush). nudge_m moves every tube's start by a random vector of that length
    (drawn from nudge_seed) before settling; tolerance replaces the constraint solver's (MuJoCo opt.tolerance)."""
    world = draw_world(SEED)
    if alone:
        tube = next(t for t in world.tubes if not t.capped)
        world = replace(world, tubes=(tube,), start_slots={tube.id: world.start_slots[tube.id]})
    physics = CellPhysics(world, UR5)
    if tolerance is not None:
        physics.model.opt.tolerance = tolerance
    if nudge_m:
        rng = np.random.default_rng(nudge_seed)
        for body in physics.tube_bodies:
            start = physics.model.jnt_qposadr[physics.model.body_jntadr[body]]
            direction = rng.standard_normal(3)
            physics.data.qpos[start:start + 3] += nudge_m * direction / np.linalg.norm(direction)
    physics.set_arm(HOME_Q, teleport=True)
    physics.step(300)
    return world, physics


def tube_pose(physics: CellPhysics, tube_id: str) -> np.ndarray:
    """T_base_tube of one tube now (origin at its bottom centre)."""
    return dict((tube.id, T) for tube, T in physics.tube_poses())[tube_id]


def tilt_deg(T_base_tube) -> float:
    """A tube's tilt from vertical (deg)."""
    return float(np.degrees(np.arccos(np.clip(T_base_tube[2, 2], -1.0, 1.0))))


def flange_over(physics: CellPhysics, top, grip_depth_m: float, offset=(0.0, 0.0, 0.0)) -> np.ndarray:
    """The flange pose that puts the TCP grip_depth_m below a tube top (plus an offset in the hand frame)."""
    tcp = physics.gripper.T_flange_tcp()[2, 3]
    return make_transform(DOWN, np.asarray(top) + [0, 0, tcp - grip_depth_m] + DOWN @ np.asarray(offset))


def move_hand(physics: CellPhysics, start, end, seconds: float) -> None:
    """Move the hand's target linearly from one flange pose to another (same orientation) in `seconds`."""
    steps = int(seconds / TIMESTEP_S)
    for k in range(1, steps // 5 + 1):
        T = start.copy()
        T[:3, 3] = start[:3, 3] + (end[:3, 3] - start[:3, 3]) * k / (steps // 5)
        physics.set_hand(T)
        physics.step(5)


def grip(physics: CellPhysics, tube, force_n: float, offset=(0.0, 0.0, 0.0), grip_depth_m: float = 0.02,
         open_for_offset: bool = True):
    """Descend around a tube with the pads PAD_CLEARANCE_M clear of it on either side (plus, with
    open_for_offset, the offset's share along the closing axis, so that no pad lands on the rim), the TCP
    grip_depth_m below its top, close with force_n; returns the grip's flange pose."""
    T = tube_pose(physics, tube.id)
    top = T[:3, 3] + T[:3, 2] * tube.length_m
    grip_pose = flange_over(physics, top, grip_depth_m, offset)
    above = flange_over(physics, top, -0.05, offset)
    widening = 2 * abs(offset[1]) if open_for_offset else 0.0
    physics.set_fingers(2 * tube.outer_radius_m + widening + 2 * PAD_CLEARANCE_M, force_n)
    physics.set_hand(above, teleport=True)
    physics.step(200)
    move_hand(physics, above, grip_pose, 0.5)
    physics.set_fingers(0.0, force_n)
    physics.step(400)
    return grip_pose


@dataclass(frozen=True)
class LiftProbe:
    """A gripped tube lifted 100 mm: held before and after, the deepest pad penetration over the lift, the slip
    of the tube in the hand, the hole it stands in afterwards (None: out), its bottom's height above the rack."""

    held_before: bool
    held_after: bool
    max_penetration_m: float
    slip_m: float
    slot_after: dict | None
    bottom_above_rack_m: float


def lift_probe(force_n: float, grip_depth_m: float, **cell) -> LiftProbe:
    """Grip the lone tube on its axis with force_n, lift it 100 mm in 1 s, hold 0.3 s (cell: settled_cell's
    options)."""
    world, physics = settled_cell(alone=True, **cell)
    tube = world.tubes[0]
    grip_pose = grip(physics, tube, force_n, grip_depth_m=grip_depth_m)
    contacts = physics.finger_contacts()
    relative_before = np.linalg.inv(physics.hand_pose()) @ tube_pose(physics, tube.id)
    penetration = [contacts.penetration_m]
    for k in range(1, 201):
        T = grip_pose.copy()
        T[2, 3] += 0.10 * k / 200
        physics.set_hand(T)
        physics.step(5)
        penetration.append(physics.finger_contacts().penetration_m)
    physics.step(300)
    T_after = tube_pose(physics, tube.id)
    relative_after = np.linalg.inv(physics.hand_pose()) @ T_after
    return LiftProbe(contacts.held == tube.id, physics.finger_contacts().held == tube.id, float(max(penetration)),
                     float(np.linalg.norm(relative_after[:3, 3] - relative_before[:3, 3])),
                     tube_record(world, tube, T_after, True)["slot"],
                     float(T_after[2, 3] - world.source.T_base_rack[2, 3]))


@dataclass(frozen=True)
class OffCentreProbe:
    """A tube gripped off its axis: held, its tilt (deg), the distance of its axis from the TCP at the TCP's
    height (m), the hole it stands in (None: out), and how far the hand was pushed from its target (m)."""

    held: bool
    tilt_deg: float
    centring_m: float
    slot: dict | None
    hand_error_m: float


def off_centre_probe(offset_m: float, open_for_offset: bool = True, **cell) -> OffCentreProbe:
    """Grip the lone tube with the TCP offset_m off its axis along the closing direction; without
    open_for_offset a pad lands on the rim on the way down when the offset exceeds PAD_CLEARANCE_M (cell:
    settled_cell's options)."""
    world, physics = settled_cell(alone=True, **cell)
    tube = world.tubes[0]
    grip_pose = grip(physics, tube, GRIP_FORCE_N, offset=(0.0, offset_m, 0.0), open_for_offset=open_for_offset)
    T = tube_pose(physics, tube.id)
    tcp = (grip_pose @ physics.gripper.T_flange_tcp())[:3, 3]
    axis_at_tcp = T[:3, 3] + T[:3, 2] * (tcp[2] - T[2, 3]) / T[2, 2]
    return OffCentreProbe(physics.finger_contacts().held == tube.id, tilt_deg(T),
                          float(np.linalg.norm(axis_at_tcp[:2] - tcp[:2])), tube_record(world, tube, T, True)["slot"],
                          float(np.linalg.norm(physics.hand_pose()[:3, 3] - grip_pose[:3, 3])))


def hit_probe(**cell) -> tuple[float, float]:
    """Stand a tube on the table, sweep the closed hand through it 30 mm below its top at 0.3 m/s: its tilt
    (deg) standing before, and 1 s after the hit (cell: settled_cell's options)."""
    world, physics = settled_cell(**cell)
    tube = world.tubes[0]
    standing = make_transform(np.eye(3), (0.30, 0.0, 0.0))  # upright on the table, out of any rack
    physics.place_tube(tube.id, standing)
    physics.step(200)
    before = tilt_deg(tube_pose(physics, tube.id))
    top = standing[:3, 3] + [0, 0, tube.length_m]
    start = flange_over(physics, top, 0.03, (0.0, -0.15, 0.0))
    end = flange_over(physics, top, 0.03, (0.0, 0.15, 0.0))
    physics.set_fingers(0.0, GRIP_FORCE_N)
    physics.set_hand(start, teleport=True)
    move_hand(physics, start, end, 1.0)
    physics.step(1000)
    return before, tilt_deg(tube_pose(physics, tube.id))
