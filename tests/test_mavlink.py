"""MAVLink round trips over real UDP on loopback: agent link <-> simulated vehicle."""

from __future__ import annotations

import numpy as np
import pytest

from edge.autopilot import (
    AutopilotLink,
    enu_to_ned,
    free_udp_port,
    ned_to_enu,
    yaw_enu_to_ned,
    yaw_ned_to_enu,
)
from edge.sim.vehicle import SimVehicle, VehicleConfig


@pytest.fixture()
def pair():
    port = free_udp_port()
    link = AutopilotLink(f"udpin:127.0.0.1:{port}")
    made = []

    def make(start=(0.0, 0.0, 0.0), yaw=0.0, **kw):
        veh = SimVehicle(f"udpout:127.0.0.1:{port}", np.array(start, float), yaw, **kw)
        made.append(veh)
        link.wait_heartbeat(5.0)
        return veh

    yield link, make
    link.close()
    for v in made:
        v.close()


def _tick(link, veh, pos, vel, yaw, dt=0.05):
    link.send_setpoint(np.asarray(pos, float), np.asarray(vel, float), yaw)
    veh.wait_setpoints(link.n_setpoints_sent)
    veh.step(dt)
    return link.wait_state(int(round(veh.time_s * 1000)))


def test_frame_conversions():
    p = np.array([1.0, 2.0, 3.0])  # 1 m east, 2 m north, 3 m up
    np.testing.assert_allclose(enu_to_ned(p), [2.0, 1.0, -3.0])
    np.testing.assert_allclose(ned_to_enu(enu_to_ned(p)), p)
    assert yaw_enu_to_ned(0.0) == pytest.approx(np.pi / 2)  # facing east
    assert yaw_enu_to_ned(np.pi / 2) == pytest.approx(0.0)  # facing north
    for y in np.linspace(-3, 3, 7):
        assert yaw_ned_to_enu(yaw_enu_to_ned(y)) == pytest.approx(y)


def test_arm_takeoff_fly_land(pair):
    link, make = pair
    veh = make((1.0, 2.0, 0.0), 0.3)
    assert link.state.custom_mode == 4 and not link.state.armed
    assert link.takeoff(1.5) == 1  # rejected while disarmed
    assert link.arm() == 0 and link.takeoff(1.5) == 0
    s = None
    for _ in range(80):
        s = _tick(link, veh, [1.0, 2.0, 1.5], [0, 0, 0], 0.3)
    assert s.position[2] == pytest.approx(1.5, abs=0.02)
    for _ in range(200):
        s = _tick(link, veh, [3.0, 2.0, 1.5], [0, 0, 0], 1.2)
    np.testing.assert_allclose(s.position, [3.0, 2.0, 1.5], atol=0.02)  # ENU in, ENU out, NED on the wire
    np.testing.assert_allclose(veh.position, s.position, atol=1e-5)
    assert s.yaw == pytest.approx(1.2, abs=1e-3) and s.armed
    assert link.land() == 0
    for _ in range(100):
        s = _tick(link, veh, s.position * [1, 1, 0], [0, 0, 0], 1.2)
    assert s.position[2] < 0.05


def test_dynamics_limits(pair):
    link, make = pair
    cfg = VehicleConfig(v_max=1.0, a_max=2.0, yaw_rate_max=0.5)
    veh = make(config=cfg)
    link.arm()
    prev_v, prev_yaw = np.zeros(3), 0.0
    for _ in range(60):
        s = _tick(link, veh, [20.0, 0.0, 0.0], [0, 0, 0], 3.0, dt=0.1)
        assert np.linalg.norm(s.velocity[:2]) <= 1.0 + 1e-6
        assert np.linalg.norm(s.velocity - prev_v) <= 2.0 * 0.1 + 1e-6
        assert abs(s.yaw - prev_yaw) <= 0.5 * 0.1 + 1e-6
        prev_v, prev_yaw = s.velocity, s.yaw


def test_collision_is_reported(pair):
    link, make = pair
    wall_x = 1.0  # a wall at x = 1: distance is 1 - x
    veh = make((0.0, 0.0, 1.0), distance_fn=lambda p: abs(wall_x - p[0]))
    link.arm()
    for _ in range(120):
        s = _tick(link, veh, [2.0, 0.0, 1.0], [0, 0, 0], 0.0)
    assert veh.collisions == 1  # one contact, counted once
    assert any("collision" in t for t in s.statustext)


def test_burst_is_not_dropped(pair):
    """The reader thread drains the socket: a burst of 2000 setpoints all arrive."""
    link, make = pair
    veh = make()
    for k in range(2000):
        link.send_setpoint(np.array([k * 1e-3, 0.0, 1.0]), np.zeros(3), 0.0)
    veh.wait_setpoints(2000, timeout=10.0)
    assert veh.n_setpoints == 2000
    assert veh.sp_position[0] == pytest.approx(1.999, abs=1e-4)


def test_bad_setpoint_rejected(pair):
    from shared.errors import InputError

    link, make = pair
    make()
    with pytest.raises(InputError):
        link.send_setpoint(np.array([np.nan, 0, 0]), np.zeros(3), 0.0)
    assert link.n_setpoints_sent == 0
