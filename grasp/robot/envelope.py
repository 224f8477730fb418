"""The safety envelope every command is checked against before anything is sent.

Joint position limits (rad), a workspace box for the TCP in the base frame (m), and caps on joint speed and
acceleration (rad/s, rad/s^2) and on TCP speed and acceleration (m/s, m/s^2). A file may override any value:
a YAML/JSON mapping with the keys of `SafetyEnvelope` (joint limits as a list of [min, max] pairs, the box as
`workspace_min_m` / `workspace_max_m`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np

from calib.files import load_mapping
from calib.errors import InputError
from calib.limits import JOINT_RAD, MILLIMETRES, Range
from grasp.robot.errors import EnvelopeViolation


def _default_joint_limits():
    return [[-2 * np.pi, 2 * np.pi]] * 6


@dataclass(frozen=True)
class SafetyEnvelope:
    """Limits a command must respect; `forward_kinematics(q) -> T_base_tcp` places the TCP for the box check."""

    joint_limits_rad: list = field(default_factory=_default_joint_limits)
    workspace_min_m: tuple = (-0.85, -0.85, 0.0)
    workspace_max_m: tuple = (0.85, 0.85, 1.0)
    max_joint_speed_rad_s: float = 1.05
    max_joint_acceleration_rad_s2: float = 1.4
    max_tcp_speed_m_s: float = 0.25
    max_tcp_acceleration_m_s2: float = 1.2

    def check_joints(self, q, what: str = "target") -> None:
        """EnvelopeViolation unless every joint of q (6, rad) is within its limits."""
        q = np.asarray(q, dtype=float)
        if q.shape != (6,) or not np.all(np.isfinite(q)):
            raise EnvelopeViolation(f"{what}: need 6 finite joint angles, got {q.tolist()}")
        for i, (value, (low, high)) in enumerate(zip(q, self.joint_limits_rad)):
            if not low <= value <= high:
                raise EnvelopeViolation(f"{what}: joint {i} at {value:.4f} rad is outside [{low:.4f}, {high:.4f}] rad")

    def check_position(self, position_m, what: str = "target") -> None:
        """EnvelopeViolation unless a TCP position (m, base frame) is inside the workspace box."""
        p = np.asarray(position_m, dtype=float)
        low, high = np.asarray(self.workspace_min_m), np.asarray(self.workspace_max_m)
        outside = [(axis, p[i]) for i, axis in enumerate("xyz") if not low[i] <= p[i] <= high[i]]
        if outside:
            axis, value = outside[0]
            i = "xyz".index(axis)
            raise EnvelopeViolation(f"{what}: TCP {axis} = {value:.4f} m is outside the workspace box "
                                    f"[{low[i]:.3f}, {high[i]:.3f}] m")

    def check_speed(self, speed: float, acceleration: float, linear: bool) -> None:
        """EnvelopeViolation unless a move's speed and acceleration are positive and within the caps."""
        cap_v, cap_a = ((self.max_tcp_speed_m_s, self.max_tcp_acceleration_m_s2) if linear
                        else (self.max_joint_speed_rad_s, self.max_joint_acceleration_rad_s2))
        unit = "m/s" if linear else "rad/s"
        if not 0 < speed <= cap_v:
            raise EnvelopeViolation(f"speed {speed:g} {unit} is outside (0, {cap_v:g}] {unit}")
        if not 0 < acceleration <= cap_a:
            raise EnvelopeViolation(f"acceleration {acceleration:g} {unit}^2 is outside (0, {cap_a:g}] {unit}^2")

    def check_move(self, target, speed: float, acceleration: float, linear: bool) -> None:
        """The checks that need no robot: speed caps, and the joint limits (moveJ) or the box (moveL pose)."""
        self.check_speed(speed, acceleration, linear)
        if linear:
            self.check_position(list(target)[:3])
        else:
            self.check_joints(target)

    def check_trajectory(self, q_samples, dt_s: float, tcp_positions) -> None:
        """Check every sample (joint limits, TCP in the box) and the finite-difference speeds and accelerations.

        `tcp_positions(q (N, 6)) -> (N, 3)` places the TCP of all samples at once (batched forward kinematics);
        the first violating sample is named.
        """
        q = np.asarray(q_samples, dtype=float)
        if q.ndim != 2 or q.shape[1] != 6 or len(q) < 2:
            raise EnvelopeViolation(f"trajectory: need at least 2 samples of 6 joints, got shape {q.shape}")
        limits = np.asarray(self.joint_limits_rad, dtype=float)
        outside = ~np.isfinite(q) | (q < limits[:, 0]) | (q > limits[:, 1])
        if outside.any():
            index = int(np.flatnonzero(outside.any(axis=1))[0])
            self.check_joints(q[index], f"trajectory sample {index}")
        positions = np.asarray(tcp_positions(q))
        low, high = np.asarray(self.workspace_min_m), np.asarray(self.workspace_max_m)
        outside = (positions < low) | (positions > high)
        if outside.any():
            index = int(np.flatnonzero(outside.any(axis=1))[0])
            self.check_position(positions[index], f"trajectory sample {index}")
        speed = np.diff(q, axis=0) / dt_s
        index, joint = np.unravel_index(np.abs(speed).argmax(), speed.shape)
        if abs(speed[index, joint]) > self.max_joint_speed_rad_s:
            raise EnvelopeViolation(f"trajectory: joint {joint} speed {abs(speed[index, joint]):.3f} rad/s at sample "
                                    f"{index} exceeds {self.max_joint_speed_rad_s:g} rad/s")
        if len(q) > 2:
            acceleration = np.diff(np.vstack([np.zeros(6), speed, np.zeros(6)]), axis=0) / dt_s
            index, joint = np.unravel_index(np.abs(acceleration).argmax(), acceleration.shape)
            if abs(acceleration[index, joint]) > self.max_joint_acceleration_rad_s2:
                raise EnvelopeViolation(
                    f"trajectory: joint {joint} acceleration {abs(acceleration[index, joint]):.3f} rad/s^2 at sample "
                    f"{index} exceeds {self.max_joint_acceleration_rad_s2:g} rad/s^2 (it must start and end at rest)")


# What the arm and its client accept at all (UR5/UR5e joints +-360 deg at 180 deg/s; ur_rtde's range checks for
# acceleration and TCP motion); an envelope file may only tighten these, never exceed them.
WORKSPACE_M = Range(-1.0, 1.0, "m", other_units=MILLIMETRES)  # the box within the arm's reach of the base
HARDWARE_CAPS = {
    "max_joint_speed_rad_s": np.pi,
    "max_joint_acceleration_rad_s2": 40.0,
    "max_tcp_speed_m_s": 3.0,
    "max_tcp_acceleration_m_s2": 150.0,
}


def _checked_values(envelope: SafetyEnvelope, path):
    """(joint limits (6, 2), box (2, 3), {cap: value}) as finite floats; InputError naming the file otherwise."""
    try:
        limits = np.asarray(envelope.joint_limits_rad, dtype=float)
        box = np.asarray([envelope.workspace_min_m, envelope.workspace_max_m], dtype=float)
        caps = {name: float(getattr(envelope, name)) for name in HARDWARE_CAPS}
    except (TypeError, ValueError) as exc:
        raise InputError(f"bad safety envelope value: {exc}", path) from None
    for name, values in (("joint_limits_rad", limits), ("workspace_min_m / workspace_max_m", box),
                         *((name, np.array(value)) for name, value in caps.items())):
        if not np.all(np.isfinite(values)):
            raise InputError(f"{name} must be finite numbers, got {values.tolist()}", path)
    return limits, box, caps


def load_envelope(path) -> SafetyEnvelope:
    """A SafetyEnvelope from a YAML/JSON file (missing keys keep their defaults); InputError naming the file.

    Every value must be finite and within the hardware limits above (joints within +-2 pi rad, the box within
    1 m of the base, each cap positive and at most HARDWARE_CAPS).
    """
    data = load_mapping(path, "safety envelope")
    known = {f.name for f in fields(SafetyEnvelope)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise InputError(f"unknown safety envelope key {unknown[0]!r} (known: {', '.join(sorted(known))})", path)
    try:
        envelope = SafetyEnvelope(**data)
    except TypeError as exc:
        raise InputError(f"bad safety envelope value: {exc}", path) from None
    limits, box, caps = _checked_values(envelope, path)
    if limits.shape != (6, 2) or np.any(limits[:, 0] >= limits[:, 1]):
        raise InputError("joint_limits_rad must be 6 [min, max] pairs with min < max", path)
    for value in limits.ravel():  # JOINT_RAD is the arm's +-2 pi; degrees are named as such
        JOINT_RAD.check(float(value), "joint_limits_rad", path)
    if box.shape != (2, 3) or np.any(box[0] >= box[1]):
        raise InputError("workspace_min_m / workspace_max_m must be 3 values each with min < max", path)
    for value in box.ravel():
        WORKSPACE_M.check(float(value), "workspace_min_m / workspace_max_m", path)
    for name, value in caps.items():
        if not 0 < value <= HARDWARE_CAPS[name]:
            raise InputError(f"{name} {value:g} is outside the hardware range (0, {HARDWARE_CAPS[name]:g}]", path)
    return envelope
