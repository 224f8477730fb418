"""Client of the simulated cell's world control port (requests in docs/sim-cell.md)."""

from __future__ import annotations

import time

import numpy as np

from grasp.depth.frames import GroundTruth
from sim.cell.wire import array_from_text
from sim.cell.world_server import WORLD_PORT
from sim.ur_emulator.tcp_server import JsonLineClient


class WorldClient(JsonLineClient):
    """The world's truth and its reset; every call bounded by timeout_s (ValueError when refused)."""

    def __init__(self, host: str, port: int = WORLD_PORT, timeout_s: float = 5.0):
        super().__init__(host, port, timeout_s)

    def world(self) -> dict:
        """The fixed parts: seed, robot, racks and their slots, true camera mount and board pose, gripper sizes."""
        return self.request({"query": "world"})["world"]

    def tubes(self) -> list[dict]:
        """Every tube: id, true pose and top centre in the base frame, sizes, slot, tilt, held."""
        return self.request({"query": "tubes"})["tubes"]

    def tube(self, tube_id: str) -> dict:
        """One tube's record (KeyError when there is none)."""
        for record in self.tubes():
            if record["id"] == tube_id:
                return record
        raise KeyError(f"no tube {tube_id!r}")

    def held(self) -> str | None:
        """The id of the tube between the fingers, or None."""
        return self.request({"query": "held"})["held"]

    def physics(self) -> dict:
        """How the physics keeps up with the wall clock: simulated_s, wall_s, late_cycles, bodies_awake."""
        return self.request({"query": "physics"})["physics"]

    def machine(self) -> dict:
        """The machine the cell's physics runs on (sim.cell.machine.machine_facts of the cell process)."""
        return self.request({"query": "machine"})["machine"]

    def wait_held(self, tube_id: str | None, timeout_s: float = 2.0) -> bool:
        """Poll (bounded) until the held tube is tube_id (None: nothing held); True when it happened."""
        deadline = time.monotonic() + timeout_s
        while self.held() != tube_id:
            if time.monotonic() > deadline:
                return False
            time.sleep(0.02)
        return True

    def reset(self, seed: int) -> None:
        """A fresh world from seed."""
        self.request({"reset": True, "seed": int(seed)})

    def truth(self) -> tuple[int, GroundTruth]:
        """(frame number, ground truth) of the camera's last frame: opaque depth (m, NaN = none), transparent mask,
        ClearGrasp normals and outline labels."""
        reply = self.request({"query": "truth"})
        arrays = {name: array_from_text(text) for name, text in reply["arrays"].items()}
        return reply["frame_number"], GroundTruth(arrays["depth"], arrays["mask"].astype(bool),
                                                   arrays["normals"].astype(np.float32), arrays["outlines"])
