"""The agent's MAVLink link to an autopilot (PX4 or ArduPilot, or :class:`edge.sim.vehicle.SimVehicle`).

This is the code that would fly a real vehicle: it listens for the autopilot (``udpin:HOST:PORT``, the ground
station convention: the autopilot streams to that port and commands go back to where it speaks from), reads
in its own threads (:class:`MavlinkReader`: a UDP burst beyond the socket buffer would be dropped), keeps the latest
HEARTBEAT / LOCAL_POSITION_NED / ATTITUDE, and sends COMMAND_LONG (arm, takeoff, land, mode switch) and
SET_POSITION_TARGET_LOCAL_NED (position + velocity + yaw).

What autopilots expect from a companion computer, and this link does:
- a HEARTBEAT at 1 Hz (``MAV_TYPE_ONBOARD_CONTROLLER``, component 191) from its own thread, for the whole session;
  autopilots refuse to arm without one and fail safe when it stops;
- the mode switch to the one that takes external setpoints: PX4 ``OFFBOARD`` (main mode 6), which PX4 accepts
  only while a setpoint stream (> 2 Hz) is already arriving, so :meth:`Flight` streams hold setpoints first;
  ArduPilot ``GUIDED`` (4), then arming and ``NAV_TAKEOFF`` before position targets move it;
- a telemetry timeout: :meth:`AutopilotLink.wait_state` raises :class:`TelemetryLost` when LOCAL_POSITION_NED stops.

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
MAV_CMD_DO_SET_MODE = 176
MAV_FRAME_LOCAL_NED = 1
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_PX4 = 12
COMPANION_COMPONENT = 191  # MAV_COMP_ID_ONBOARD_COMPUTER
PX4_OFFBOARD = 6  # PX4 custom main mode; heartbeat custom_mode = main << 16 | sub << 24
PX4_AUTO, PX4_AUTO_LOITER, PX4_AUTO_LAND = 4, 3, 6
ARDU_GUIDED, ARDU_LOITER, ARDU_LAND = 4, 5, 9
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


class TelemetryLost(InputError):
    """No telemetry from the autopilot within the link's timeout."""


def px4_custom_mode(main: int, sub: int = 0) -> int:
    """PX4's heartbeat ``custom_mode`` for a main/sub mode pair."""
    return (main << 16) | (sub << 24)


def mode_name(autopilot: int, custom_mode: int) -> str:
    """'offboard' / 'guided' / 'hold' / 'land' / 'other' from a heartbeat's autopilot and custom_mode."""
    if autopilot == MAV_AUTOPILOT_PX4:
        return {px4_custom_mode(PX4_OFFBOARD): "offboard", px4_custom_mode(PX4_AUTO, PX4_AUTO_LOITER): "hold",
                px4_custom_mode(PX4_AUTO, PX4_AUTO_LAND): "land"}.get(custom_mode, "other")
    return {ARDU_GUIDED: "guided", ARDU_LOITER: "hold", ARDU_LAND: "land"}.get(custom_mode, "other")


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
    autopilot: int = 0  # MAV_AUTOPILOT_* of the heartbeat

    @property
    def mode(self) -> str:
        return mode_name(self.autopilot, self.custom_mode)

    def copy(self) -> VehicleState:
        return VehicleState(self.time_boot_ms, self.position.copy(), self.velocity.copy(), self.yaw, self.armed,
                            self.custom_mode, self.system_status, list(self.statustext), self.autopilot)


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
    """MAVLink over UDP to one autopilot; telemetry is read in background threads, a 1 Hz companion HEARTBEAT is
    sent from another (``heartbeat=False`` only for tests of what the autopilot does without one)."""

    def __init__(self, url: str = "udpin:127.0.0.1:14550", source_system: int = 1,
                 source_component: int = COMPANION_COMPONENT, heartbeat: bool = True, telemetry_timeout: float = 2.0):
        from pymavlink import mavutil

        self.url = url
        self.source_component = source_component
        self.telemetry_timeout = float(telemetry_timeout)
        try:
            self.conn = mavutil.mavlink_connection(url, source_system=source_system,
                                                   source_component=source_component)
        except OSError as e:
            raise InputError(f"cannot open MAVLink link {url}: {e}") from e
        self.state = VehicleState()
        self.target_system = 1
        self.target_component = 1
        self.n_setpoints_sent = 0
        self.n_heartbeats_sent = 0
        self.acks: dict[int, int] = {}
        self.messages_received = 0
        self.last_telemetry = 0.0  # time.monotonic() of the latest LOCAL_POSITION_NED
        self._lock = threading.Lock()
        self._send_lock = threading.Lock()
        self._cond = threading.Condition(self._lock)
        self._heartbeat = threading.Event()
        self._stop = threading.Event()
        self._reader = MavlinkReader(self.conn, self._handle, "agent")
        self._hb_thread = None
        if heartbeat:
            self._hb_thread = threading.Thread(target=self._heartbeat_loop, name="agent-heartbeat", daemon=True)
            self._hb_thread.start()

    # ------------------------------------------------------------------ reading
    def _handle(self, msg) -> None:
        t = msg.get_type()
        with self._cond:
            self.messages_received += 1
            s = self.state
            if t == "HEARTBEAT":
                if msg.get_srcComponent() != self.source_component and msg.autopilot != 8:  # 8: MAV_AUTOPILOT_INVALID
                    self.target_system = msg.get_srcSystem()
                    self.target_component = msg.get_srcComponent()
                    s.armed = bool(msg.base_mode & 128)
                    s.custom_mode = int(msg.custom_mode)
                    s.system_status = int(msg.system_status)
                    s.autopilot = int(msg.autopilot)
                    self._heartbeat.set()
            elif t == "LOCAL_POSITION_NED":
                s.position = ned_to_enu([msg.x, msg.y, msg.z])
                s.velocity = ned_to_enu([msg.vx, msg.vy, msg.vz])
                s.time_boot_ms = int(msg.time_boot_ms)
                self.last_telemetry = time.monotonic()
            elif t == "ATTITUDE":
                s.yaw = yaw_ned_to_enu(msg.yaw)
            elif t == "STATUSTEXT":
                s.statustext.append(str(msg.text))
            elif t == "COMMAND_ACK":
                self.acks[int(msg.command)] = int(msg.result)
            self._cond.notify_all()

    def _heartbeat_loop(self) -> None:
        while not self._stop.is_set():
            try:
                self.send_heartbeat()
            except OSError:
                pass
            self._stop.wait(1.0)

    @property
    def autopilot(self) -> str:
        """'px4', 'ardupilot' or 'generic', from the autopilot's heartbeat."""
        return {MAV_AUTOPILOT_PX4: "px4", MAV_AUTOPILOT_ARDUPILOTMEGA: "ardupilot"}.get(self.state.autopilot, "generic")

    def wait_heartbeat(self, timeout: float = 5.0) -> None:
        if not self._heartbeat.wait(timeout):
            raise InputError(f"no HEARTBEAT from an autopilot on {self.url} within {timeout} s")

    def wait_state(self, min_time_ms: int, timeout: float | None = None) -> VehicleState:
        """The first telemetry with ``time_boot_ms >= min_time_ms`` (a copy); :class:`TelemetryLost` after
        ``timeout`` (default: the link's ``telemetry_timeout``)."""
        timeout = self.telemetry_timeout if timeout is None else timeout
        deadline = time.monotonic() + timeout
        with self._cond:
            while self.state.time_boot_ms < min_time_ms:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TelemetryLost(f"telemetry lost: no LOCAL_POSITION_NED at t >= {min_time_ms} ms from "
                                        f"{self.url} within {timeout} s")
                self._cond.wait(left)
            return self.state.copy()

    def latest_state(self) -> VehicleState:
        """The latest telemetry (a copy); :class:`TelemetryLost` when it is older than ``telemetry_timeout``."""
        with self._cond:
            age = time.monotonic() - self.last_telemetry
            if self.state.time_boot_ms < 0 or age > self.telemetry_timeout:
                raise TelemetryLost(f"telemetry lost: no LOCAL_POSITION_NED from {self.url} for "
                                    f"{age:.1f} s (timeout {self.telemetry_timeout} s)")
            return self.state.copy()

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
        """NAV_TAKEOFF to ``altitude`` metres above the current position (ArduPilot GUIDED)."""
        return self.command_long(MAV_CMD_NAV_TAKEOFF, (0, 0, 0, float("nan"), float("nan"), float("nan"),
                                                       float(altitude)))

    def land(self) -> int:
        return self.command_long(MAV_CMD_NAV_LAND)

    def set_mode(self, mode: str) -> int:
        """DO_SET_MODE to 'offboard' (PX4), 'guided' (ArduPilot), 'hold' or 'land' in the autopilot's numbering."""
        if self.autopilot == "px4":
            table = {"offboard": (PX4_OFFBOARD, 0), "hold": (PX4_AUTO, PX4_AUTO_LOITER),
                     "land": (PX4_AUTO, PX4_AUTO_LAND)}
        else:
            table = {"guided": (ARDU_GUIDED, 0), "hold": (ARDU_LOITER, 0), "land": (ARDU_LAND, 0)}
        if mode not in table:
            raise InputError(f"mode {mode!r} does not exist on a {self.autopilot} autopilot "
                             f"(known: {', '.join(table)})")
        main, sub = table[mode]
        return self.command_long(MAV_CMD_DO_SET_MODE, (MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub))

    @property
    def setpoint_mode(self) -> str:
        """The mode that takes SET_POSITION_TARGET_LOCAL_NED on this autopilot."""
        return "offboard" if self.autopilot == "px4" else "guided"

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
            self.conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
                                         mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavutil.mavlink.MAV_STATE_ACTIVE)
            self.n_heartbeats_sent += 1

    def close(self) -> None:
        self._stop.set()
        if self._hb_thread is not None:
            self._hb_thread.join(timeout=1.5)
        self._reader.close()
        self.conn.close()


class RealtimeVehicle:
    """A vehicle link on the wall clock (a real autopilot or SITL): one setpoint per ``control_dt`` seconds, the
    latest telemetry back (:class:`TelemetryLost` when it stops). No ground truth."""

    def __init__(self, url: str, telemetry_timeout: float = 1.0):
        self.link = AutopilotLink(url, telemetry_timeout=telemetry_timeout)
        self._next = None

    def connect(self, timeout: float = 10.0) -> VehicleState:
        self.link.wait_heartbeat(timeout)
        return self.link.wait_state(0, timeout)

    def tick(self, position: np.ndarray, velocity: np.ndarray, yaw: float, dt: float, t_ms: int) -> VehicleState:
        self.link.send_setpoint(position, velocity, yaw, t_ms)
        now = time.monotonic()
        self._next = now + dt if self._next is None else self._next + dt
        if self._next > now:
            time.sleep(self._next - now)
        else:
            self._next = now
        return self.link.latest_state()

    def truth(self) -> None:
        return None

    @property
    def collisions(self) -> int:
        return sum("collision" in t for t in self.link.state.statustext)

    def close(self) -> None:
        self.link.close()
