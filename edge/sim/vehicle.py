"""A simulated multirotor that speaks MAVLink over UDP like PX4 or ArduPilot SITL would (here without one).

It streams to the agent like an autopilot streams to a ground station (``udpout:HOST:PORT``) and reads the
agent's commands on the same socket in its own thread. In: COMMAND_LONG (arm / disarm, takeoff, land,
DO_SET_MODE; each answered by COMMAND_ACK) and SET_POSITION_TARGET_LOCAL_NED. Out: HEARTBEAT (1 Hz of simulated
time, ``MAV_AUTOPILOT_PX4`` or ``ARDUPILOTMEGA`` with that autopilot's custom mode numbers), LOCAL_POSITION_NED
and ATTITUDE after every :meth:`SimVehicle.step`, STATUSTEXT on a collision, a refusal or a failsafe.

The rules it enforces, as the real autopilots do (each refusal is a COMMAND_ACK result and a STATUSTEXT):
- arming needs a companion HEARTBEAT within ``heartbeat_timeout`` wall seconds (pre-arm check); losing it in
  flight for that long switches to LAND (the data-link-loss failsafe);
- PX4: OFFBOARD is accepted only while setpoints stream (>= ``offboard_min_setpoints`` in the last simulated
  second, the latest within ``setpoint_timeout``); in OFFBOARD a setpoint gap beyond ``setpoint_timeout`` falls
  back to HOLD (offboard-loss failsafe). ArduPilot: GUIDED any time; NAV_TAKEOFF only armed in GUIDED, and
  position targets move the vehicle only after a takeoff;
- setpoints move it only armed and in the setpoint mode; a SET_POSITION_TARGET_LOCAL_NED in any frame but
  MAV_FRAME_LOCAL_NED, or with NaNs, is refused (``n_rejected``), so an agent that sends ENU or the wrong frame
  flies nowhere near its intent, and a test of it fails;
- LAND descends at ``v_land`` ignoring setpoints and disarms on touch-down.

Dynamics: a point mass on a simulated clock (the caller steps it, faster than real time). The autopilot
controls on its *estimate* (:class:`OdometryConfig`): the commanded velocity ``v_ff + kp (p_sp - p_est)`` is
clipped to ``v_max``, the velocity moves towards it with at most ``a_max``, yaw turns towards its setpoint at
most ``yaw_rate_max``. The true state (:meth:`SimVehicle.truth`) is what the camera sees from and what
collides; telemetry reports the estimate. A collision is the body sphere (``radius``) touching the world mesh
(``distance_fn``) above ``ground_clearance`` (touching the floor while taking off or landing is not one);
each new contact counts once.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import numpy as np

from edge.autopilot import (
    ARDU_GUIDED,
    ARDU_LAND,
    ARDU_LOITER,
    MAV_AUTOPILOT_ARDUPILOTMEGA,
    MAV_AUTOPILOT_PX4,
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_TAKEOFF,
    MAV_FRAME_LOCAL_NED,
    PX4_AUTO,
    PX4_AUTO_LAND,
    PX4_AUTO_LOITER,
    PX4_OFFBOARD,
    AutopilotLink,
    MavlinkReader,
    VehicleState,
    enu_to_ned,
    free_udp_port,
    ned_to_enu,
    px4_custom_mode,
    yaw_enu_to_ned,
    yaw_ned_to_enu,
)
from edge.sim.config import VehicleConfig
from shared.errors import InputError

GUIDED = ARDU_GUIDED  # ArduCopter's GUIDED custom mode number
ACCEPTED, TEMPORARILY_REJECTED, DENIED, UNSUPPORTED = 0, 1, 2, 3


def _wrap(a: float) -> float:
    return float((a + np.pi) % (2 * np.pi) - np.pi)


class SimVehicle:
    """The vehicle; ``position``/``velocity``/``yaw`` are the *true* state in ENU world metres, yaw CCW from +x."""

    def __init__(self, url: str, position: np.ndarray, yaw: float = 0.0, config: VehicleConfig | None = None,
                 distance_fn: Callable[[np.ndarray], float] | None = None, system_id: int = 1):
        from pymavlink import mavutil

        self.config = c = config or VehicleConfig()
        self.position = np.asarray(position, dtype=np.float64).copy()
        if self.position.shape != (3,) or not np.all(np.isfinite(self.position)):
            raise InputError(f"vehicle start position must be 3 finite numbers, got {position!r}")
        self.velocity = np.zeros(3)
        self.yaw = float(yaw)
        self.time_s = 0.0
        self.armed = False
        self.airborne = False  # ArduPilot: a takeoff was accepted
        self.mode = "hold"
        self.collisions = 0
        self.in_contact = False
        self.distance_fn = distance_fn
        self.sp_position = self.position.copy()
        self.sp_velocity = np.zeros(3)
        self.sp_yaw = self.yaw
        self.n_setpoints = 0
        self.n_rejected = 0
        self.n_commands = 0
        self.sp_times: list[float] = []  # simulated arrival times of the recent setpoints
        self.last_companion = -1e9  # time.monotonic() of the latest companion HEARTBEAT
        self.statustext: list[str] = []
        self._rng = np.random.default_rng(c.odometry.seed)
        self.pos_error = np.zeros(3)
        self.yaw_error = 0.0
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

    # ------------------------------------------------------------------ the estimate
    @property
    def est_position(self) -> np.ndarray:
        return self.position + self.pos_error

    @property
    def est_yaw(self) -> float:
        return _wrap(self.yaw + self.yaw_error)

    def truth(self) -> tuple[np.ndarray, float]:
        """True position (ENU m) and yaw."""
        return self.position.copy(), self.yaw

    @property
    def setpoint_mode(self) -> str:
        return "offboard" if self.config.autopilot == "px4" else "guided"

    def custom_mode(self) -> int:
        if self.config.autopilot == "px4":
            return {"offboard": px4_custom_mode(PX4_OFFBOARD), "hold": px4_custom_mode(PX4_AUTO, PX4_AUTO_LOITER),
                    "land": px4_custom_mode(PX4_AUTO, PX4_AUTO_LAND)}[self.mode]
        return {"guided": ARDU_GUIDED, "hold": ARDU_LOITER, "land": ARDU_LAND}[self.mode]

    def _mode_from(self, main: int, sub: int) -> str | None:
        if self.config.autopilot == "px4":
            return {(PX4_OFFBOARD, 0): "offboard", (PX4_AUTO, PX4_AUTO_LOITER): "hold",
                    (PX4_AUTO, PX4_AUTO_LAND): "land"}.get((main, sub))
        return {ARDU_GUIDED: "guided", ARDU_LOITER: "hold", ARDU_LAND: "land"}.get(main)

    def _say(self, text: str, severity: int = 4) -> None:
        self.statustext.append(text)
        with self._send_lock:
            self.conn.mav.statustext_send(severity, text.encode()[:50])

    def _companion_ok(self) -> bool:
        return time.monotonic() - self.last_companion <= self.config.heartbeat_timeout

    def _streaming(self) -> bool:
        recent = [t for t in self.sp_times if t >= self.time_s - 1.0 - 1e-9]
        return (len(recent) >= self.config.offboard_min_setpoints and bool(recent)
                and self.time_s - recent[-1] <= self.config.setpoint_timeout + 1e-9)

    # ------------------------------------------------------------------ MAVLink in
    def _handle(self, msg) -> None:
        t = msg.get_type()
        if t == "HEARTBEAT":
            if msg.get_srcComponent() != 1 or msg.autopilot == 8:  # a companion / ground station (autopilot INVALID)
                self.last_companion = time.monotonic()
        elif t == "SET_POSITION_TARGET_LOCAL_NED":
            self._setpoint(msg)
        elif t == "COMMAND_LONG":
            with self._cond:
                result, why = self._command(msg)
                self.n_commands += 1
                self._cond.notify_all()
            if why:
                self._say(why)
            if result == ACCEPTED:  # the new mode / arming state at once (besides the 1 Hz ones), before the ack:
                self.heartbeat()  # a link that has the ack has the state (else telemetry sent meanwhile wins the race)
            with self._send_lock:
                self.conn.mav.command_ack_send(msg.command, result)

    def _setpoint(self, msg) -> None:
        with self._cond:
            mask = int(msg.type_mask)
            vals = [msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz, msg.yaw]
            if int(msg.coordinate_frame) != MAV_FRAME_LOCAL_NED or not np.all(np.isfinite(vals)):
                self.n_rejected += 1
                self._cond.notify_all()
                why = f"setpoint refused: frame {int(msg.coordinate_frame)}"
            else:
                why = None
                if not mask & 0b111:
                    self.sp_position = ned_to_enu([msg.x, msg.y, msg.z])
                self.sp_velocity = ned_to_enu([msg.vx, msg.vy, msg.vz]) if not mask & 0b111000 else np.zeros(3)
                if not mask & (1 << 10):
                    self.sp_yaw = yaw_ned_to_enu(msg.yaw)
                self.sp_times = [x for x in self.sp_times if x >= self.time_s - 1.0] + [self.time_s]
            self.n_setpoints += 1
            self._cond.notify_all()
        if why and self.n_rejected <= 3:
            self._say(why)

    def _command(self, msg) -> tuple[int, str | None]:
        c = self.config
        if msg.command == MAV_CMD_COMPONENT_ARM_DISARM:
            if msg.param1 > 0.5:
                if not self._companion_ok():
                    return DENIED, "arming denied: no companion heartbeat"
                if c.autopilot == "px4" and self.mode == "offboard" and not self._streaming():
                    return DENIED, "arming denied: no offboard setpoints"
                self.armed = True
            else:
                self.armed = self.airborne = False
            return ACCEPTED, None
        if msg.command == MAV_CMD_DO_SET_MODE:
            mode = self._mode_from(int(round(msg.param2)), int(round(msg.param3)))
            if mode is None:
                return UNSUPPORTED, f"mode {int(msg.param2)}/{int(msg.param3)} unknown"
            if mode == "offboard" and not self._streaming():
                return TEMPORARILY_REJECTED, "offboard refused: no setpoint stream"
            self._enter(mode)
            return ACCEPTED, None
        if msg.command == MAV_CMD_NAV_TAKEOFF:
            if not self.armed or (c.autopilot == "ardupilot" and self.mode != "guided"):
                return TEMPORARILY_REJECTED, "takeoff refused: not armed in guided"
            self.airborne = True
            self.sp_position = self.est_position + np.array([0.0, 0.0, float(msg.param7)])
            self.sp_velocity = np.zeros(3)
            return ACCEPTED, None
        if msg.command == MAV_CMD_NAV_LAND:
            self._enter("land")
            return ACCEPTED, None
        return UNSUPPORTED, None

    def _enter(self, mode: str) -> None:
        if mode in ("hold", "land"):
            self.sp_position = self.est_position.copy()
            self.sp_velocity = np.zeros(3)
            self.sp_yaw = self.est_yaw
        self.mode = mode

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
        ap = MAV_AUTOPILOT_PX4 if self.config.autopilot == "px4" else MAV_AUTOPILOT_ARDUPILOTMEGA
        with self._send_lock:
            self.conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_QUADROTOR, ap, base, self.custom_mode(), status)

    def send_state(self) -> None:
        """Report the estimate (plus white noise) as LOCAL_POSITION_NED and ATTITUDE."""
        o = self.config.odometry
        ms = int(round(self.time_s * 1000))
        noise = self._rng.normal(0.0, o.noise_pos, 3) if o.noise_pos > 0 else np.zeros(3)
        yaw = self.est_yaw + (float(self._rng.normal(0.0, o.noise_yaw)) if o.noise_yaw > 0 else 0.0)
        p, v = enu_to_ned(self.est_position + noise), enu_to_ned(self.velocity)
        with self._send_lock:
            self.conn.mav.attitude_send(ms, 0.0, 0.0, yaw_enu_to_ned(yaw), 0.0, 0.0, 0.0)
            self.conn.mav.local_position_ned_send(ms, *p, *v)

    # ------------------------------------------------------------------ dynamics
    def _failsafes(self) -> None:
        c = self.config
        if not self.armed:
            return
        if self.mode != "land" and not self._companion_ok():
            self._enter("land")
            self._say("failsafe: companion heartbeat lost, landing", 2)
        if self.mode == "offboard" and (not self.sp_times or self.time_s - self.sp_times[-1] > c.setpoint_timeout):
            self._enter("hold")
            self._say("failsafe: offboard setpoints lost, holding", 2)

    def step(self, dt: float) -> None:
        """Advance the simulated clock by ``dt`` seconds, then report the state."""
        c = self.config
        with self._lock:
            self._failsafes()
            sp_p, sp_v, sp_yaw = self.sp_position.copy(), self.sp_velocity.copy(), self.sp_yaw
            armed, mode = self.armed, self.mode
            follows = mode == self.setpoint_mode and (c.autopilot == "px4" or self.airborne)
        if armed:
            est = self.est_position
            if mode == "land":
                v_cmd = np.array([*(c.kp * (sp_p[:2] - est[:2])), -c.v_land])
            elif follows or mode == "hold" or (c.autopilot == "ardupilot" and self.airborne):
                ff = sp_v if follows else np.zeros(3)
                v_cmd = ff + c.kp * (sp_p - est)
            else:
                v_cmd = np.zeros(3)
            horiz = np.linalg.norm(v_cmd[:2])
            if horiz > c.v_max:
                v_cmd[:2] *= c.v_max / horiz
            v_cmd[2] = np.clip(v_cmd[2], -c.v_z_max, c.v_z_max)
            dv = v_cmd - self.velocity
            n = np.linalg.norm(dv)
            if n > c.a_max * dt:
                dv *= c.a_max * dt / n
            self.velocity = self.velocity + dv
            step = self.velocity * dt
            self.position = self.position + step
            if self.position[2] < 0.0:
                self.position[2] = 0.0
                self.velocity[2] = max(0.0, self.velocity[2])
            rate = np.clip(c.k_yaw * _wrap(sp_yaw - self.est_yaw), -c.yaw_rate_max, c.yaw_rate_max)
            self.yaw = _wrap(self.yaw + rate * dt)
            o = c.odometry
            moved = float(np.linalg.norm(step[:2]))
            if o.drift_pos > 0 and moved > 0:
                self.pos_error[:2] += self._rng.normal(0.0, o.drift_pos * np.sqrt(moved), 2)
            if o.drift_yaw > 0 and self.position[2] > 0:
                self.yaw_error += float(self._rng.normal(0.0, o.drift_yaw * np.sqrt(dt)))
            if mode == "land" and self.position[2] <= 0.0:
                with self._lock:
                    self.armed = self.airborne = False
                    self.mode = "hold"
                self.velocity[:] = 0.0
                self.heartbeat()
        self.time_s += dt
        # contact with the floor while taking off or landing (below ground_clearance) is not a collision
        if self.distance_fn is not None and armed and self.position[2] > c.ground_clearance:
            contact = float(self.distance_fn(self.position)) < c.radius
            if contact and not self.in_contact:
                self.collisions += 1
                self._say(f"collision at {self.position.round(2).tolist()}", 2)
            self.in_contact = contact
        if self.time_s - self._last_heartbeat >= 1.0:
            self._last_heartbeat = self.time_s
            self.heartbeat()
        self.send_state()

    def close(self) -> None:
        self._reader.close()
        self.conn.close()


class LockstepVehicle:
    """The agent's link and a :class:`SimVehicle` on one simulated clock: each tick sends a setpoint over MAVLink,
    waits for the vehicle to receive it, steps the vehicle by ``dt`` and waits for its telemetry."""

    def __init__(self, start: np.ndarray, yaw: float, config: VehicleConfig | None = None,
                 distance_fn: Callable[[np.ndarray], float] | None = None, telemetry_timeout: float = 5.0):
        port = free_udp_port()
        self.link = AutopilotLink(f"udpin:127.0.0.1:{port}", telemetry_timeout=telemetry_timeout)
        self.vehicle = SimVehicle(f"udpout:127.0.0.1:{port}", start, yaw, config, distance_fn)

    def connect(self, timeout: float = 5.0) -> VehicleState:
        self.link.wait_heartbeat(timeout)
        deadline = time.monotonic() + timeout
        while not self.vehicle._companion_ok():  # the companion's first heartbeat reached the vehicle
            if time.monotonic() > deadline:
                raise InputError("vehicle: no companion heartbeat arrived")
            time.sleep(0.01)
        self.vehicle.send_state()
        return self.link.wait_state(0, timeout)

    def tick(self, position: np.ndarray, velocity: np.ndarray, yaw: float, dt: float, t_ms: int) -> VehicleState:
        self.link.send_setpoint(position, velocity, yaw, t_ms)
        self.vehicle.wait_setpoints(self.link.n_setpoints_sent)
        self.vehicle.step(dt)
        return self.link.wait_state(int(round(self.vehicle.time_s * 1000)))

    def truth(self) -> tuple[np.ndarray, float]:
        return self.vehicle.truth()

    @property
    def collisions(self) -> int:
        return int(self.vehicle.collisions)

    def close(self) -> None:
        self.link.close()
        self.vehicle.close()
