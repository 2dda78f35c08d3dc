"""The global tour over viewpoints: an open asymmetric TSP with the cost of Eq. 1.

``cost(a, b) = max(dis(a, b) / v_max, |yaw_b - yaw_a| / yaw_max)``, ``dis`` a collision-free path length in
the map (:mod:`edge.explore.paths`), yaw difference wrapped to [0, pi]. The tour starts at the vehicle (node
0) and need not come back: every edge into node 0 costs 0, which turns the open path into an ATSP.

Solver: Google OR-Tools' routing library (Apache-2.0), path-cheapest-arc start plus its local search under a
time limit. elkai (LKH) is faster on big instances but LKH's licence is non-commercial, so it is not used.
:func:`solve_atsp_brute_force` is the exact twin for small instances (tests).
"""

from __future__ import annotations

import itertools

import numpy as np

from shared.errors import InputError


def yaw_diff(a: float | np.ndarray, b: float | np.ndarray) -> np.ndarray:
    """|b - a| wrapped to [0, pi]."""
    d = (np.asarray(b) - np.asarray(a) + np.pi) % (2 * np.pi) - np.pi
    return np.abs(d)


def eq1_cost(dis: np.ndarray, yaw_a: np.ndarray, yaw_b: np.ndarray, v_max: float = 1.0,
             yaw_max: float = 1.0) -> np.ndarray:
    """Eq. 1: ``max(dis / v_max, |dyaw| / yaw_max)`` in seconds."""
    return np.maximum(np.asarray(dis, dtype=np.float64) / v_max, yaw_diff(yaw_a, yaw_b) / yaw_max)


def cost_matrix(dis: np.ndarray, yaws: np.ndarray, v_max: float = 1.0, yaw_max: float = 1.0) -> np.ndarray:
    """(N, N) Eq. 1 costs from an (N, N) path-length matrix and N yaws; node 0 (the start) costs 0 to enter."""
    yaws = np.asarray(yaws, dtype=np.float64)
    c = eq1_cost(dis, yaws[:, None], yaws[None, :], v_max, yaw_max)
    c[:, 0] = 0.0
    np.fill_diagonal(c, 0.0)
    return c


def tour_cost(cost: np.ndarray, order: list[int]) -> float:
    """Cost of visiting ``order`` (starting at its first node, open path)."""
    return float(sum(cost[a, b] for a, b in itertools.pairwise(order)))


def solve_atsp_brute_force(cost: np.ndarray) -> list[int]:
    """Exact open-path order from node 0 over all nodes (N <= 9)."""
    n = len(cost)
    if n > 10:
        raise InputError(f"brute-force ATSP is for small instances, got {n} nodes")
    best, best_order = np.inf, [0]
    for perm in itertools.permutations(range(1, n)):
        order = [0, *perm]
        c = tour_cost(cost, order)
        if c < best - 1e-12:
            best, best_order = c, order
    return best_order


def solve_atsp(cost: np.ndarray, time_limit_ms: int = 30, guided: bool = True) -> list[int]:
    """Open-path ATSP from node 0 with OR-Tools; returns the visiting order (starts with 0).

    ``guided``: guided local search until ``time_limit_ms``; otherwise greedy descent (stops early).
    """
    cost = np.asarray(cost, dtype=np.float64)
    n = len(cost)
    if cost.shape != (n, n) or not np.all(np.isfinite(cost)):
        raise InputError(f"ATSP cost must be a finite square matrix, got shape {cost.shape}")
    if n <= 2:
        return list(range(n))
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2

    scale = 1e6 / max(1e-9, float(cost.max()))  # integer arcs with six significant digits
    icost = np.rint(cost * scale).astype(np.int64)
    manager = pywrapcp.RoutingIndexManager(n, 1, 0)
    routing = pywrapcp.RoutingModel(manager)

    cb = routing.RegisterTransitMatrix(icost.tolist())
    routing.SetArcCostEvaluatorOfAllVehicles(cb)
    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC
    if guided:  # runs to the time limit; greedy descent stops at the first local optimum
        params.local_search_metaheuristic = routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    # greedy descent ends at its local optimum by itself; its limit is only a guard (so that a loaded machine
    # does not cut it short and make tours depend on timing)
    params.time_limit.FromMilliseconds(int(time_limit_ms if guided else max(time_limit_ms, 250)))
    sol = routing.SolveWithParameters(params)
    if sol is None:
        return list(range(n))
    order, idx = [], routing.Start(0)
    while not routing.IsEnd(idx):
        order.append(manager.IndexToNode(idx))
        idx = sol.Value(routing.NextVar(idx))
    return order
