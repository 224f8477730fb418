"""The world's JSON-lines control port: the world's description, the true tube poses, the held tube, the physics'
timing and machine, reset, and the ground truth of the camera's last frame (requests in docs/sim-cell.md)."""

from __future__ import annotations

import socket

from calib.boards import DEFAULT_BOARD_FILE
from calib.transforms import nested_list
from grasp.motion.robot_geometry import GripperModel
from sim.cell.machine import machine_facts
from sim.cell.wire import array_to_text
from sim.ur_emulator.launch import REPO_ROOT
from sim.ur_emulator.tcp_server import TcpServer, TcpService, serve_json_lines

WORLD_PORT = 50101


class WorldServer(TcpService):
    """Answers control requests about the shared world state and the camera's last frame."""

    def __init__(self, host: str, state, camera, robot_name: str, port: int = WORLD_PORT):
        self.state, self.camera, self.robot_name = state, camera, robot_name
        super().__init__(host, port, "world")

    def _serve(self, server: TcpServer, sock: socket.socket) -> None:
        serve_json_lines(server, sock, self.apply)

    def describe(self) -> dict:
        """The world's fixed parts (JSON-ready)."""
        world, _ = self.state.snapshot()
        gripper = GripperModel()
        return {"seed": world.seed, "robot": self.robot_name, "table_top_z_m": 0.0,
                "racks": [rack.describe() for rack in world.racks], "T_ee_cam_true": nested_list(world.T_ee_cam),
                "T_base_board_true": nested_list(world.T_base_board), "board_file": str(DEFAULT_BOARD_FILE.relative_to(REPO_ROOT)),
                "gripper": {"body_size_m": list(gripper.body_size_m), "finger_size_m": list(gripper.finger_size_m),
                            "opening_m": gripper.opening_m, "grasp_depth_m": gripper.grasp_depth_m}}

    def apply(self, request: dict) -> dict:
        """One control request."""
        query = request.get("query")
        if query == "world":
            return {"ok": True, "world": self.describe()}
        if query == "tubes":
            return {"ok": True, "tubes": self.state.tube_records()}
        if query == "held":
            return {"ok": True, "held": self.state.held()}
        if query == "physics":
            return {"ok": True, "physics": self.state.timing()}
        if query == "machine":
            return {"ok": True, "machine": machine_facts()}
        if query == "truth":
            last = self.camera.last
            if last is None:
                raise ValueError("no frame has been grabbed yet")
            number, frame = last
            truth = frame.truth
            return {"ok": True, "frame_number": number,
                    "arrays": {name: array_to_text(getattr(truth, name))
                               for name in ("depth", "mask", "normals", "outlines")}}
        if request.get("reset"):
            self.state.reset(int(request["seed"]))
            return {"ok": True, "seed": int(request["seed"])}
        raise ValueError(f"unknown world request {request!r}")
