"""The agent's MAVLink link to an autopilot (PX4/ArduPilot style, or :class:`edge.sim.vehicle.SimVehicle`).

This is the code that would fly a real vehicle: it listens for the autopilot (``udpin:HOST:PORT``, the ground
station convention: the autopilot streams to that port and commands go back to where it speaks from), reads
in its own threads (:class:`MavlinkReader`: a UDP burst beyond the socket buffer would be dropped), keeps the latest
HEARTBEAT / LOCAL_POSITION_NED / ATTITUDE, and sends COMMAND_LONG (arm, takeoff, land) and
SET_POSITION_TARGET_LOCAL_NED (position + velocity + yaw).

Frames: MAVLink's local frame is NED (x north, y east, z down, yaw clockwise from north); ExploreGS works in
ENU-style world axes (x east, y north, z up, yaw counter-clockwise from +x). :func:`enu_to_ned` and
:func:`yaw_enu_to_ned` are the conversions (each is its own inverse).
"""

from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from shared.errors import InputError

os.environ.setdefault("MAVLINK20", "1")

MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_NAV_LAND = 21
MAV_FRAME_LOCAL_NED = 1
# use position, velocity and yaw; ignore acceleration and yaw rate
TYPE_MASK_POS_VEL_YAW = (1 << 6) | (1 << 7) | (1 << 8) | (1 << 11)


def enu_to_ned(v: np.ndarray) -> np.ndarray:
    """ENU (x east, y north, z up) vector to NED (and back: the map is its own inverse)."""
    v = np.asarray(v, dtype=np.float64)
    return np.array([v[1], v[0], -v[2]])


ned_to_enu = enu_to_ned


def yaw_enu_to_ned(yaw: float) -> float:
    """Yaw CCW from east to yaw CW from north (its own inverse), wrapped to (-pi, pi]."""
    y = np.pi / 2 - float(yaw)
    return float((y + np.pi) % (2 * np.pi) - np.pi)


yaw_ned_to_enu = yaw_enu_to_ned


@dataclass
class VehicleState:
    """The latest telemetry, in ENU world axes."""

    time_boot_ms: int = -1
    position: np.ndarray = field(default_factory=lambda: np.zeros(3))
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    yaw: float = 0.0
    armed: bool = False
    custom_mode: int = 0
    system_status: int = 0
    statustext: list[str] = field(default_factory=list)


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that nothing is bound to right now."""
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


RCVBUF_BYTES = 4 * 1024 * 1024


class MavlinkReader:
    """Reads a pymavlink UDP connection in two threads: one only drains the socket into a queue (it never
    parses, so a burst does not overflow the socket buffer, which is also enlarged), one parses and calls
    ``handler(msg)`` for every message."""

    def __init__(self, conn, handler, name: str = "mavlink"):
        import queue
        import socket

        self.conn = conn
        self.handler = handler
        self._q: queue.Queue = queue.Queue()
        self._stop = threading.Event()
        sock = conn.port
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF_BYTES)
        except OSError:
            pass
        self.n_datagrams = 0
        self._threads = [threading.Thread(target=self._drain, name=f"{name}-socket", daemon=True),
                         threading.Thread(target=self._parse, name=f"{name}-parse", daemon=True)]
        for t in self._threads:
            t.start()

    def _drain(self) -> None:
        import select

        sock = self.conn.port
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([sock], [], [], 0.05)
            except (OSError, ValueError):
                return
            if not ready:
                continue
            while True:
                try:
                    data, addr = sock.recvfrom(65535)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:
                    if self._stop.is_set():
                        return
                    break
                self.n_datagrams += 1
                self._q.put((data, addr))

    def _parse(self) -> None:
        import queue

        conn = self.conn
        while not self._stop.is_set():
            try:
                data, addr = self._q.get(timeout=0.05)
            except queue.Empty:
                continue
            if getattr(conn, "udp_server", False):  # udpin: reply to whoever speaks (as pymavlink does)
                conn.clients.add(addr)
                conn.clients_last_alive[addr] = time.time()
            try:
                msgs = conn.mav.parse_buffer(data) or []
            except Exception:  # noqa: BLE001 - a malformed datagram is dropped, the link goes on
                continue
            for m in msgs:
                if m.get_type() != "BAD_DATA":
                    self.handler(m)

    def close(self) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(timeout=1.0)


class AutopilotLink:
    """MAVLink over UDP to one autopilot; telemetry is read in a background thread."""

    def __init__(self, url: str = "udpin:127.0.0.1:14550", source_system: int = 255, source_component: int = 190):
        from pymavlink import mavutil

        self.url = url
        try:
            self.conn = mavutil.mavlink_connection(url, source_system=source_system,
                                                   source_component=source_component)
        except OSError as e:
            raise InputError(f"cannot open MAVLink link {url}: {e}") from e
        self.state = VehicleState()
        self.target_system = 1
        self.target_component = 1
        self.n_setpoints_sent = 0
        self.acks: dict[int, int] = {}
        self.messages_received = 0
        self._lock = threading.Lock()
        self._send_lock = threading.Lock()
        self._cond = threading.Condition(self._lock)
        self._heartbeat = threading.Event()
        self._reader = MavlinkReader(self.conn, self._handle, "agent")

    # ------------------------------------------------------------------ reading
    def _handle(self, msg) -> None:
        t = msg.get_type()
        with self._cond:
            self.messages_received += 1
            s = self.state
            if t == "HEARTBEAT":
                if msg.get_srcComponent() != 190:
                    self.target_system = msg.get_srcSystem()
                    self.target_component = msg.get_srcComponent()
                    s.armed = bool(msg.base_mode & 128)
                    s.custom_mode = int(msg.custom_mode)
                    s.system_status = int(msg.system_status)
                    self._heartbeat.set()
            elif t == "LOCAL_POSITION_NED":
                s.position = ned_to_enu([msg.x, msg.y, msg.z])
                s.velocity = ned_to_enu([msg.vx, msg.vy, msg.vz])
                s.time_boot_ms = int(msg.time_boot_ms)
            elif t == "ATTITUDE":
                s.yaw = yaw_ned_to_enu(msg.yaw)
            elif t == "STATUSTEXT":
                s.statustext.append(str(msg.text))
            elif t == "COMMAND_ACK":
                self.acks[int(msg.command)] = int(msg.result)
            self._cond.notify_all()

    def wait_heartbeat(self, timeout: float = 5.0) -> None:
        if not self._heartbeat.wait(timeout):
            raise InputError(f"no HEARTBEAT from an autopilot on {self.url} within {timeout} s")

    def wait_state(self, min_time_ms: int, timeout: float = 2.0) -> VehicleState:
        """The first telemetry with ``time_boot_ms >= min_time_ms`` (copy)."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while self.state.time_boot_ms < min_time_ms:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise InputError(f"no LOCAL_POSITION_NED at t >= {min_time_ms} ms from {self.url} "
                                     f"within {timeout} s")
                self._cond.wait(left)
            s = self.state
            return VehicleState(s.time_boot_ms, s.position.copy(), s.velocity.copy(), s.yaw, s.armed, s.custom_mode,
                                s.system_status, list(s.statustext))

    # ------------------------------------------------------------------ commands
    def command_long(self, command: int, params: tuple[float, ...] = (), wait_ack: float = 2.0) -> int:
        """Send COMMAND_LONG and wait for its COMMAND_ACK; returns the MAV_RESULT."""
        p = list(params) + [0.0] * (7 - len(params))
        with self._cond:
            self.acks.pop(command, None)
        with self._send_lock:
            self.conn.mav.command_long_send(self.target_system, self.target_component, command, 0, *p)
        deadline = time.monotonic() + wait_ack
        with self._cond:
            while command not in self.acks:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise InputError(f"no COMMAND_ACK for command {command} from {self.url}")
                self._cond.wait(left)
            return self.acks[command]

    def arm(self) -> int:
        return self.command_long(MAV_CMD_COMPONENT_ARM_DISARM, (1.0,))

    def takeoff(self, altitude: float) -> int:
        return self.command_long(MAV_CMD_NAV_TAKEOFF, (0, 0, 0, float("nan"), float("nan"), float("nan"),
                                                       float(altitude)))

    def land(self) -> int:
        return self.command_long(MAV_CMD_NAV_LAND)

    def send_setpoint(self, position: np.ndarray, velocity: np.ndarray, yaw: float, time_boot_ms: int = 0) -> None:
        """SET_POSITION_TARGET_LOCAL_NED from ENU position, velocity and yaw."""
        p, v = enu_to_ned(position), enu_to_ned(velocity)
        if not (np.all(np.isfinite(p)) and np.all(np.isfinite(v)) and np.isfinite(yaw)):
            raise InputError("setpoint contains NaN or infinite values")
        with self._send_lock:
            self.conn.mav.set_position_target_local_ned_send(
                int(time_boot_ms), self.target_system, self.target_component, MAV_FRAME_LOCAL_NED,
                TYPE_MASK_POS_VEL_YAW, *p, *v, 0, 0, 0, yaw_enu_to_ned(yaw), 0)
            self.n_setpoints_sent += 1

    def send_heartbeat(self) -> None:
        from pymavlink import mavutil

        with self._send_lock:
            self.conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def close(self) -> None:
        self._reader.close()
        self.conn.close()
