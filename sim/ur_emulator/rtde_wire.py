"""RTDE packet framing (port 30004): a big-endian header `>HB` (total size including the header, packet type).

Only framing lives here; what each packet means is handled by the RTDE session.
"""

from __future__ import annotations

import socket
import struct
import time

HEADER = struct.Struct(">HB")

REQUEST_PROTOCOL_VERSION = ord("V")
GET_URCONTROL_VERSION = ord("v")
TEXT_MESSAGE = ord("M")
DATA_PACKAGE = ord("U")
SETUP_OUTPUTS = ord("O")
SETUP_INPUTS = ord("I")
START = ord("S")
PAUSE = ord("P")


class PeerClosed(Exception):
    """The client closed its side of the connection."""


def pack_packet(packet_type: int, payload: bytes = b"") -> bytes:
    """One framed packet: header plus payload."""
    return HEADER.pack(HEADER.size + len(payload), packet_type) + payload


def receive_exactly(sock: socket.socket, count: int, started: bool = False, stall_limit_s: float = 5.0) -> bytes:
    """Read exactly `count` bytes; PeerClosed on EOF or on a packet stalled for `stall_limit_s` seconds.

    A socket timeout before the first byte of a packet propagates (the caller's poll); once a packet has
    started (`started`, or some bytes read), timeouts only wait for the rest.
    """
    chunks, remaining, deadline = [], count, None
    while remaining:
        try:
            chunk = sock.recv(remaining)
        except socket.timeout:
            if not started and remaining == count:
                raise
            deadline = deadline or time.monotonic() + stall_limit_s
            if time.monotonic() > deadline:
                raise PeerClosed() from None
            continue
        if not chunk:
            raise PeerClosed()
        chunks.append(chunk)
        remaining -= len(chunk)
    return b"".join(chunks)


def receive_packet(sock: socket.socket) -> tuple[int, bytes]:
    """Read one packet; returns (packet type, payload)."""
    size, packet_type = HEADER.unpack(receive_exactly(sock, HEADER.size))
    if size < HEADER.size:
        raise PeerClosed()
    return packet_type, receive_exactly(sock, size - HEADER.size, started=True)
