"""A simulated multirotor that speaks MAVLink over UDP (what PX4/ArduPilot SITL would be, here without one).

It streams to the agent like an autopilot streams to a ground station (``udpout:HOST:PORT``) and reads the
agent's commands on the same socket in its own thread: COMMAND_LONG (arm / disarm, takeoff, land; each
answered by COMMAND_ACK) and SET_POSITION_TARGET_LOCAL_NED (position, velocity feed-forward, yaw). Out:
HEARTBEAT (1 Hz of simulated time), LOCAL_POSITION_NED and ATTITUDE after every :meth:`SimVehicle.step`,
STATUSTEXT on a collision.

Dynamics: a point mass on a simulated clock (the caller steps it, faster than real time): the commanded
velocity ``v_ff + kp (p_sp - p)`` is clipped to ``v_max``, the velocity moves towards it with at most
``a_max``, yaw turns towards its setpoint at most ``yaw_rate_max``. A collision is the body sphere
(``radius``) touching the world mesh (``distance_fn``) above ``ground_clearance`` (touching the floor while
taking off or landing is not one); each new contact counts once.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from edge.autopilot import (
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_TAKEOFF,
    MavlinkReader,
    enu_to_ned,
    ned_to_enu,
    yaw_enu_to_ned,
    yaw_ned_to_enu,
)
from shared.errors import InputError

GUIDED = 4  # ArduCopter's GUIDED custom mode number


@dataclass
class VehicleConfig:
    v_max: float = 1.5
    v_z_max: float = 1.0
    a_max: float = 2.0
    yaw_rate_max: float = 1.5
    kp: float = 1.5
    k_yaw: float = 3.0
    radius: float = 0.15
    ground_clearance: float = 0.3


def _wrap(a: float) -> float:
    return float((a + np.pi) % (2 * np.pi) - np.pi)


class SimVehicle:
    """The vehicle; ``position``/``velocity`` in ENU world metres, ``yaw`` CCW from +x."""

    def __init__(self, url: str, position: np.ndarray, yaw: float = 0.0, config: VehicleConfig | None = None,
                 distance_fn: Callable[[np.ndarray], float] | None = None, system_id: int = 1):
        from pymavlink import mavutil

        self.config = config or VehicleConfig()
        self.position = np.asarray(position, dtype=np.float64).copy()
        if self.position.shape != (3,) or not np.all(np.isfinite(self.position)):
            raise InputError(f"vehicle start position must be 3 finite numbers, got {position!r}")
        self.velocity = np.zeros(3)
        self.yaw = float(yaw)
        self.time_s = 0.0
        self.armed = False
        self.collisions = 0
        self.in_contact = False
        self.distance_fn = distance_fn
        self.sp_position = self.position.copy()
        self.sp_velocity = np.zeros(3)
        self.sp_yaw = self.yaw
        self.n_setpoints = 0
        self.n_commands = 0
        self._last_heartbeat = -1e9
        try:
            self.conn = mavutil.mavlink_connection(url, source_system=system_id, source_component=1)
        except OSError as e:
            raise InputError(f"cannot open vehicle MAVLink link {url}: {e}") from e
        self._lock = threading.Lock()
        self._send_lock = threading.Lock()
        self._cond = threading.Condition(self._lock)
        self.heartbeat()
        self._reader = MavlinkReader(self.conn, self._handle, "vehicle")

    # ------------------------------------------------------------------ MAVLink in
    def _handle(self, msg) -> None:
        t = msg.get_type()
        if t == "SET_POSITION_TARGET_LOCAL_NED":
            with self._cond:
                mask = int(msg.type_mask)
                if not mask & 0b111:
                    self.sp_position = ned_to_enu([msg.x, msg.y, msg.z])
                self.sp_velocity = ned_to_enu([msg.vx, msg.vy, msg.vz]) if not mask & 0b111000 else np.zeros(3)
                if not mask & (1 << 10):
                    self.sp_yaw = yaw_ned_to_enu(msg.yaw)
                self.n_setpoints += 1
                self._cond.notify_all()
        elif t == "COMMAND_LONG":
            result = 0  # MAV_RESULT_ACCEPTED
            with self._cond:
                if msg.command == MAV_CMD_COMPONENT_ARM_DISARM:
                    self.armed = msg.param1 > 0.5
                elif msg.command == MAV_CMD_NAV_TAKEOFF:
                    if not self.armed:
                        result = 1  # TEMPORARILY_REJECTED
                    else:
                        self.sp_position = self.position + np.array([0.0, 0.0, float(msg.param7)])
                        self.sp_velocity = np.zeros(3)
                elif msg.command == MAV_CMD_NAV_LAND:
                    self.sp_position = np.array([self.position[0], self.position[1], 0.0])
                    self.sp_velocity = np.zeros(3)
                else:
                    result = 3  # UNSUPPORTED
                self.n_commands += 1
                self._cond.notify_all()
            with self._send_lock:
                self.conn.mav.command_ack_send(msg.command, result)

    def wait_setpoints(self, n: int, timeout: float = 2.0) -> None:
        """Block until ``n`` setpoints have arrived (lock-step with the agent on a simulated clock)."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while self.n_setpoints < n:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise InputError(f"vehicle: only {self.n_setpoints} of {n} setpoints arrived within {timeout} s")
                self._cond.wait(left)

    # ------------------------------------------------------------------ MAVLink out
    def heartbeat(self) -> None:
        from pymavlink import mavutil

        base = mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavutil.mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
        if self.armed:
            base |= mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        status = mavutil.mavlink.MAV_STATE_ACTIVE if self.armed else mavutil.mavlink.MAV_STATE_STANDBY
        with self._send_lock:
            self.conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_QUADROTOR, mavutil.mavlink.MAV_AUTOPILOT_GENERIC,
                                         base, GUIDED, status)

    def send_state(self) -> None:
        ms = int(round(self.time_s * 1000))
        p, v = enu_to_ned(self.position), enu_to_ned(self.velocity)
        with self._send_lock:
            self.conn.mav.attitude_send(ms, 0.0, 0.0, yaw_enu_to_ned(self.yaw), 0.0, 0.0, 0.0)
            self.conn.mav.local_position_ned_send(ms, *p, *v)

    # ------------------------------------------------------------------ dynamics
    def step(self, dt: float) -> None:
        """Advance the simulated clock by ``dt`` seconds, then report the state."""
        c = self.config
        with self._lock:
            sp_p, sp_v, sp_yaw = self.sp_position.copy(), self.sp_velocity.copy(), self.sp_yaw
            armed = self.armed
        if armed:
            v_cmd = sp_v + c.kp * (sp_p - self.position)
            horiz = np.linalg.norm(v_cmd[:2])
            if horiz > c.v_max:
                v_cmd[:2] *= c.v_max / horiz
            v_cmd[2] = np.clip(v_cmd[2], -c.v_z_max, c.v_z_max)
            dv = v_cmd - self.velocity
            n = np.linalg.norm(dv)
            if n > c.a_max * dt:
                dv *= c.a_max * dt / n
            self.velocity = self.velocity + dv
            self.position = self.position + self.velocity * dt
            if self.position[2] < 0.0:
                self.position[2] = 0.0
                self.velocity[2] = max(0.0, self.velocity[2])
            rate = np.clip(c.k_yaw * _wrap(sp_yaw - self.yaw), -c.yaw_rate_max, c.yaw_rate_max)
            self.yaw = _wrap(self.yaw + rate * dt)
        self.time_s += dt
        # contact with the floor while taking off or landing (below ground_clearance) is not a collision
        if self.distance_fn is not None and armed and self.position[2] > c.ground_clearance:
            contact = float(self.distance_fn(self.position)) < c.radius
            if contact and not self.in_contact:
                self.collisions += 1
                with self._send_lock:
                    self.conn.mav.statustext_send(2, f"collision at {self.position.round(2).tolist()}".encode()[:50])
            self.in_contact = contact
        if self.time_s - self._last_heartbeat >= 1.0:
            self._last_heartbeat = self.time_s
            self.heartbeat()
        self.send_state()

    def close(self) -> None:
        self._reader.close()
        self.conn.close()
