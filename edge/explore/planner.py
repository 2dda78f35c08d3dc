"""The exploration planner: map -> frontiers -> viewpoints -> ATSP tour -> B-spline to the first viewpoint.

Each :meth:`ExplorationPlanner.replan` rebuilds the frontier clusters from the current map, gives each a
viewpoint on a traversable column that a path from the vehicle reaches (viewpoints are cached per cluster: a
cluster whose voxels did not change keeps its viewpoint), runs Dijkstra on the traversability grid from the
vehicle and from every viewpoint (``dis`` of Eq. 1, plus the altitude change), solves the open ATSP from the
vehicle, and fits a B-spline along the shortcut grid path to the first viewpoint of the tour. Exploration ends
when no viewpoint is reachable. A cluster whose viewpoint was reached but that is still a frontier afterwards
(it cannot be seen from the band) is marked exhausted and not targeted again.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from edge.explore.config import PlannerConfig
from edge.explore.frontiers import FrontierCluster, cluster_frontiers, fill_holes, frontier_mask
from edge.explore.occupancy import FREE, OccupancyMap
from edge.explore.paths import GridGraph, nearest_free, shortcut, traversable_grid
from edge.explore.tour import cost_matrix, eq1_cost, solve_atsp
from edge.explore.trajectory import BSpline, plan_trajectory
from edge.explore.viewpoints import Viewpoint, best_viewpoint, known_free_at
from shared.camera import Camera


@dataclass
class Plan:
    trajectory: BSpline
    target: Viewpoint
    tour: list[Viewpoint]
    path: np.ndarray  # (M, 3) waypoints the spline follows
    ms: float
    t0: float = 0.0  # mission time the trajectory starts at


class ExplorationPlanner:
    """Holds the occupancy map and plans the next trajectory."""

    def __init__(self, lo: np.ndarray, hi: np.ndarray, camera: Camera, config: PlannerConfig | None = None,
                 seed: int = 0):
        self.config = config or PlannerConfig()
        self.camera = camera
        self.map = OccupancyMap(lo, hi, self.config.map)
        self.rng = np.random.default_rng(seed)
        self.replan_ms: list[float] = []
        self.stage_ms: list[dict[str, float]] = []
        self.fail_reason = ""
        self.stranded = False
        self.exhausted: list[np.ndarray] = []
        self._vp_cache: dict[bytes, tuple[np.ndarray, int, Viewpoint | None]] = {}
        self.clusters: list[FrontierCluster] = []
        self.trav: np.ndarray | None = None
        self.reach_grid: np.ndarray | None = None  # traversable columns connected to the vehicle (last replan)
        self.last_plan: Plan | None = None
        # import the solvers now, not inside the first timed replan
        import ortools.constraint_solver.pywrapcp  # noqa: F401
        import scipy.ndimage  # noqa: F401
        import scipy.sparse.csgraph  # noqa: F401

    # ------------------------------------------------------------------ map
    def integrate(self, depth: np.ndarray, c2w: np.ndarray, vehicle_position: np.ndarray | None = None) -> None:
        self.map.integrate_depth(depth, self.camera, c2w)
        if vehicle_position is not None:
            self.map.clear_sphere(vehicle_position, self.config.clear_radius)

    def cell_of(self, p: np.ndarray) -> tuple[int, int]:
        ij = np.floor((np.asarray(p)[:2] - self.map.lo[:2]) / self.map.voxel).astype(int)
        return int(ij[0]), int(ij[1])

    def cell_center(self, ij: tuple[int, int]) -> np.ndarray:
        return self.map.lo[:2] + (np.asarray(ij, dtype=np.float64) + 0.5) * self.map.voxel

    @property
    def k_top(self) -> int:
        """Voxel layers that can hold a useful frontier: up to the highest altitude the level camera sees well
        from the band (``z_hi + max_range * sin(margin * vfov / 2)``)."""
        v = self.config.view
        z_top = self.config.band.z_hi + v.max_range * np.sin(v.fov_margin * v.vfov / 2)
        return int(np.clip(np.ceil((z_top - self.map.lo[2]) / self.map.voxel), 1, self.map.shape[2]))

    def frontier_state(self, state: np.ndarray) -> np.ndarray:
        """The map as frontier detection sees it: gaps between sparse rays filled (:func:`fill_holes`) below
        :attr:`k_top`."""
        k = self.k_top
        f = state.copy()
        f[:, :, :k] = fill_holes(state[:, :, :k + 1])[:, :, :k]
        return f

    def frontier_mask(self, fstate: np.ndarray) -> np.ndarray:
        """Frontier voxels of the layers below :attr:`k_top` (shape ``(nx, ny, k_top)``)."""
        k = self.k_top
        return frontier_mask(fstate[:, :, :k + 1])[:, :, :k]

    def frontier_clusters(self, fstate: np.ndarray) -> list[FrontierCluster]:
        """Frontier clusters below :attr:`k_top`."""
        return cluster_frontiers(self.frontier_mask(fstate), self.map.lo, self.map.voxel, self.config.min_cluster,
                                 self.config.cluster_block)

    # ------------------------------------------------------------------ planning
    def _viewpoints(self, clusters: list[FrontierCluster], state: np.ndarray, trav: np.ndarray,
                    position: np.ndarray, free: np.ndarray | None = None) -> list[Viewpoint]:
        """One viewpoint per cluster. A cluster seen before (same voxels, or a mean within ``reuse_radius``
        and a size within 25 %) keeps its viewpoint while that stays traversable; new ones are evaluated
        nearest first, at most ``max_new_views`` per replan (the rest wait for the next one) - unless no viewpoint has
        been found yet: then evaluation goes on, so an empty result really means no frontier is reachable.
        ``trav`` must hold only columns the vehicle can reach (:meth:`replan` passes :attr:`reach_grid`):
        otherwise a viewpoint in a part of the grid cut off from the vehicle counts as found, ends the
        evaluation of the clusters after it, and is then dropped by Dijkstra, which leaves the tour empty while
        reachable frontiers remain (seed 2 of the warehouse stopped at 0.89 coverage this way)."""
        cfg = self.config
        n_new = 0
        old = self._vp_cache
        old_means = np.array([m for m, _, _ in old.values()]) if old else np.zeros((0, 3))
        old_items = list(old.values())
        cache: dict[bytes, tuple[np.ndarray, int, Viewpoint | None]] = {}
        vps = []
        order = np.argsort([np.linalg.norm(c.mean[:2] - position[:2]) for c in clusters])
        for k in order:
            c = clusters[k]
            if any(np.linalg.norm(c.mean - e) < cfg.exhausted_radius for e in self.exhausted):
                continue
            found, vp = False, None
            if c.key in old:
                found, vp = True, old[c.key][2]
            elif len(old_means):
                d = np.linalg.norm(old_means - c.mean, axis=1)
                j = int(np.argmin(d))
                if d[j] < cfg.reuse_radius and 0.8 <= c.size / max(old_items[j][1], 1) <= 1.25:
                    found, vp = True, old_items[j][2]
            if found and vp is not None and (not trav[self.cell_of(vp.position)] or (
                    free is not None and not known_free_at(vp.position[None], free, self.map)[0])):
                found = False
            if not found:
                if n_new >= cfg.max_new_views and vps:
                    continue  # over budget: later clusters wait (but never leave the tour empty)
                n_new += 1
                vp = best_viewpoint(c, int(k), state, self.map, trav, cfg.band, cfg.view, self.rng, free)
            cache[c.key] = (c.mean, c.size, vp)
            if vp is not None:
                vp = Viewpoint(vp.position, vp.yaw, vp.utility, int(k))
                vps.append(vp)
        self._vp_cache = cache
        return vps

    def replan(self, position: np.ndarray, yaw: float, velocity: np.ndarray | None = None) -> Plan | None:
        """The next trajectory from ``position``/``yaw`` (ENU), or None when no frontier is reachable."""
        t_start = time.perf_counter()
        stages: dict[str, float] = {}
        t_lap = [t_start]

        def lap(name: str) -> None:
            now = time.perf_counter()
            stages[name] = (now - t_lap[0]) * 1000
            t_lap[0] = now

        cfg = self.config
        state = self.map.state()
        trav = traversable_grid(state, self.map, cfg.band)
        lap("grid")
        start_cell = self.cell_of(position)
        snapped = nearest_free(trav, start_cell, max_r=2)  # the first leg to it is not checked: keep it short
        self.stranded = False
        self.trav = trav
        fstate = self.frontier_state(state)
        clusters = self.frontier_clusters(fstate)
        self.clusters = clusters
        lap("frontiers")
        if snapped is None:
            self.replan_ms.append((time.perf_counter() - t_start) * 1000)
            self.fail_reason = "vehicle not on a traversable column"
            self.stranded = True
            return None
        # viewpoints only on columns reachable from the vehicle: a viewpoint in another component of the grid
        # would count as "found", stop the evaluation of further clusters, and then be dropped by Dijkstra
        graph = GridGraph(trav, self.map.voxel)
        src = graph.node(snapped)
        d_src, p_src = graph.dijkstra([src])  # also the tour's first row below
        reach_grid = np.isfinite(d_src[0]).reshape(trav.shape)
        self.reach_grid = reach_grid
        vps = self._viewpoints(clusters, fstate, reach_grid, np.asarray(position, dtype=np.float64), state == FREE)
        lap("viewpoints")
        plan = None
        if vps:
            # the cheapest viewpoints by Eq. 1 with straight-line distance (a lower bound) go into the tour
            yaws0 = np.array([v.yaw for v in vps])
            straight = np.array([np.linalg.norm(v.position - position) for v in vps])
            keep = np.argsort(eq1_cost(straight, yaw, yaws0, cfg.limits.v_max, cfg.limits.yaw_max))
            vps = [vps[i] for i in keep[:cfg.max_viewpoints]]
            nodes = [src] + [graph.node(self.cell_of(v.position)) for v in vps]
            dall = np.vstack([d_src, graph.dijkstra(nodes[1:])[0]])
            lap("dijkstra")
            reach = np.isfinite(dall[0, nodes[1:]])
            sel = [0] + [i + 1 for i in np.nonzero(reach)[0]]
            vps = [vps[i - 1] for i in sel[1:]]
            nodes = [nodes[i] for i in sel]
            dis = dall[np.ix_(sel, nodes)]
            if vps:
                zs = np.array([position[2]] + [v.position[2] for v in vps])
                dis = np.sqrt(dis ** 2 + (zs[:, None] - zs[None, :]) ** 2)
                dis[~np.isfinite(dis)] = 1e4
                yaws = np.array([yaw] + [v.yaw for v in vps])
                order = solve_atsp(cost_matrix(dis, yaws, cfg.limits.v_max, cfg.limits.yaw_max), cfg.tsp_time_ms,
                                   guided=cfg.tsp_guided)
                lap("tour")
                tour = [vps[i - 1] for i in order[1:]]
                target = tour[0]
                path_cells = shortcut(trav, graph.path(p_src[0], src, graph.node(self.cell_of(target.position))))
                xy = np.array([self.cell_center(c) for c in path_cells])
                xy[-1] = target.position[:2]
                seg = np.linalg.norm(np.diff(np.vstack([position[:2], xy]), axis=0), axis=1)
                frac = np.cumsum(seg) / max(seg.sum(), 1e-9)
                z = position[2] + frac * (target.position[2] - position[2])
                way = np.vstack([np.asarray(position, dtype=np.float64)[None], np.column_stack([xy, z])])
                traj = plan_trajectory(way, yaw, target.yaw, cfg.limits, velocity)
                plan = Plan(traj, target, tour, way, 0.0)
                lap("trajectory")
        if plan is None:
            self.fail_reason = f"no reachable viewpoint ({len(clusters)} clusters, {len(vps)} viewpoints)"
        ms = (time.perf_counter() - t_start) * 1000
        self.stage_ms.append(stages)
        self.replan_ms.append(ms)
        if plan is not None:
            plan.ms = ms
        self.last_plan = plan
        return plan

    def mark_reached(self, plan: Plan) -> None:
        """The vehicle reached ``plan.target``: its cluster, if still a frontier later, is not targeted again."""
        if 0 <= plan.target.cluster < len(self.clusters):
            self.exhausted.append(self.clusters[plan.target.cluster].mean.copy())

    def target_still_useful(self, plan: Plan, state: np.ndarray | None = None) -> bool:
        """Whether the current target's frontier is still there and its path still traversable."""
        state = self.map.state() if state is None else state
        trav = traversable_grid(state, self.map, self.config.band)
        for p in plan.path[1:]:
            ij = self.cell_of(p)
            if not trav[ij]:
                return False
        if not (0 <= plan.target.cluster < len(self.clusters)):
            return False
        vox = self.clusters[plan.target.cluster].voxels
        still = self.frontier_mask(self.frontier_state(state))[tuple(vox.T)].mean()
        return bool(still > 0.3)
