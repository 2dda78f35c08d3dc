"""ExplorationPlanner.replan on hand-made maps: which frontier clusters get a viewpoint, and when it gives up."""

from __future__ import annotations

import numpy as np

from edge.explore.occupancy import FREE, OCCUPIED, UNKNOWN
from edge.explore.planner import ExplorationPlanner, PlannerConfig
from shared.camera import Camera


def _planner(state: np.ndarray, hi: tuple[float, float, float], **config) -> ExplorationPlanner:
    """A planner whose map holds ``state`` (UNKNOWN / FREE / OCCUPIED per voxel, 0.2 m voxels from the origin)."""
    pl = ExplorationPlanner(np.zeros(3), np.array(hi), Camera(40, 30, 20.0, 20.0, 20.0, 15.0),
                            PlannerConfig(**config), seed=0)
    assert pl.map.shape == state.shape
    pl.map.observed[:] = state != UNKNOWN
    pl.map.logodds[:] = np.where(state == OCCUPIED, 3.0, np.where(state == FREE, -2.0, 0.0))
    np.testing.assert_array_equal(pl.map.state(), state)
    return pl


def _walled_room() -> np.ndarray:
    """12 x 8 x 4 m, all seen free, a full-height wall at x = 6.0-6.2 m cutting it in two, and two unseen blobs
    above the flight band: A (x 7.0-7.6 m, east of the wall) and B (x 1.0-1.6 m, west of it)."""
    st = np.full((60, 40, 20), FREE, np.int8)
    st[30, :, :] = OCCUPIED
    st[35:38, 10:13, 15:18] = UNKNOWN  # A, z 3.0-3.6 m
    st[5:8, 33:36, 15:18] = UNKNOWN  # B
    return st


def test_viewpoints_only_where_the_vehicle_can_go():
    """The vehicle is west of the wall. Blob A is nearer but can only be seen from the east side, which no path
    reaches; B is farther and seen from the west. With a budget of one new viewpoint per replan, a planner that
    places A's viewpoint east of the wall spends the budget on it, Dijkstra then drops it, and the replan
    reports no reachable frontier; the viewpoint must instead be looked for on reachable columns only."""
    pl = _planner(_walled_room(), (12.0, 8.0, 4.0), max_new_views=1)
    here = np.array([4.0, 3.0, 1.5])
    assert np.linalg.norm(here[:2] - [7.3, 2.3]) < np.linalg.norm(here[:2] - [1.3, 6.9])  # A is nearer
    plan = pl.replan(here, 0.0)
    assert plan is not None, pl.fail_reason
    assert plan.target.position[0] < 6.0  # a viewpoint on the vehicle's side of the wall ...
    assert np.linalg.norm(plan.target.position[:2] - [1.3, 6.9]) < 4.5  # ... for B
    assert pl.reach_grid is not None and not pl.reach_grid[31:].any() and pl.reach_grid[:29].any()
    assert all(v.position[0] < 6.0 for v in plan.tour)
