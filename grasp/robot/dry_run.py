"""Dry runs: check a command against the safety envelope and describe what would be sent, without connecting."""

from __future__ import annotations

import numpy as np

from grasp.robot.envelope import SafetyEnvelope
from grasp.kinematics import UR5, URKinematics


def describe_move(envelope: SafetyEnvelope, target, speed: float, acceleration: float, linear: bool,
                  arm=UR5) -> list[str]:
    """Lines describing a moveJ/moveL after the envelope check (EnvelopeViolation when it fails).

    Without a connection the TCP offset is taken as zero and the arm (a DH table) as a UR5 for the box check.
    """
    target = [float(v) for v in target]
    envelope.check_move(target, speed, acceleration, linear)
    if linear:
        command = f"moveL(pose=[{', '.join(f'{v:.6f}' for v in target)}], speed={speed:g}, acceleration={acceleration:g})"
    else:
        tcp = URKinematics(arm).forward(np.asarray(target))[:3, 3]
        envelope.check_position(tcp)
        command = f"moveJ(q=[{', '.join(f'{v:.6f}' for v in target)}], speed={speed:g}, acceleration={acceleration:g})"
    return ["dry run: nothing is sent", "inside the safety envelope", f"would send: {command}"]
