"""The cell's camera port: each `grab` renders the world from the arm's current flange pose through the camera's
true mount and sends colour, raw depth, K and the time (protocol in docs/sim-cell.md)."""

from __future__ import annotations

import json
import socket
import threading
import time

import numpy as np

from calib.transforms import nested_list
from sim.cell.render import CellFrame, render_frame
from sim.cell.wire import pack_arrays
from sim.tube_scenes import camera_intrinsics
from sim.ur_emulator.tcp_server import TcpServer, TcpService, read_lines, send_reply

CAMERA_PORT = 50100
DEFAULT_SIZE_PX = (640, 480)


class CameraServer(TcpService):
    """Renders on request; keeps the last frame's ground truth for the world's control port."""

    def __init__(self, host: str, state, joints, arm, seed: int, port: int = CAMERA_PORT):
        self.state, self.joints, self.arm = state, joints, arm
        self.rng = np.random.default_rng([seed, 50100])
        self.render_lock = threading.Lock()
        self.frame_number = 0
        self.last: tuple[int, CellFrame] | None = None
        super().__init__(host, port, "camera")

    def grab(self, size_px=DEFAULT_SIZE_PX, photoreal_spp: int = 0) -> tuple[dict, dict]:
        """Render one frame now (path-traced colour when photoreal_spp > 0): (header, arrays) as sent on the wire."""
        width, height = (int(v) for v in size_px)
        if not (16 <= width <= 1920 and 16 <= height <= 1080):
            raise ValueError(f"frame size {width}x{height} out of range")
        intrinsics = camera_intrinsics((width, height))
        with self.render_lock:
            sample = self.joints.latest(timeout_s=2.0)
            world, tube_poses = self.state.snapshot()
            T_base_cam = self.arm.flange_pose(sample.q) @ world.T_ee_cam
            frame = render_frame(world, tube_poses, T_base_cam, intrinsics, self.rng, photoreal_spp)
            self.frame_number += 1
            self.last = (self.frame_number, frame)
            number = self.frame_number
        K = [[intrinsics.fx, 0.0, intrinsics.cx], [0.0, intrinsics.fy, intrinsics.cy], [0.0, 0.0, 1.0]]
        header = {"ok": True, "frame_number": number, "timestamp_s": sample.wall_time_s, "K": K, "dist": [0.0] * 5,
                  "info": {"q_rad": sample.q.tolist(), "robot_timestamp_s": sample.robot_timestamp_s,
                           "T_base_cam_true": nested_list(T_base_cam), "rendered_at_s": time.time()}}
        return header, {"rgb": frame.rgb, "depth_m": frame.depth_m}

    def _serve(self, server: TcpServer, sock: socket.socket) -> None:
        for line in read_lines(server, sock):
            if not line.strip():
                continue
            try:
                request = json.loads(line)
                if not request.get("grab"):
                    raise ValueError(f"unknown camera request {request!r}")
                photoreal_spp = int(request.get("photoreal_spp", 0))
                if not 0 <= photoreal_spp <= 1024:
                    raise ValueError(f"photoreal_spp {photoreal_spp} out of range 0-1024")
                header, arrays = self.grab((request.get("width", DEFAULT_SIZE_PX[0]),
                                            request.get("height", DEFAULT_SIZE_PX[1])), photoreal_spp)
                payload = pack_arrays(header, arrays)
            except (ValueError, TypeError, TimeoutError) as exc:
                payload = (json.dumps({"ok": False, "error": str(exc)}) + "\n").encode()
            send_reply(sock, payload)
