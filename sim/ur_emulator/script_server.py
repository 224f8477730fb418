"""The script port (30003): receives URScript text and runs the programs the emulator understands.

A program is a top-level `def NAME():` block closed by an `end` line at column 0. `rtde_control` (ur_rtde's
control script) starts the emulated control program; its `exec_move_path` function carries the waypoints of a
path command. Other programs are recorded but not executed.
"""

from __future__ import annotations

import re
import socket

from sim.ur_emulator.tcp_server import TcpServer, TcpService, read_chunks

PROGRAM_START = re.compile(r"^def (\w+)\(\):\s*$")


def split_programs(text: str) -> tuple[list[tuple[str, str]], str]:
    """Complete (name, program text) pairs found in `text`, and the unfinished rest."""
    programs, current, name = [], [], None
    lines = text.split("\n")
    rest_start = 0
    for index, line in enumerate(lines[:-1]):
        if name is None:
            match = PROGRAM_START.match(line)
            if match:
                name, current = match.group(1), [line]
            else:
                rest_start = index + 1
            continue
        current.append(line)
        if line.rstrip() == "end":
            programs.append((name, "\n".join(current) + "\n"))
            name, current = None, []
            rest_start = index + 1
    return programs, "\n".join(lines[rest_start:])


class ScriptService(TcpService):
    """Accepts script connections and hands complete programs to `on_program(name, text)`."""

    def __init__(self, host: str, on_program, port: int = 30003):
        self.on_program = on_program
        self.received: list[str] = []
        super().__init__(host, port, "script")

    def _serve(self, server: TcpServer, sock: socket.socket) -> None:
        pending = ""
        for chunk in read_chunks(server, sock):
            pending += chunk.decode("utf-8", "replace")
            programs, pending = split_programs(pending)
            for name, text in programs:
                self.received.append(name)
                self.on_program(name, text)
