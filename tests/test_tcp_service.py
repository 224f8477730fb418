"""The JSON-lines ports of the emulators and the cell: a reply of megabytes reaches a client that is slow to read
(the oracle's ground truth on a loaded machine), and a reply that cannot be sent in time ends the connection."""

from __future__ import annotations

import json
import socket
import time

import pytest

from sim.ur_emulator import tcp_server
from sim.ur_emulator.tcp_server import TcpServer, TcpService, serve_json_lines

HOST = "127.0.0.232"
PAYLOAD_CHARS = 16_000_000


class BigReplies(TcpService):
    """Answers every request with a reply of PAYLOAD_CHARS characters."""

    def __init__(self, port: int):
        super().__init__(HOST, port, "big")

    def _serve(self, server: TcpServer, sock: socket.socket) -> None:
        serve_json_lines(server, sock, lambda request: {"ok": True, "data": "x" * PAYLOAD_CHARS})


def slow_request(port: int, pause_s: float) -> bytes:
    """Send one request, wait pause_s before reading, then read until the reply's newline or the close."""
    with socket.create_connection((HOST, port), timeout=5.0) as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 65536)
        sock.sendall(b'{"query": "big"}\n')
        time.sleep(pause_s)
        received = bytearray()
        deadline = time.monotonic() + 20.0
        while not received.endswith(b"\n") and time.monotonic() < deadline:
            chunk = sock.recv(1 << 20)
            if not chunk:
                break
            received += chunk
        return bytes(received)


@pytest.mark.parametrize("send_timeout_s, whole", [(tcp_server.SEND_TIMEOUT_S, True), (tcp_server.POLL_S, False)])
def test_a_big_reply_reaches_a_slow_reader_within_the_send_timeout(monkeypatch, send_timeout_s, whole):
    monkeypatch.setattr(tcp_server, "SEND_TIMEOUT_S", send_timeout_s)
    service = BigReplies(50990 + int(whole)).start()
    try:
        reply = slow_request(50990 + int(whole), pause_s=0.5)
    finally:
        service.stop()
    if whole:
        assert json.loads(reply)["ok"] and len(reply) > PAYLOAD_CHARS
    else:  # the poll timeout alone (the bug): the server gives up mid-reply and closes the connection
        assert not reply.endswith(b"\n")
