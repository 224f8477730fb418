"""The robot state the driver reports: joints, TCP pose, modes and safety bits, with readable mode names."""

from __future__ import annotations

from dataclasses import dataclass

ROBOT_MODES = {-1: "NO_CONTROLLER", 0: "DISCONNECTED", 1: "CONFIRM_SAFETY", 2: "BOOTING", 3: "POWER_OFF",
               4: "POWER_ON", 5: "IDLE", 6: "BACKDRIVE", 7: "RUNNING", 8: "UPDATING_FIRMWARE"}
SAFETY_MODES = {1: "NORMAL", 2: "REDUCED", 3: "PROTECTIVE_STOP", 4: "RECOVERY", 5: "SAFEGUARD_STOP",
                6: "SYSTEM_EMERGENCY_STOP", 7: "ROBOT_EMERGENCY_STOP", 8: "VIOLATION", 9: "FAULT"}
RUNTIME_STATES = {0: "STOPPING", 1: "STOPPED", 2: "PLAYING", 3: "PAUSING", 4: "PAUSED", 5: "RESUMING"}


@dataclass(frozen=True)
class RobotState:
    """One sample of the controller's state (SI units: rad, rad/s, m; poses [x, y, z, rx, ry, rz])."""

    controller_version: tuple
    timestamp_s: float
    q_rad: list
    target_q_rad: list
    qd_rad_s: list
    tcp_pose: list
    tcp_offset: list
    robot_mode: int
    safety_mode: int
    runtime_state: int
    safety_status_bits: int
    robot_status_bits: int
    digital_output_bits: int
    analog_output_0: float
    speed_scaling: float

    @classmethod
    def from_worker(cls, values: dict, version) -> "RobotState":
        """Build from the worker's state answer."""
        names = set(cls.__dataclass_fields__) - {"controller_version"}
        return cls(controller_version=tuple(version), **{name: values[name] for name in names})

    @property
    def protective_stopped(self) -> bool:
        """Safety status bit 2."""
        return bool(self.safety_status_bits & (1 << 2))

    @property
    def emergency_stopped(self) -> bool:
        """Safety status bit 7."""
        return bool(self.safety_status_bits & (1 << 7))

    @property
    def program_running(self) -> bool:
        """Runtime state PLAYING."""
        return self.runtime_state == 2

    def describe(self) -> list[str]:
        """Human-readable lines for `grasp robot status`."""
        q = " ".join(f"{v:+.5f}" for v in self.q_rad)
        pose = " ".join(f"{v:+.5f}" for v in self.tcp_pose)
        return [
            f"controller: {'.'.join(map(str, self.controller_version))}",
            f"robot mode: {ROBOT_MODES.get(self.robot_mode, self.robot_mode)}, "
            f"safety mode: {SAFETY_MODES.get(self.safety_mode, self.safety_mode)}, "
            f"program: {RUNTIME_STATES.get(self.runtime_state, self.runtime_state)}",
            f"protective stop: {'yes' if self.protective_stopped else 'no'}, "
            f"emergency stop: {'yes' if self.emergency_stopped else 'no'}",
            f"q (rad): {q}",
            f"TCP pose (m, rotvec rad): {pose}",
        ]
