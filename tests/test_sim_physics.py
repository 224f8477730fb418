"""The cell's MuJoCo physics on its own: the pads barely sink into the glass, a held tube does not slip over a lift
and comes out of its hole, a tube gripped off-centre tilts, a tube that is hit falls."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from calib.transforms import make_transform
from grasp.kinematics.dh import UR5
from grasp.pick.planning import SHALLOW_GRIP_M
from sim.cell.physics import PGI_MAX_FORCE_N, TIMESTEP_S, CellPhysics
from sim.cell.physics_world import tube_record
from sim.cell.world import draw_world

SEED = 5
HOME_Q = [0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]
# Flange pointing down, the fingers closing along the rack's diagonal (clear of the neighbouring tubes).
DOWN = np.diag([1.0, -1.0, -1.0]) @ np.array([[np.cos(np.pi / 4), -np.sin(np.pi / 4), 0],
                                              [np.sin(np.pi / 4), np.cos(np.pi / 4), 0], [0, 0, 1]])


def settled_cell(alone: bool = False):
    """The seeded world in physics, the arm at home, the tubes settled; alone keeps only its first uncapped tube
    (no neighbours for the pads to brush)."""
    world = draw_world(SEED)
    if alone:
        tube = next(t for t in world.tubes if not t.capped)
        world = replace(world, tubes=(tube,), start_slots={tube.id: world.start_slots[tube.id]})
    physics = CellPhysics(world, UR5)
    physics.set_arm(HOME_Q, teleport=True)
    physics.step(300)
    return world, physics


def tube_pose(physics, tube_id):
    return dict((tube.id, T) for tube, T in physics.tube_poses())[tube_id]


def flange_over(physics, top, grip_depth_m, offset=(0.0, 0.0, 0.0)):
    """The flange pose that puts the TCP grip_depth_m below a tube top (plus an offset in the hand frame)."""
    tcp = physics.gripper.T_flange_tcp()[2, 3]
    return make_transform(DOWN, np.asarray(top) + [0, 0, tcp - grip_depth_m] + DOWN @ np.asarray(offset))


def move_hand(physics, start, end, seconds):
    """Move the hand's target linearly from one flange pose to another (same orientation) in `seconds`."""
    steps = int(seconds / TIMESTEP_S)
    for k in range(1, steps // 5 + 1):
        T = start.copy()
        T[:3, 3] = start[:3, 3] + (end[:3, 3] - start[:3, 3]) * k / (steps // 5)
        physics.set_hand(T)
        physics.step(5)


def grip(physics, tube, force_n, offset=(0.0, 0.0, 0.0), grip_depth_m=0.02):
    """Descend around a tube with the fingers 4 mm wider than it, the TCP grip_depth_m below its top, close with
    force_n; returns the grip pose."""
    T = tube_pose(physics, tube.id)
    top = T[:3, 3] + T[:3, 2] * tube.length_m
    grip_pose = flange_over(physics, top, grip_depth_m, offset)
    above = flange_over(physics, top, -0.05, offset)
    physics.set_fingers(2 * tube.outer_radius_m + 0.004, force_n)
    physics.set_hand(above, teleport=True)
    physics.step(200)
    move_hand(physics, above, grip_pose, 0.5)
    physics.set_fingers(0.0, force_n)
    physics.step(400)
    return grip_pose


@pytest.mark.parametrize("force_percent, grip_depth_m", [(20, 0.02), (100, 0.02), (20, SHALLOW_GRIP_M)])
def test_pads_hold_a_lifted_tube_without_sinking_or_slipping(force_percent, grip_depth_m):
    world, physics = settled_cell(alone=True)
    tube = world.tubes[0]
    force = PGI_MAX_FORCE_N * force_percent / 100
    grip_pose = grip(physics, tube, force, grip_depth_m=grip_depth_m)
    contacts = physics.finger_contacts()
    assert contacts.held == tube.id
    relative_before = np.linalg.inv(physics.hand_pose()) @ tube_pose(physics, tube.id)
    lifted = grip_pose.copy()
    lifted[2, 3] += 0.10
    penetration = [contacts.penetration_m]
    for k in range(1, 201):
        T = grip_pose.copy()
        T[2, 3] += 0.10 * k / 200
        physics.set_hand(T)
        physics.step(5)
        penetration.append(physics.finger_contacts().penetration_m)
    physics.step(300)
    relative_after = np.linalg.inv(physics.hand_pose()) @ tube_pose(physics, tube.id)
    slip = np.linalg.norm(relative_after[:3, 3] - relative_before[:3, 3])
    print(f"\nforce {force:.0f} N, grip {1000 * grip_depth_m:.0f} mm below the top: max penetration {1000 * max(penetration):.3f} mm, slip {1000 * slip:.4f} mm")
    assert 0.0 < max(penetration) < 0.0005
    assert slip < 0.0005
    assert physics.finger_contacts().held == tube.id
    record = tube_record(world, tube, tube_pose(physics, tube.id), True)
    assert record["slot"] is None  # out of its hole
    assert tube_pose(physics, tube.id)[2, 3] > world.source.T_base_rack[2, 3] + 0.04


def test_a_tube_gripped_off_centre_tilts():
    world, physics = settled_cell(alone=True)
    tube = world.tubes[0]
    grip_pose = grip(physics, tube, 28.0, offset=(0.0, 0.004, 0.0))
    tilt = np.degrees(np.arccos(tube_pose(physics, tube.id)[2, 2]))
    print(f"\ntilt after an off-centre grip: {tilt:.2f} deg")
    assert physics.finger_contacts().held == tube.id
    assert tilt > 0.5
    assert np.linalg.norm(physics.hand_pose()[:3, 3] - grip_pose[:3, 3]) < 0.0005  # the arm is stiff; the tube gives


def test_a_tube_that_is_hit_falls():
    world, physics = settled_cell()
    tube = world.tubes[0]
    standing = make_transform(np.eye(3), (0.30, 0.0, 0.0))  # upright on the table, out of any rack
    physics.place_tube(tube.id, standing)
    physics.step(200)
    assert np.degrees(np.arccos(tube_pose(physics, tube.id)[2, 2])) < 0.5
    top = standing[:3, 3] + [0, 0, tube.length_m]
    start = flange_over(physics, top, 0.03, (0.0, -0.15, 0.0))
    end = flange_over(physics, top, 0.03, (0.0, 0.15, 0.0))
    physics.set_fingers(0.0, 28.0)
    physics.set_hand(start, teleport=True)
    move_hand(physics, start, end, 1.0)
    physics.step(1000)
    T = tube_pose(physics, tube.id)
    print(f"\ntilt after the hit: {np.degrees(np.arccos(T[2, 2])):.1f} deg")
    assert np.degrees(np.arccos(T[2, 2])) > 60  # lying on the table
