"""The cell's MuJoCo physics on its own: the pads barely sink into the glass, a held tube does not slip over a lift
and comes out of its hole, a tube gripped off-centre is centred between the pads and tilts, a tube that is hit
falls.

Each bound leaves a margin of several times what the physics gives on any machine: a contact's outcome can move
with the last bit of a floating-point result (another CPU's vector kernels, another MuJoCo build), so these
scenarios are chosen where it does not (docs/sim-cell.md, "Reproducibility"; bench/physics_sensitivity.py).
"""

from __future__ import annotations

import pytest

from grasp.pick.planning import SHALLOW_GRIP_M
from sim.cell.physics import PGI_MAX_FORCE_N
from sim.cell.physics_probes import GRIP_FORCE_N, hit_probe, lift_probe, off_centre_probe

UPRIGHT_DEG = 0.5  # a tube tilted by less than this stands upright


@pytest.mark.parametrize("force_percent, grip_depth_m", [(20, 0.02), (100, 0.02), (20, SHALLOW_GRIP_M)])
def test_pads_hold_a_lifted_tube_without_sinking_or_slipping(force_percent, grip_depth_m):
    # Measured: penetration 0.044 mm at 28 N and 0.175 mm at 140 N, slip 0.003 mm (MuJoCo 4.2 and 3.14 alike).
    force = PGI_MAX_FORCE_N * force_percent / 100
    probe = lift_probe(force, grip_depth_m)
    print(f"\nforce {force:.0f} N, grip {1000 * grip_depth_m:.0f} mm below the top: max penetration "
          f"{1000 * probe.max_penetration_m:.3f} mm, slip {1000 * probe.slip_m:.4f} mm")
    assert probe.held_before and probe.held_after
    assert 0.0 < probe.max_penetration_m < 0.0005
    assert probe.slip_m < 0.0005
    assert probe.slot_after is None  # out of its hole
    assert probe.bottom_above_rack_m > 0.04


def test_a_tube_gripped_off_centre_tilts():
    # The PGI's fingers close synchronously, so the pads centre the tube between them wherever it stood: gripped
    # 6 mm off its axis, the tube leans in its hole by 3.48 deg (MuJoCo 4.2; 3.53 with 3.14; the same to 0.01 deg
    # under 1e-12 m nudges of its start), seven times UPRIGHT_DEG.
    probe = off_centre_probe(0.006)
    print(f"\ntilt after an off-centre grip: {probe.tilt_deg:.2f} deg; axis {1000 * probe.centring_m:.2f} mm from "
          "the TCP")
    assert probe.held
    assert probe.tilt_deg > 4 * UPRIGHT_DEG
    assert probe.centring_m < 0.001  # the pads centred it
    assert probe.slot is not None  # leaning in its hole, not out of it
    assert probe.hand_error_m < 0.0005  # the arm is stiff; the tube gives


def test_a_tube_gripped_on_its_axis_stays_upright():
    probe = off_centre_probe(0.0)
    assert probe.held and probe.tilt_deg < UPRIGHT_DEG


def test_a_tube_that_is_hit_falls():
    before, after = hit_probe()
    print(f"\ntilt after the hit: {after:.1f} deg (grip force {GRIP_FORCE_N:g} N)")
    assert before < UPRIGHT_DEG
    assert after > 60  # lying on the table
