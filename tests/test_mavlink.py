"""MAVLink over real UDP on loopback: the agent's link against the simulated vehicle, and the autopilot rules the
vehicle enforces (heartbeat, mode switch, setpoint stream, frames, failsafes)."""

from __future__ import annotations

import time

import numpy as np
import pytest

from edge.autopilot import (
    MAV_FRAME_LOCAL_NED,
    TYPE_MASK_POS_VEL_YAW,
    AutopilotLink,
    TelemetryLost,
    enu_to_ned,
    free_udp_port,
    ned_to_enu,
    yaw_enu_to_ned,
    yaw_ned_to_enu,
)
from edge.sim.config import OdometryConfig, VehicleConfig
from edge.sim.vehicle import SimVehicle

EXACT = OdometryConfig(0.0, 0.0, 0.0, 0.0)


@pytest.fixture()
def pair():
    made = []

    def make(start=(0.0, 0.0, 0.0), yaw=0.0, heartbeat=True, **kw):
        kw.setdefault("config", VehicleConfig(odometry=EXACT))
        port = free_udp_port()
        link = AutopilotLink(f"udpin:127.0.0.1:{port}", heartbeat=heartbeat, telemetry_timeout=1.0)
        veh = SimVehicle(f"udpout:127.0.0.1:{port}", np.array(start, float), yaw, **kw)
        made.append((link, veh))
        link.wait_heartbeat(5.0)
        if heartbeat:
            link.send_heartbeat()
            deadline = time.monotonic() + 5
            while not veh._companion_ok() and time.monotonic() < deadline:
                time.sleep(0.01)
        return link, veh

    yield make
    for link, veh in made:
        link.close()
        veh.close()


def _tick(link, veh, pos, vel, yaw, dt=0.05):
    link.send_setpoint(np.asarray(pos, float), np.asarray(vel, float), yaw)
    veh.wait_setpoints(link.n_setpoints_sent)
    veh.step(dt)
    return link.wait_state(int(round(veh.time_s * 1000)))


def _step(link, veh, dt=0.05):
    veh.step(dt)
    return link.wait_state(int(round(veh.time_s * 1000)))


def _offboard(link, veh, pos, yaw=0.0):
    for _ in range(10):
        _tick(link, veh, pos, [0, 0, 0], yaw)
    assert link.set_mode("offboard") == 0 and link.arm() == 0


def test_frame_conversions():
    p = np.array([1.0, 2.0, 3.0])  # 1 m east, 2 m north, 3 m up
    np.testing.assert_allclose(enu_to_ned(p), [2.0, 1.0, -3.0])
    np.testing.assert_allclose(ned_to_enu(enu_to_ned(p)), p)
    assert yaw_enu_to_ned(0.0) == pytest.approx(np.pi / 2)  # facing east
    assert yaw_enu_to_ned(np.pi / 2) == pytest.approx(0.0)  # facing north
    for y in np.linspace(-3, 3, 7):
        assert yaw_ned_to_enu(yaw_enu_to_ned(y)) == pytest.approx(y)


def test_px4_offboard_needs_a_setpoint_stream_then_flies_and_lands(pair):
    link, veh = pair((1.0, 2.0, 0.0), 0.3)
    assert link.autopilot == "px4" and link.state.mode == "hold" and not link.state.armed
    assert link.set_mode("offboard") == 1  # TEMPORARILY_REJECTED: no setpoints yet
    assert veh.mode == "hold"
    _tick(link, veh, [1.0, 2.0, 0.0], [0, 0, 0], 0.3)
    assert link.set_mode("offboard") == 1  # one setpoint is not a stream
    _offboard(link, veh, [1.0, 2.0, 0.0], 0.3)
    s = _step(link, veh)
    assert s.mode == "offboard" and s.armed
    for _ in range(80):
        s = _tick(link, veh, [1.0, 2.0, 1.5], [0, 0, 0], 0.3)
    assert s.position[2] == pytest.approx(1.5, abs=0.02)
    for _ in range(200):
        s = _tick(link, veh, [3.0, 2.0, 1.5], [0, 0, 0], 1.2)
    np.testing.assert_allclose(s.position, [3.0, 2.0, 1.5], atol=0.02)  # ENU in, ENU out, NED on the wire
    np.testing.assert_allclose(veh.position, s.position, atol=1e-5)
    assert s.yaw == pytest.approx(1.2, abs=1e-3)
    assert link.land() == 0
    for _ in range(100):
        s = _tick(link, veh, [3.0, 2.0, 1.5], [0, 0, 0], 1.2)  # setpoints are ignored while landing
    assert s.position[2] < 0.05 and not veh.armed  # disarmed on touch-down


def test_ardupilot_guided_takeoff_before_targets(pair):
    link, veh = pair(config=VehicleConfig(autopilot="ardupilot", odometry=EXACT))
    assert link.autopilot == "ardupilot"
    assert link.takeoff(1.5) == 1  # rejected while disarmed
    assert link.set_mode("guided") == 0 and link.arm() == 0
    for _ in range(20):
        s = _tick(link, veh, [2.0, 0.0, 1.0], [0, 0, 0], 0.0)
    assert np.abs(s.position).max() < 1e-9  # on the ground, targets do not move it before NAV_TAKEOFF
    assert link.takeoff(1.5) == 0
    for _ in range(200):
        s = _step(link, veh)
    assert s.position[2] == pytest.approx(1.5, abs=0.02)
    for _ in range(200):
        s = _tick(link, veh, [2.0, 0.0, 1.5], [0, 0, 0], 0.0)
    np.testing.assert_allclose(s.position, [2.0, 0.0, 1.5], atol=0.02)


def test_no_companion_heartbeat_no_arming(pair):
    link, veh = pair(heartbeat=False)
    for _ in range(10):
        _tick(link, veh, [0, 0, 0], [0, 0, 0], 0.0)
    assert link.set_mode("offboard") == 0
    assert link.arm() == 2  # DENIED
    _step(link, veh)
    assert any("no companion heartbeat" in t for t in link.state.statustext) and not veh.armed


def test_heartbeat_loss_in_flight_lands(pair):
    link, veh = pair(config=VehicleConfig(odometry=EXACT, heartbeat_timeout=0.6))
    _offboard(link, veh, [0, 0, 0])
    for _ in range(60):
        s = _tick(link, veh, [0, 0, 1.5], [0, 0, 0], 0.0)
    assert s.position[2] > 1.0
    link._stop.set()  # the companion's heartbeat thread stops
    time.sleep(1.5)
    for _ in range(5):
        s = _tick(link, veh, [0, 0, 1.5], [0, 0, 0], 0.0)
    assert veh.mode == "land" and any("heartbeat lost" in t for t in s.statustext)


def test_offboard_setpoint_loss_holds(pair):
    link, veh = pair()
    _offboard(link, veh, [0, 0, 0])
    for _ in range(40):
        _tick(link, veh, [0, 0, 1.0], [0, 0, 0], 0.0)
    for _ in range(12):  # 0.6 s of simulated time without a setpoint
        s = _step(link, veh)
    assert s.mode == "hold" and any("setpoints lost" in t for t in s.statustext)


def test_wrong_frame_is_refused(pair):
    link, veh = pair()
    _offboard(link, veh, [0, 0, 0])
    n = veh.n_rejected
    body_ned = 8  # MAV_FRAME_BODY_NED
    for _ in range(5):
        link.conn.mav.set_position_target_local_ned_send(0, 1, 1, body_ned, TYPE_MASK_POS_VEL_YAW, 1.0, 0, -1.0,
                                                         0, 0, 0, 0, 0, 0, 0, 0)
    deadline = time.monotonic() + 2
    while veh.n_rejected < n + 5 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert veh.n_rejected == n + 5
    np.testing.assert_allclose(veh.sp_position, [0, 0, 0])


def test_enu_sent_as_ned_misses_the_target(pair):
    """A setpoint sent without the ENU -> NED conversion lands the vehicle somewhere else: the vehicle does its own
    wire conversion, so an agent that forgets it is caught."""
    link, veh = pair()
    _offboard(link, veh, [0, 0, 0])
    target_enu = np.array([2.0, 0.5, 1.5])
    for _ in range(300):
        n = veh.n_setpoints
        link.conn.mav.set_position_target_local_ned_send(0, 1, 1, MAV_FRAME_LOCAL_NED, TYPE_MASK_POS_VEL_YAW,
                                                         *target_enu, 0, 0, 0, 0, 0, 0, 0, 0)
        veh.wait_setpoints(n + 1)
        s = _step(link, veh)
    assert np.linalg.norm(s.position - target_enu) > 1.0
    np.testing.assert_allclose(s.position, [0.5, 2.0, 0.0], atol=0.05)  # NED (2, 0.5, 1.5): z = 1.5 down = floor


def test_telemetry_timeout(pair):
    link, veh = pair()
    s = _step(link, veh)
    assert link.latest_state().time_boot_ms == s.time_boot_ms
    with pytest.raises(TelemetryLost, match="telemetry lost"):
        link.wait_state(s.time_boot_ms + 1, timeout=0.3)  # the vehicle stopped reporting
    time.sleep(1.1)
    with pytest.raises(TelemetryLost):
        link.latest_state()


def test_odometry_drifts_from_the_truth(pair):
    link, veh = pair(config=VehicleConfig(odometry=OdometryConfig(drift_pos=0.05, drift_yaw=0.01, seed=3)))
    _offboard(link, veh, [0, 0, 0])
    for k in range(400):
        s = _tick(link, veh, [4.0 * np.sin(k / 40), 0.0, 1.5], [0, 0, 0], 0.0)
    true_p, true_yaw = veh.truth()
    err = np.linalg.norm(s.position[:2] - true_p[:2])
    assert 0.01 < err < 1.0  # the estimate drifted
    assert abs(s.position[2] - true_p[2]) < 0.02  # altitude does not drift (range finder)
    np.testing.assert_allclose(s.position, veh.est_position, atol=0.02)  # telemetry reports the estimate


def test_dynamics_limits(pair):
    link, veh = pair(config=VehicleConfig(v_max=1.0, a_max=2.0, yaw_rate_max=0.5, odometry=EXACT))
    _offboard(link, veh, [0, 0, 0])
    prev_v, prev_yaw = np.zeros(3), 0.0
    for _ in range(60):
        s = _tick(link, veh, [20.0, 0.0, 0.0], [0, 0, 0], 3.0, dt=0.1)
        assert np.linalg.norm(s.velocity[:2]) <= 1.0 + 1e-6
        assert np.linalg.norm(s.velocity - prev_v) <= 2.0 * 0.1 + 1e-6
        assert abs(s.yaw - prev_yaw) <= 0.5 * 0.1 + 1e-6
        prev_v, prev_yaw = s.velocity, s.yaw


def test_collision_is_reported(pair):
    wall_x = 1.0  # a wall at x = 1: distance is 1 - x
    link, veh = pair((0.0, 0.0, 1.0), distance_fn=lambda p: abs(wall_x - p[0]))
    _offboard(link, veh, [0, 0, 1.0])
    for _ in range(120):
        s = _tick(link, veh, [2.0, 0.0, 1.0], [0, 0, 0], 0.0)
    assert veh.collisions == 1  # one contact, counted once
    assert any("collision" in t for t in s.statustext)


def test_burst_is_not_dropped(pair):
    """The reader thread drains the socket: a burst of 2000 setpoints all arrive."""
    link, veh = pair()
    for k in range(2000):
        link.send_setpoint(np.array([k * 1e-3, 0.0, 1.0]), np.zeros(3), 0.0)
    veh.wait_setpoints(2000, timeout=10.0)
    assert veh.n_setpoints == 2000
    assert veh.sp_position[0] == pytest.approx(1.999, abs=1e-4)


def test_bad_setpoint_rejected(pair):
    from shared.errors import InputError

    link, _ = pair()
    with pytest.raises(InputError):
        link.send_setpoint(np.array([np.nan, 0, 0]), np.zeros(3), 0.0)
    assert link.n_setpoints_sent == 0


def test_realtime_link_paces_and_notices_a_silent_autopilot():
    """RealtimeVehicle (a real autopilot on the wall clock) against the simulated vehicle stepping in its own thread:
    one setpoint per tick, the latest telemetry back, TelemetryLost once the vehicle stops reporting."""
    import threading

    from edge.autopilot import RealtimeVehicle

    port = free_udp_port()
    rt = RealtimeVehicle(f"udpin:127.0.0.1:{port}", telemetry_timeout=0.5)
    veh = SimVehicle(f"udpout:127.0.0.1:{port}", np.zeros(3), 0.0, VehicleConfig(odometry=EXACT))
    running = threading.Event()
    running.set()

    def fly() -> None:
        while running.is_set():
            veh.step(0.02)
            time.sleep(0.02)

    th = threading.Thread(target=fly, daemon=True)
    th.start()
    try:
        rt.connect(5.0)
        t0 = time.monotonic()
        for _ in range(10):
            s = rt.tick(np.array([0.0, 0.0, 0.0]), np.zeros(3), 0.0, 0.05, 0)
        assert time.monotonic() - t0 >= 0.45  # paced by the wall clock
        assert veh.n_setpoints >= 10 and s.time_boot_ms > 0
        running.clear()
        th.join()
        time.sleep(0.6)
        with pytest.raises(TelemetryLost):
            rt.tick(np.zeros(3), np.zeros(3), 0.0, 0.05, 0)
    finally:
        running.clear()
        rt.close()
        veh.close()
