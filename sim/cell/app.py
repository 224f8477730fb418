"""The whole simulated cell on one loopback host: the UR emulator (its own child process), the PGI emulator, the
world, the camera port and the world's control port. One ready line lists the ports (docs/sim-cell.md)."""

from __future__ import annotations

import socket
import sys

from grasp.gripper.registers import TOOL_FORWARDER_PORT
from sim.cell.camera_server import CAMERA_PORT, CameraServer
from sim.cell.joint_state import JointStateReader
from sim.cell.physics_world import PhysicsWorld
from sim.cell.world_server import WORLD_PORT, WorldServer
from sim.foreground import serve_until_signalled
from sim.pgi_emulator import PgiEmulator
from sim.ur_emulator.controller import PROFILES
from sim.ur_emulator.faults import FAULT_PORT
from sim.ur_emulator.launch import start_emulator_process

READY_PREFIX = "sim-cell ready"
DEFAULT_VERSION = "3.15"  # CB3 controller with a UR5, the paper's arm


class Cell:
    """Every part of the cell; `start()` brings them up in order and `stop()` takes down what was started."""

    def __init__(self, host: str, seed: int = 0, version: str = DEFAULT_VERSION, rt_priority: int = 0):
        if version not in PROFILES:
            raise ValueError(f"unknown controller version {version!r}; known: {', '.join(PROFILES)}")
        self.host, self.seed, self.version, self.rt_priority = host, seed, version, rt_priority
        self.arm = PROFILES[version].arm
        self.parts: list = []

    def _add(self, part):
        self.parts.append(part)
        return part

    def start(self) -> "Cell":
        """Start the UR emulator, the gripper, the joint reader, the world's physics and both cell ports."""
        socket.create_server((self.host, 0)).close()  # OSError at once for an address this machine lacks
        try:
            self._add(start_emulator_process(self.host, self.version, rt_priority=self.rt_priority,
                                              die_with_parent=True))
            self.gripper = self._add(PgiEmulator(self.host, TOOL_FORWARDER_PORT).start())
            self.joints = self._add(JointStateReader(self.host).start())
            self.joints.latest(timeout_s=10.0)
            self.state = self._add(PhysicsWorld(self.seed, self.arm.dh, self.joints, self.gripper.model).start())
            self.camera = self._add(CameraServer(self.host, self.state, self.joints, self.arm, self.seed).start())
            self._add(WorldServer(self.host, self.state, self.camera, self.arm.name).start())
        except BaseException:
            self.stop()
            raise
        return self

    def stop(self) -> None:
        """Stop every started part, the last started first."""
        while self.parts:
            self.parts.pop().stop()

    def ready_line(self) -> str:
        """The one line printed once every port accepts clients."""
        return (f"{READY_PREFIX} host={self.host} seed={self.seed} robot={self.arm.name} rtde=30004 dashboard=29999 "
                f"script=30003 faults={FAULT_PORT} gripper={self.gripper.port} "
                f"gripper_control={self.gripper.control_port} camera={CAMERA_PORT} world={WORLD_PORT}")


def run(host: str, seed: int = 0, version: str = DEFAULT_VERSION, out=sys.stdout, rt_priority: int = 0) -> int:
    """Run the cell in the foreground until SIGTERM or SIGINT; prints one ready line. Returns 0."""
    return serve_until_signalled(Cell(host, seed, version, rt_priority).start(), out)
