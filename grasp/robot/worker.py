"""The child process that holds the ur_rtde interfaces (their constructors can block forever holding the GIL).

The parent sends requests over a pipe and waits with a deadline; this process answers each one. A monitor
thread samples the receive interface every millisecond and records the first fault (protective or emergency
stop, lost connection, stopped program, stalled stream); moves and streams check it every cycle, stop sending
at once and answer with the fault. ur_rtde's own reconnect-and-reupload after a dropped connection is never
relied on: after a fault the link is dead and the parent reconnects. ur_rtde reconnects by itself inside a call
(and then re-sends it) and in its receive threads, after which isConnected() is true again; so a connection
counts as lost when a socket this process opened has closed, and a lost connection found while the caller may be
inside such a call ends this process (see serve).
"""

from __future__ import annotations

import os
import sys
import threading
import time
from contextlib import contextmanager

import numpy as np

from grasp.robot.clock import wait_until

STATE_VARIABLES = ["timestamp", "target_q", "actual_q", "actual_qd", "actual_TCP_pose", "robot_mode", "safety_mode",
                   "runtime_state", "robot_status_bits", "safety_status_bits", "actual_digital_output_bits",
                   "standard_analog_output0", "speed_scaling"]
PROTECTIVE_BIT, EMERGENCY_BIT, RUNTIME_PLAYING = 2, 7, 2
PROGRAM_STOP_GRACE_S = 0.1
STREAM_GRACE_S = 0.1  # after the stream timeout, a package arriving within this was late, not stalled
SAMPLE_SLACK_S = 0.005  # a gap between samples beyond this is time this process was not running
AT_REST_RAD_S, AT_REST_WAIT_S = 1e-3, 0.2  # after a move: the receive stream shows every joint slower than this
LOST_EXIT_CODE = 3  # the worker ended itself on a lost connection (see serve)
SOCKET_CHECK_S = 0.01  # how often the monitor checks that the link's own sockets are still open
# What boost.asio says (through ur_rtde's RuntimeError) when a command's socket closed under it: the connection
# dropped, and ur_rtde may already have reconnected by itself (its new socket cancels the old one's operations).
TRANSPORT_ERRORS = ("operation canceled", "operation aborted", "broken pipe", "connection reset", "end of file",
                    "bad file descriptor", "transport endpoint is not connected")


@contextmanager
def realtime_priority(priority: int):
    """Run the calling thread SCHED_FIFO at `priority` inside the block (no change when 0 or not permitted)."""
    if priority <= 0:
        yield
        return
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except PermissionError:
        yield
        return
    try:
        yield
    finally:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


def socket_inodes() -> frozenset:
    """The sockets this process holds open ('socket:[inode]' names; empty where /proc is absent)."""
    found = set()
    try:
        with os.scandir("/proc/self/fd") as entries:
            for entry in entries:
                try:
                    target = os.readlink(entry.path)
                except OSError:  # closed since the listing
                    continue
                if target.startswith("socket:"):
                    found.add(target)
    except OSError:
        return frozenset()
    return frozenset(found)


class Fault(Exception):
    """A fault seen by the worker: the error class name for the parent, a message, and the detection delay."""

    def __init__(self, kind: str, message: str, detected_after_s: float | None = None):
        super().__init__(message)
        self.kind, self.detected_after_s = kind, detected_after_s


class Monitor:
    """Samples the receive interface and the control connection; remembers the first fault and when it began.

    A stalled stream is judged only on time this process was running: the stream's silence (no new controller
    timestamp) is the wall time since the last new one minus every gap between samples beyond SAMPLE_SLACK_S
    (the process was not scheduled then, so packages may be waiting unread). When that silence passes the
    stream timeout, the connection and the stream are watched for STREAM_GRACE_S more: a closed connection is
    ConnectionLost, a package arriving is a late stream on a loaded machine (counted in `late_streams`, no
    fault), and only continued silence is StreamDelayed (so a real stall is reported after timeout + grace).
    """

    def __init__(self, receive, control, stream_timeout_s: float, on_lost=None):
        self.receive, self.control, self.stream_timeout_s = receive, control, stream_timeout_s
        self.on_lost = on_lost
        self.fault: Fault | None = None
        self.last_timestamp = receive.getTimestamp()
        self.last_change = self.last_sample = self.last_socket_check = time.perf_counter()
        self.sockets = socket_inodes()  # the link's connections, as ur_rtde opened them
        self.unscheduled_s = 0.0  # within the current silence: time this process was not running
        self.late_streams = 0
        self.stopping = threading.Event()
        self.sampling = threading.Event()
        self.sampling.set()
        self.lock = threading.Lock()
        self.thread = threading.Thread(target=self._run, name="monitor", daemon=True)
        self.thread.start()

    def _run(self) -> None:
        while not self.stopping.is_set():
            if self.sampling.is_set():
                fault = self.sample()
                self.stopping.wait(0.001)
            else:  # the caller samples; between its samples it may be inside a ur_rtde call for a long time
                now = time.perf_counter()
                fault = self._record(self._lost_connection()) if self._replaced(now) else None
                self.stopping.wait(SOCKET_CHECK_S)
            if fault is not None:
                if fault.kind == "ConnectionLost" and self.on_lost is not None:
                    self.on_lost(fault)
                return

    def _lost_connection(self) -> Fault:
        return Fault("ConnectionLost", "the RTDE connection to the controller closed and ur_rtde reconnected by "
                     "itself; this link is not trusted again")

    def _record(self, fault: Fault) -> Fault:
        """Record a fault unless one was recorded first; returns the recorded one."""
        with self.lock:
            self.fault = self.fault or fault
            return self.fault

    @contextmanager
    def by_caller(self):
        """Inside the block the caller samples every cycle itself; the thread only checks, every SOCKET_CHECK_S,
        that the link's sockets are the ones it opened (a cheap look at /proc, no ur_rtde call, so little GIL
        contention with the caller)."""
        self.sampling.clear()
        try:
            yield
        finally:
            self.sampling.set()

    def sample(self) -> Fault | None:
        """Check once; returns the recorded fault (the first one seen), if any."""
        with self.lock:
            if self.fault is None:
                self.fault = self._check(time.perf_counter())
            return self.fault

    def _connected(self) -> bool:
        return self.receive.isConnected() and self.control.isConnected()

    def _replaced(self, now: float) -> bool:
        """True when one of the sockets open at the start has closed (checked every SOCKET_CHECK_S): ur_rtde
        reconnects by itself after a dropped link, and once it has, isConnected() is true again although the
        script and the stream this link started are gone."""
        if now - self.last_socket_check < SOCKET_CHECK_S:
            return False
        self.last_socket_check = now
        return not self.sockets <= socket_inodes()

    def _drops_within(self, seconds: float, stream_resumed=lambda: False) -> bool | None:
        """True when the connection turns out closed within `seconds`: after a dropped link the stream stops,
        and ur_rtde's own reconnect stops the running script, before the receive side notices the closed
        socket; the cause is then the link, not the stream or the program. None as soon as
        `stream_resumed()` is true, else False."""
        deadline = time.perf_counter() + seconds
        while time.perf_counter() < deadline:
            if not self._connected():
                return True
            if stream_resumed():
                return None
            time.sleep(0.005)
        return not self._connected()

    def _check(self, now: float) -> Fault | None:
        r = self.receive
        lost = Fault("ConnectionLost", "the RTDE connection to the controller closed")
        if not self._connected():
            return lost
        if self._replaced(now):
            return self._lost_connection()
        bits = r.getSafetyStatusBits()
        if bits & (1 << EMERGENCY_BIT):
            return Fault("EmergencyStop", "the controller reports an emergency stop")
        if bits & (1 << PROTECTIVE_BIT):
            return Fault("ProtectiveStop", "the controller reports a protective stop")
        if r.getRuntimeState() != RUNTIME_PLAYING:
            if self._drops_within(PROGRAM_STOP_GRACE_S):
                return lost
            state = r.getRuntimeState()  # still not playing after the grace (not a stale first package)
            if state != RUNTIME_PLAYING:
                return Fault("ProgramStopped", f"the control program stopped (runtime state {state})")
        return self._check_stream(now, lost)

    def _check_stream(self, now: float, lost: Fault) -> Fault | None:
        timestamp = self.receive.getTimestamp()
        self.unscheduled_s += max(now - self.last_sample - SAMPLE_SLACK_S, 0.0)
        self.last_sample = now
        if timestamp != self.last_timestamp:
            self.last_timestamp, self.last_change, self.unscheduled_s = timestamp, now, 0.0
        elif now - self.last_change - self.unscheduled_s > self.stream_timeout_s:
            closed = self._drops_within(STREAM_GRACE_S, lambda: self.receive.getTimestamp() != self.last_timestamp)
            if closed:
                return lost  # the stream stopped because the connection closed
            if closed is None:
                self.late_streams += 1
                self.last_timestamp, self.unscheduled_s = self.receive.getTimestamp(), 0.0
                self.last_change = self.last_sample = time.perf_counter()
                return None
            silent = time.perf_counter() - self.last_change
            return Fault("StreamDelayed", f"no RTDE data package for {silent:.3f} s "
                         f"({silent - self.unscheduled_s:.3f} s of it with this process running)",
                         detected_after_s=silent)
        return None

    def raise_if_faulted(self) -> None:
        """Raise the recorded fault (checking once more first)."""
        fault = self.sample()
        if fault is not None:
            raise fault

    def stop(self) -> None:
        """Stop sampling."""
        self.stopping.set()
        self.thread.join(timeout=1.0)

    def classify(self, exc: RuntimeError) -> Fault:
        """The fault behind a ur_rtde call that raised: a fault the monitor sees at the same time; a command
        cancelled by a closed socket (TRANSPORT_ERRORS), or raised while the connection is found closed within
        PROGRAM_STOP_GRACE_S, is a lost connection even when ur_rtde has reconnected since; otherwise a command
        failure. A lost connection is recorded as this link's fault, like one the monitor found."""
        fault = self.sample()
        if fault is not None:
            return fault
        message = str(exc)
        if any(text in message.lower() for text in TRANSPORT_ERRORS) or self._drops_within(PROGRAM_STOP_GRACE_S):
            return self._record(Fault("ConnectionLost", f"a command was cancelled by the dropped connection "
                                      f"({message}); ur_rtde may have reconnected by itself, but this link is not "
                                      "trusted again"))
        return Fault("CommandFailed", message)


class RobotSession:
    """The ur_rtde interfaces of one connection and the operations the parent may request."""

    def __init__(self, host: str, stream_timeout_s: float, on_lost=None):
        import rtde_control
        import rtde_receive

        self.host = host
        self.receive = rtde_receive.RTDEReceiveInterface(host, -1.0, STATE_VARIABLES)
        self.control = rtde_control.RTDEControlInterface(host)
        self.io = None
        self.tcp_offset = self.control.getTCPOffset()
        self.monitor = Monitor(self.receive, self.control, stream_timeout_s, on_lost)

    def _checked(self, ok: bool, what: str):
        self.monitor.raise_if_faulted()
        if not ok:
            raise Fault("CommandFailed", f"the controller did not carry out {what}")

    def state(self) -> dict:
        """The streamed state (SI units) plus the TCP offset; raises a recorded fault first."""
        r = self.receive
        self.monitor.raise_if_faulted()
        return {
            "timestamp_s": r.getTimestamp(), "q_rad": r.getActualQ(), "target_q_rad": r.getTargetQ(),
            "qd_rad_s": r.getActualQd(), "tcp_pose": r.getActualTCPPose(), "robot_mode": r.getRobotMode(),
            "safety_mode": r.getSafetyMode(), "runtime_state": r.getRuntimeState(),
            "robot_status_bits": r.getRobotStatus(), "safety_status_bits": r.getSafetyStatusBits(),
            "digital_output_bits": r.getActualDigitalOutputBits(),
            "analog_output_0": r.getStandardAnalogOutput0(), "speed_scaling": r.getSpeedScaling(),
            "tcp_offset": list(self.tcp_offset),
        }

    def set_tcp(self, pose) -> dict:
        """setTcp: the TCP offset from the flange [x, y, z, rx, ry, rz] (m, rad)."""
        self._checked(self.control.setTcp(list(pose)), "setTcp")
        self.tcp_offset = list(pose)
        return {}

    def set_payload(self, mass_kg: float, cog_m) -> dict:
        """setPayload: mass (kg) and centre of gravity in the flange frame (m)."""
        self._checked(self.control.setPayload(mass_kg, list(cog_m)), "setPayload")
        return {}

    def _wait_async(self, what: str, timeout_s: float) -> float:
        """Poll an async move every millisecond until it finishes; on a fault stop sending and raise it."""
        started = time.perf_counter()
        deadline = started + timeout_s
        while True:
            fault = self.monitor.sample()
            if fault is not None:
                self._stop_after_fault(fault)
                raise fault
            if not self.control.getAsyncOperationProgressEx().isAsyncOperationRunning():
                self._wait_at_rest()
                return time.perf_counter() - started
            if time.perf_counter() > deadline:
                self.control.stopJ(2.0, False)
                raise Fault("CommandFailed", f"{what} did not finish within {timeout_s:g} s")
            time.sleep(0.001)

    def _wait_at_rest(self) -> None:
        """After the controller reported a move finished, wait (at most AT_REST_WAIT_S) until the receive
        stream shows the joints at rest too: ur_rtde's receive and control interfaces read separate streams in
        separate threads, and on a loaded machine the receive side can be packages behind, so the q a move
        returns and the next state() would still be on the way."""
        deadline = time.perf_counter() + AT_REST_WAIT_S
        while np.abs(self.receive.getActualQd()).max() > AT_REST_RAD_S and time.perf_counter() < deadline:
            time.sleep(0.001)

    def _stop_after_fault(self, fault: Fault) -> None:
        """After a safety or program fault nothing can be commanded; after a stalled stream ask for a stop
        from a helper thread (ur_rtde waits for the controller's answer), without waiting for it."""
        if fault.kind == "StreamDelayed":
            threading.Thread(target=self.control.stopJ, args=(2.0, True), daemon=True).start()

    def move_j(self, q, speed: float, acceleration: float, timeout_s: float) -> dict:
        """moveJ to q (rad); returns the duration (s), the final q and the connection's count of late streams
        (see Monitor)."""
        self.monitor.raise_if_faulted()
        self._checked(self.control.moveJ(list(q), speed, acceleration, True), "moveJ")
        duration = self._wait_async("moveJ", timeout_s)
        self.monitor.raise_if_faulted()
        return {"duration_s": duration, "q_rad": self.receive.getActualQ(), "late_streams": self.monitor.late_streams}

    def move_l(self, pose, speed: float, acceleration: float, timeout_s: float) -> dict:
        """moveL to a TCP pose [x, y, z, rx, ry, rz] (m, rad)."""
        self.monitor.raise_if_faulted()
        self._checked(self.control.moveL(list(pose), speed, acceleration, True), "moveL")
        duration = self._wait_async("moveL", timeout_s)
        self.monitor.raise_if_faulted()
        return {"duration_s": duration, "tcp_pose": self.receive.getActualTCPPose(),
                "late_streams": self.monitor.late_streams}

    def move_j_blocking(self, q, speed: float, acceleration: float) -> dict:
        """A plain synchronous ur_rtde moveJ (the bench's reference for the round-trip latency)."""
        started = time.perf_counter()
        self._checked(self.control.moveJ(list(q), speed, acceleration, False), "moveJ")
        return {"duration_s": time.perf_counter() - started}

    def servo_stream(self, q_samples, dt_s: float, lookahead_s: float, gain: float, deceleration: float,
                     rt_priority: int = 0) -> dict:
        """Send one servoJ per cycle on an absolute schedule (sleep, then spin the last 0.3 ms), phased half a
        period after the controller's data packages.

        With rt_priority > 0 the streaming thread runs SCHED_FIFO at that priority for the stream (needs the
        privilege; silently unchanged without it). Returns each send's lateness against its deadline (s). On a
        fault the stream stops at once (the controller holds the last target) and the fault is raised.
        """
        with realtime_priority(rt_priority), self.monitor.by_caller():
            return self._servo_stream(q_samples, dt_s, lookahead_s, gain, deceleration)

    def _controller_phase(self, dt_s: float) -> float:
        """Local time (perf_counter) half a period after a fresh data package: sends scheduled at this phase
        land mid-cycle, so send jitter below half a period never gives the controller two targets, or none,
        in one cycle."""
        first = self.receive.getTimestamp()
        deadline = time.perf_counter() + 5 * dt_s
        while self.receive.getTimestamp() == first and time.perf_counter() < deadline:
            time.sleep(0.0001)
        return time.perf_counter() + 0.5 * dt_s

    def _servo_stream(self, q_samples, dt_s: float, lookahead_s: float, gain: float, deceleration: float) -> dict:
        control = self.control
        lateness = np.empty(len(q_samples))
        start = self._controller_phase(dt_s) + dt_s
        for index, q in enumerate(q_samples):
            deadline = start + index * dt_s
            wait_until(deadline)
            fault = self.monitor.sample()
            if fault is not None:
                raise fault
            control.servoJ(q, 0.0, 0.0, dt_s, lookahead_s, gain)
            lateness[index] = time.perf_counter() - deadline
        self._checked(control.servoStop(deceleration), "servoStop")
        return {"lateness_s": lateness.tolist(), "q_rad": self.receive.getActualQ()}

    def stop(self, deceleration: float) -> dict:
        """stopJ (synchronous; it returns nothing in ur_rtde 1.6): decelerate to rest."""
        self.control.stopJ(deceleration, False)
        self.monitor.raise_if_faulted()
        return {}

    def io_call(self, method: str, args: list) -> dict:
        """One RTDEIOInterface call (the interface is built on first use)."""
        if self.io is None:
            import rtde_io

            self.io = rtde_io.RTDEIOInterface(self.host)
        self._checked(getattr(self.io, method)(*args), method)
        return {}

    def forward_kinematics(self) -> dict:
        """The controller's own FK of the current q with the active TCP (getForwardKinematics())."""
        return {"tcp_pose": self.control.getForwardKinematics()}

    def close(self) -> None:
        """Stop the control script and disconnect everything."""
        self.monitor.stop()
        if self.monitor.fault is None:
            self.control.stopScript()
        for interface in (self.io, self.control, self.receive):
            if interface is not None:
                interface.disconnect()


def _fault_reply(fault: Fault) -> dict:
    return {"ok": False, "kind": fault.kind, "message": str(fault), "detected_after_s": fault.detected_after_s}


def serve(connection, host: str, stream_timeout_s: float) -> None:
    """Worker main: say it runs, connect, then answer requests until `close` or the pipe ends.

    When the monitor's thread finds the connection lost, the main thread may be inside a ur_rtde call that
    ur_rtde retries on a connection it opens by itself (and would move the arm again): the monitor then answers
    with the fault and ends this process, which closes every socket, so that nothing more reaches the controller.
    """
    sys.setswitchinterval(0.0005)
    sending = threading.Lock()

    def send(message: dict) -> None:
        with sending:
            connection.send(message)

    def end_on_lost(fault: Fault) -> None:
        try:
            send(_fault_reply(fault))
        finally:
            os._exit(LOST_EXIT_CODE)

    send({"alive": True})  # the parent's handshake deadline starts here, not at the process spawn
    try:
        session = RobotSession(host, stream_timeout_s, end_on_lost)
    except Exception as exc:  # ur_rtde raises RuntimeError with its own message
        send({"ok": False, "kind": "ConnectFailed", "message": f"ur_rtde could not connect: {exc}"})
        return
    send({"ok": True, "result": {}})
    operations = {"state": session.state, "move_j": session.move_j, "move_l": session.move_l,
                  "move_j_blocking": session.move_j_blocking, "servo_stream": session.servo_stream,
                  "stop": session.stop, "io_call": session.io_call, "set_tcp": session.set_tcp,
                  "set_payload": session.set_payload, "forward_kinematics": session.forward_kinematics}
    while True:
        try:
            request = connection.recv()
        except EOFError:
            break
        if request["op"] == "close":
            session.close()
            send({"ok": True, "result": {}})
            break
        try:
            reply = {"ok": True, "result": operations[request["op"]](**request.get("args", {}))}
        except (Fault, RuntimeError) as exc:  # ur_rtde raises RuntimeError; classify() names the fault behind it
            reply = _fault_reply(exc if isinstance(exc, Fault) else session.monitor.classify(exc))
        try:
            send(reply)
        except (BrokenPipeError, ConnectionResetError):  # the parent is gone: nobody is left to answer
            break
