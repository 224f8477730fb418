"""A small threaded TCP server: one accept loop, one thread per connection, every blocking call with a timeout.

Each emulator port (RTDE, dashboard, script, fault control) is one of these with its own connection handler.
"""

from __future__ import annotations

import json
import socket
import threading

POLL_S = 0.05
SEND_TIMEOUT_S = 10.0


class TcpServer:
    """Listens on (host, port) and runs `handler(server, sock)` in a thread per accepted connection.

    `on_close(sock)`, when given, runs as soon as a connection is closed from either side.
    """

    def __init__(self, host: str, port: int, handler, name: str, on_close=None):
        self.host, self.port, self.handler, self.name, self.on_close = host, port, handler, name, on_close
        self.stopping = threading.Event()
        self.connections: set[socket.socket] = set()
        self.lock = threading.Lock()
        self.listener = socket.create_server((host, port), reuse_port=False, backlog=16)
        self.listener.settimeout(POLL_S)
        self.thread = threading.Thread(target=self._accept_loop, name=f"{name}-accept", daemon=True)

    def start(self) -> "TcpServer":
        """Start accepting."""
        self.thread.start()
        return self

    def _accept_loop(self) -> None:
        while not self.stopping.is_set():
            try:
                sock, _ = self.listener.accept()
            except (socket.timeout, OSError):
                continue
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            sock.settimeout(POLL_S)
            with self.lock:
                self.connections.add(sock)
            threading.Thread(target=self._serve, args=(sock,), name=f"{self.name}-conn", daemon=True).start()

    def _serve(self, sock: socket.socket) -> None:
        try:
            self.handler(self, sock)
        except (OSError, ConnectionError):
            pass
        finally:
            self.forget(sock)

    def forget(self, sock: socket.socket) -> None:
        """Close one connection and stop tracking it."""
        with self.lock:
            known = sock in self.connections
            self.connections.discard(sock)
        if known and self.on_close is not None:
            self.on_close(sock)
        try:
            sock.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        sock.close()

    def drop_all(self) -> int:
        """Close every open connection (the listener stays up); returns how many were closed."""
        with self.lock:
            open_connections = list(self.connections)
        for sock in open_connections:
            self.forget(sock)
        return len(open_connections)

    def stop(self) -> None:
        """Stop accepting, close the listener and every connection."""
        self.stopping.set()
        self.listener.close()
        self.drop_all()
        self.thread.join(timeout=2 * POLL_S + 1)


def read_chunks(server: TcpServer, sock: socket.socket, size: int = 65536):
    """Yield the bytes a connection sends, as they arrive, until it closes or the server stops."""
    while not server.stopping.is_set():
        try:
            chunk = sock.recv(size)
        except socket.timeout:
            continue
        if not chunk:
            return
        yield chunk


def read_lines(server: TcpServer, sock: socket.socket):
    """Yield text lines (without the newline) from a connection until it closes or the server stops."""
    buffer = b""
    for chunk in read_chunks(server, sock):
        buffer += chunk
        while b"\n" in buffer:
            line, buffer = buffer.split(b"\n", 1)
            yield line.decode("utf-8", "replace").rstrip("\r")


class SocketClient:
    """A client over one connected socket `self.sock` (set by the subclass); usable in a `with` block that closes it."""

    sock: socket.socket

    def close(self) -> None:
        """Close the connection (twice is fine)."""
        self.sock.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class JsonLineClient(SocketClient):
    """Client of a JSON-lines control port (one request line, one reply line); every call bounded by `timeout_s`."""

    def __init__(self, host: str, port: int, timeout_s: float = 2.0):
        self.sock = socket.create_connection((host, port), timeout=timeout_s)
        self.sock.settimeout(timeout_s)
        self.buffer = b""

    def request(self, message: dict) -> dict:
        """Send one request; returns the reply, ValueError when the server refused it."""
        self.sock.sendall((json.dumps(message) + "\n").encode())
        while b"\n" not in self.buffer:
            chunk = self.sock.recv(65536)
            if not chunk:
                raise ConnectionError("the control port closed")
            self.buffer += chunk
        line, self.buffer = self.buffer.split(b"\n", 1)
        reply = json.loads(line)
        if not reply.get("ok"):
            raise ValueError(reply.get("error", "request refused"))
        return reply


def serve_json_lines(server: TcpServer, sock: socket.socket, apply) -> None:
    """Answer JSON-lines requests with `apply(request) -> reply dict` until the connection closes."""
    for line in read_lines(server, sock):
        if not line.strip():
            continue
        try:
            reply = apply(json.loads(line))
        except (ValueError, KeyError, TypeError) as exc:
            reply = {"ok": False, "error": str(exc)}
        except Exception as exc:  # noqa: BLE001 - a fault of the server's own: answered, so the client sees it
            reply = {"ok": False,
                     "error": f"internal error of the {server.name} port: {exc.__class__.__name__}: {exc}"}
        send_reply(sock, (json.dumps(reply) + "\n").encode())


def send_reply(sock: socket.socket, data: bytes) -> None:
    """Send a whole reply within SEND_TIMEOUT_S: the connection's POLL_S timeout is for polling reads, and a reply of
    megabytes (a frame's ground truth) to a client slowed by a loaded machine needs longer than that."""
    sock.settimeout(SEND_TIMEOUT_S)
    try:
        sock.sendall(data)
    finally:
        sock.settimeout(POLL_S)


class TcpService:
    """A protocol served on one port: subclasses implement `_serve(server, sock)` for each connection."""

    def __init__(self, host: str, port: int, name: str, on_close=None):
        self.server = TcpServer(host, port, self._serve, name, on_close=on_close)

    def start(self):
        """Start listening; returns self."""
        self.server.start()
        return self

    def stop(self) -> None:
        """Close the port and its connections."""
        self.server.stop()
