"""The dashboard server (port 29999): a line protocol, one answer line per command line.

It answers what ur_rtde and an operator use: version and serial queries, remote-control check, modes, program
state, stop/play/pause, power and brake commands, protective-stop unlock and popups.
"""

from __future__ import annotations

import socket

from sim.ur_emulator import controller as codes
from sim.ur_emulator.tcp_server import TcpServer, TcpService, read_lines

BANNER = "Connected: Universal Robots Dashboard Server"
ROBOT_MODE_NAMES = {codes.ROBOT_MODE_POWER_OFF: "POWER_OFF", codes.ROBOT_MODE_IDLE: "IDLE",
                    codes.ROBOT_MODE_RUNNING: "RUNNING"}
SAFETY_MODE_NAMES = {codes.SAFETY_MODE_NORMAL: "NORMAL", codes.SAFETY_MODE_PROTECTIVE_STOP: "PROTECTIVE_STOP",
                     codes.SAFETY_MODE_ROBOT_EMERGENCY_STOP: "ROBOT_EMERGENCY_STOP"}
RUNTIME_NAMES = {codes.RUNTIME_STOPPED: "STOPPED", codes.RUNTIME_PLAYING: "PLAYING", codes.RUNTIME_PAUSED: "PAUSED"}


class DashboardService(TcpService):
    """Serves dashboard connections against a controller."""

    def __init__(self, host: str, controller, port: int = 29999):
        self.controller = controller
        super().__init__(host, port, "dashboard")

    def _serve(self, server: TcpServer, sock: socket.socket) -> None:
        sock.sendall((BANNER + "\n").encode())
        for line in read_lines(server, sock):
            answer = self.answer(line.strip())
            sock.sendall((answer + "\n").encode())
            if answer == "Disconnected":
                return

    def answer(self, command: str) -> str:
        """The answer line to one dashboard command."""
        c = self.controller
        key = command.lower()
        e_series = c.profile.version[0] >= 5
        with c.lock:
            program_name = "rtde_control" if c.program is not None else "<unnamed>"
            simple = {
                "polyscopeversion": c.profile.polyscope_version,
                "get serial number": c.profile.serial_number,
                "get robot model": c.arm.name.rstrip("e"),
                "robotmode": f"Robotmode: {ROBOT_MODE_NAMES.get(c.robot_mode, 'RUNNING')}",
                "safetymode": f"Safetymode: {SAFETY_MODE_NAMES.get(c.safety_mode, 'FAULT')}",
                "safetystatus": f"Safetystatus: {SAFETY_MODE_NAMES.get(c.safety_mode, 'FAULT')}",
                "programstate": f"{RUNTIME_NAMES.get(c.runtime_state, 'STOPPED')} {program_name}",
                "running": f"Program running: {str(c.runtime_state == codes.RUNTIME_PLAYING).lower()}",
                "get loaded program": f"Loaded program: {program_name}",
                "close popup": "closing popup",
                "close safety popup": "closing safety popup",
                "quit": "Disconnected",
            }
            if e_series:
                simple["is in remote control"] = "true"
                simple["get operational mode"] = "NONE"
            if key in simple:
                return simple[key]
            if key == "stop":
                c.stop_program()
                return "Stopped"
            if key == "pause":
                if c.runtime_state == codes.RUNTIME_PLAYING:
                    c.halt()
                    c.runtime_state = codes.RUNTIME_PAUSED
                return "Pausing program"
            if key == "play":
                if c.program is None:
                    return "Failed to execute: play"
                if c.safety_mode == codes.SAFETY_MODE_NORMAL:
                    c.runtime_state = codes.RUNTIME_PLAYING
                return "Starting program"
            if key == "unlock protective stop":
                if c.safety_mode == codes.SAFETY_MODE_PROTECTIVE_STOP:
                    c.safety_mode = codes.SAFETY_MODE_NORMAL
                    c.safety_bits = 1 << codes.SAFETY_BIT_NORMAL
                return "Protective stop releasing"
            if key == "brake release":
                if c.robot_mode == codes.ROBOT_MODE_IDLE:
                    c.robot_mode = codes.ROBOT_MODE_RUNNING
                return "Brake releasing"
            if key == "power on":
                if c.safety_mode == codes.SAFETY_MODE_NORMAL:
                    c.robot_mode = codes.ROBOT_MODE_IDLE
                return "Powering on"
            if key == "power off":
                c.stop_program()
                c.robot_mode = codes.ROBOT_MODE_POWER_OFF
                return "Powering off"
            if key.startswith("popup "):
                return "showing popup"
        return f"could not understand: '{command}'"
