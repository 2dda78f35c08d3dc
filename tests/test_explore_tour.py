"""The ATSP tour (OR-Tools against brute force, Eq. 1) and the B-spline trajectory limits."""

from __future__ import annotations

import numpy as np
import pytest

from edge.explore.tour import cost_matrix, eq1_cost, solve_atsp, solve_atsp_brute_force, tour_cost, yaw_diff
from edge.explore.trajectory import BSpline, TrajectoryLimits, plan_trajectory
from shared.errors import InputError


def test_eq1_cost_known_values():
    assert eq1_cost(3.0, 0.0, 0.5) == pytest.approx(3.0)  # distance dominates
    assert eq1_cost(0.5, 0.0, 2.0) == pytest.approx(2.0)  # yaw dominates
    assert eq1_cost(1.0, 3.0, -3.0, v_max=1.0, yaw_max=1.0) == pytest.approx(1.0)  # wrapped: 2pi - 6 < 1
    assert eq1_cost(2.0, 0.0, 0.0, v_max=0.5) == pytest.approx(4.0)
    assert yaw_diff(np.pi - 0.1, -np.pi + 0.1) == pytest.approx(0.2)


@pytest.mark.parametrize("n_views", [3, 5, 8])
def test_atsp_matches_brute_force(n_views: int):
    rng = np.random.default_rng(n_views)
    for _ in range(4):
        n = n_views + 1
        pts = rng.uniform(0, 10, (n, 2))
        dis = np.linalg.norm(pts[:, None] - pts[None], axis=2) * rng.uniform(1.0, 1.6, (n, n))  # asymmetric
        c = cost_matrix(dis, rng.uniform(-np.pi, np.pi, n))
        best = solve_atsp_brute_force(c)
        got = solve_atsp(c, time_limit_ms=300)  # guided local search stops on wall time: room for a loaded machine
        assert got[0] == 0 and sorted(got) == list(range(n))
        assert tour_cost(c, got) == pytest.approx(tour_cost(c, best), rel=1e-6)


def test_open_path_does_not_return_home():
    # a line of viewpoints: the best open path walks to the far end and stays
    x = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    dis = np.abs(x[:, None] - x[None])
    c = cost_matrix(dis, np.zeros(5))
    assert solve_atsp(c) == [0, 1, 2, 3, 4]
    assert tour_cost(c, [0, 1, 2, 3, 4]) == pytest.approx(4.0)


def test_atsp_bad_input():
    with pytest.raises(InputError):
        solve_atsp(np.full((3, 3), np.nan))
    with pytest.raises(InputError):
        solve_atsp_brute_force(np.zeros((12, 12)))


def _check_limits(b: BSpline, lim: TrajectoryLimits) -> tuple[float, float]:
    t = np.linspace(0, b.duration, 3000)
    v = b.evaluate(t, 1)
    speed = np.linalg.norm(v[:, :3], axis=1).max()
    yaw_rate = np.abs(v[:, 3]).max()
    assert speed <= lim.v_max + 1e-9
    assert yaw_rate <= lim.yaw_max + 1e-9
    return speed, yaw_rate


def test_bspline_respects_limits_and_ends():
    lim = TrajectoryLimits()
    way = np.array([[0, 0, 1.0], [4, 0, 1.0], [4, 3, 2.0], [1, 5, 1.5]])
    b = plan_trajectory(way, 0.0, 3.0, lim)
    speed, _ = _check_limits(b, lim)
    assert speed > 0.8 * lim.v_max  # it does use the speed it may
    np.testing.assert_allclose(b.evaluate(0.0), [0, 0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(b.evaluate(b.duration)[:3], way[-1], atol=1e-9)
    assert float(yaw_diff(b.evaluate(b.duration)[3], 3.0)) == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_allclose(b.evaluate(b.duration, 1), 0.0, atol=1e-9)  # ends at rest
    # the curve stays near the polyline (convex hull of nearby control points)
    pts = b.evaluate(np.linspace(0, b.duration, 500))[:, :3]
    from edge.explore.paths import path_length

    assert path_length(pts) <= path_length(way) + 1e-6


def test_bspline_yaw_only_turn_and_wrap():
    lim = TrajectoryLimits(yaw_max=0.5)
    b = plan_trajectory(np.array([[1.0, 1.0, 1.0]]), 3.0, -3.0, lim)  # the short way round: 0.28 rad
    _check_limits(b, lim)
    assert b.duration < 2.0
    b2 = plan_trajectory(np.array([[1.0, 1.0, 1.0]]), 0.0, 3.0, lim)
    _check_limits(b2, lim)
    assert b2.duration >= 3.0 / (lim.yaw_max * lim.margin) - 1e-9


def test_bspline_derivative_matches_finite_difference():
    rng = np.random.default_rng(0)
    b = BSpline(rng.normal(size=(9, 4)), 0.3)
    t = np.linspace(0.01, b.duration - 0.01, 50)
    h = 1e-6
    fd = (b.evaluate(t + h) - b.evaluate(t - h)) / (2 * h)
    np.testing.assert_allclose(b.evaluate(t, 1), fd, atol=1e-5)
    fd2 = (b.evaluate(t + h, 1) - b.evaluate(t - h, 1)) / (2 * h)
    np.testing.assert_allclose(b.evaluate(t, 2), fd2, atol=1e-4)


def test_replan_in_motion_keeps_velocity():
    lim = TrajectoryLimits()
    v0 = np.array([0.6, 0.0, 0.0])
    b = plan_trajectory(np.array([[0, 0, 1.0], [5, 0, 1.0]]), 0.0, 0.0, lim, v_start=v0)
    np.testing.assert_allclose(b.evaluate(0.0, 1)[:3], v0, atol=1e-9)
    _check_limits(b, lim)
    # a start velocity against the path is dropped (start from rest) rather than swinging wide
    b2 = plan_trajectory(np.array([[0, 0, 1.0], [-5, 0, 1.0]]), 0.0, 0.0, lim, v_start=v0)
    np.testing.assert_allclose(b2.evaluate(0.0, 1)[:3], 0.0, atol=1e-9)


def test_trajectory_bad_input():
    with pytest.raises(InputError):
        plan_trajectory(np.array([[0, 0, np.nan]]), 0.0, 0.0, TrajectoryLimits())
    with pytest.raises(InputError):
        BSpline(np.zeros((2, 4)), 0.1)
