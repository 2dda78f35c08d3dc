"""The flight loop: fly over MAVLink, render, map, plan, run the Match Selector online, write the mission.

One control tick (``control_dt`` of simulated time): the agent sends SET_POSITION_TARGET_LOCAL_NED from the
current B-spline, the simulated vehicle (lock-step: it waits for that setpoint) integrates its dynamics and
answers LOCAL_POSITION_NED/ATTITUDE, which the agent reads back. Every ``frame_period`` the camera renders
at the *reported* pose; the frame goes into the occupancy map, the coverage ground truth, the selector and
the dataset (every recorded frame: ``images/NNNNNN.png`` + ``depth/NNNNNN.png``, 16-bit mm). The planner
replans when a trajectory ends, and every ``replan_check`` s when the target's frontier is gone or its path
blocked. The mission ends when no frontier is reachable (or at ``max_time``), then lands.

``mode="sweep"`` flies the lawn-mower baseline instead: rows ``sweep_spacing`` apart across the reachable
space at mid-band altitude, facing along each row, legs joined by Dijkstra paths on the ground-truth free
grid (the sweep knows the space; the explorer does not).

Outputs (``DIR``): ``transforms.json`` (nerfstudio, with depth), ``images/``, ``depth/``, ``pairs.json``,
``mission.json`` ``{coverage, path_length_m, flight_time_s, n_frames, n_keyframes, collisions,
replan_ms_p95, ...}`` and ``map.png``.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from edge.autopilot import AutopilotLink, free_udp_port
from edge.explore.paths import BandConfig, GridGraph, nearest_free, shortcut
from edge.explore.planner import ExplorationPlanner, Plan, PlannerConfig
from edge.explore.trajectory import BSpline, plan_trajectory
from edge.sim.camera import CameraConfig, RGBDCamera, vehicle_camera_pose
from edge.sim.coverage import CoverageConfig, CoverageModel
from edge.sim.vehicle import SimVehicle, VehicleConfig
from edge.sim.world import World, load_world
from shared.errors import InputError
from shared.pairs import PairSet, bridge_components


@dataclass
class MissionConfig:
    world: str = "warehouse"
    max_time: float = 600.0  # simulated seconds of flight
    seed: int = 0
    start: tuple[float, float] | None = None  # (x, y); None: the reachable cell nearest the world's centre
    takeoff_altitude: float = 1.6
    control_dt: float = 0.1
    frame_period: float = 0.25  # at 0.5 s neighbouring frames overlap too little (benchmarks/explore.py --pairs)
    replan_check: float = 1.0
    handover: float = 0.5  # replan this long before a trajectory ends
    record_above: float = 0.5  # metres above the floor before frames are recorded
    initial_spin: bool = True
    mode: str = "explore"  # "explore" | "sweep"
    sweep_spacing: float = 3.0
    selector: bool = True
    write_images: bool = True
    camera: CameraConfig = field(default_factory=CameraConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    vehicle: VehicleConfig = field(default_factory=VehicleConfig)
    coverage: CoverageConfig = field(default_factory=CoverageConfig)

    def __post_init__(self) -> None:
        if self.mode not in ("explore", "sweep"):
            raise InputError(f"mission mode must be 'explore' or 'sweep', got {self.mode!r}")
        if not np.isfinite(self.max_time) or self.max_time <= 0:
            raise InputError(f"--max-time must be a positive number of seconds, got {self.max_time}")


@dataclass
class MissionResult:
    summary: dict
    out_dir: Path | None
    coverage_curve: list[tuple[float, float]]
    trajectory: np.ndarray
    viewpoints: list[np.ndarray]


class _Progress:
    """Progress over simulated seconds (:func:`shared.progress.progress`: a bar on a terminal, lines in a log)."""

    def __init__(self, total: float, desc: str, enabled: bool):
        from shared.progress import progress

        self.bar = progress(total=round(total), desc=desc, unit="sim s", enabled=enabled)

    def update(self, t: float, **info) -> None:
        self.bar.n = min(round(t), self.bar.total)
        self.bar.set_postfix(info, refresh=False)
        self.bar.refresh()

    def close(self) -> None:
        self.bar.close()


def _default_start(cov: CoverageModel, world: World) -> np.ndarray:
    lo, hi = world.bounds
    centre = 0.5 * (lo + hi)
    ij = np.argwhere(cov.reach_cells)
    if len(ij) == 0:
        raise InputError(f"world {world.path}: no free space in the flight band")
    xy = cov.lo[:2] + (ij + 0.5) * cov.cell
    # a cell with room around it (clearance >= 1 m) nearest the centre
    from scipy import ndimage

    clear = ndimage.distance_transform_edt(cov.reach_cells)[tuple(ij.T)] * cov.cell
    d = np.linalg.norm(xy - centre[:2], axis=1) + np.where(clear >= 1.0, 0.0, 1e3)
    return xy[int(np.argmin(d))]


class Mission:
    """World, camera, vehicle, link, planner and recorder of one flight."""

    def __init__(self, config: MissionConfig, out_dir: str | Path | None, progress: bool = True):
        self.config = c = config
        self.out = Path(out_dir) if out_dir is not None else None
        self.progress = progress
        self.world = load_world(c.world)
        self.cam = RGBDCamera(self.world, c.camera, seed=c.seed)
        lo, hi = self.world.bounds
        self.lo, self.hi = lo.copy(), hi.copy()
        self.lo[2] = max(lo[2], 0.0)
        band: BandConfig = c.planner.band
        self.band = band
        probe = np.array([0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), 0.0]) if c.start is None else np.array(
            [c.start[0], c.start[1], 0.0])
        self.coverage = CoverageModel(self.cam, self.lo, self.hi, probe, band, c.coverage, seed=c.seed)
        start_xy = _default_start(self.coverage, self.world) if c.start is None else np.asarray(c.start, float)
        self.start = np.array([start_xy[0], start_xy[1], 0.0])
        self.planner = ExplorationPlanner(self.lo, self.hi, self.cam.camera, c.planner, seed=c.seed)
        self.selector = None
        if c.selector:
            from edge.selector import MatchSelector

            self.selector = MatchSelector()
        self.names: list[str] = []
        self.depth_names: list[str] = []
        self.poses: list[np.ndarray] = []
        self.track: list[np.ndarray] = []
        self.viewpoints: list[np.ndarray] = []
        self.curve: list[tuple[float, float]] = []
        self.t = 0.0
        self.next_frame = 0.0
        self.fail_log: list[str] = []

    # ------------------------------------------------------------------ plumbing
    def _connect(self) -> None:
        port = free_udp_port()
        self.link = AutopilotLink(f"udpin:127.0.0.1:{port}")
        yaw0 = float(np.random.default_rng(self.config.seed).uniform(-np.pi, np.pi))
        self.vehicle = SimVehicle(f"udpout:127.0.0.1:{port}", self.start, yaw0, self.config.vehicle,
                                  distance_fn=lambda p: float(self.cam.distance(p[None])[0]))
        self.link.wait_heartbeat(5.0)
        self.vehicle.send_state()
        self.state = self.link.wait_state(0, 5.0)

    def _tick(self, position: np.ndarray, velocity: np.ndarray, yaw: float) -> None:
        c = self.config
        self.link.send_setpoint(position, velocity, yaw, int(self.t * 1000))
        self.vehicle.wait_setpoints(self.link.n_setpoints_sent)
        self.vehicle.step(c.control_dt)
        self.t = round(self.t + c.control_dt, 9)
        self.state = self.link.wait_state(int(round(self.t * 1000)))
        self.track.append(self.state.position.copy())
        if self.t + 1e-9 >= self.next_frame:
            self.next_frame = self.next_frame + c.frame_period
            if self.state.position[2] >= c.record_above:  # record once airborne
                self._frame()

    def _frame(self) -> None:
        s = self.state
        c2w = vehicle_camera_pose(s.position, s.yaw)
        rgb, depth = self.cam.render(c2w)
        self.planner.integrate(depth, c2w, s.position)
        self.coverage.observe(self.cam.last_clean_depth, c2w)
        k = len(self.names)
        name, dname = f"images/{k:06d}.png", f"depth/{k:06d}.png"
        if self.out is not None and self.config.write_images:
            from shared.images import save_depth, save_image

            save_image(self.out / name, rgb)
            save_depth(self.out / dname, depth, 1000.0)
        if self.selector is not None:
            self.selector.add_frame(rgb, name)
        self.names.append(name)
        self.depth_names.append(dname)
        self.poses.append(c2w)
        self.curve.append((self.t, self.coverage.coverage))

    def _hover_until(self, pos: np.ndarray, yaw: float, done, limit: float) -> None:
        t_end = self.t + limit
        while self.t < t_end and not done():
            self._tick(pos, np.zeros(3), yaw)

    def _follow(self, traj: BSpline, t0: float, t_end: float | None = None, check=None,
                until_max_time: bool = True) -> bool:
        """Fly ``traj`` (started at mission time ``t0``); False when ``check`` asked to stop early."""
        end = t0 + traj.duration if t_end is None else t_end
        next_check = self.t + self.config.replan_check
        while self.t < end - 1e-9 and (self.t < self.config.max_time or not until_max_time):
            q = traj.evaluate(self.t + self.config.control_dt - t0)
            dq = traj.evaluate(self.t + self.config.control_dt - t0, 1)
            self._tick(q[:3], dq[:3], float(q[3]))
            if check is not None and self.t >= next_check:
                next_check = self.t + self.config.replan_check
                if not check():
                    return False
        return True

    # ------------------------------------------------------------------ flight
    def _takeoff(self) -> None:
        c = self.config
        if self.link.arm() != 0:
            raise InputError("vehicle refused to arm")
        alt = max(c.takeoff_altitude, self.band.z_lo)
        if self.link.takeoff(alt) != 0:
            raise InputError("vehicle refused to take off")
        target = self.start + np.array([0.0, 0.0, alt])
        self._hover_until(target, self.state.yaw, lambda: abs(self.state.position[2] - alt) < 0.05, 15.0)
        if c.initial_spin:
            yaw0 = self.state.yaw
            rate = 0.9 * c.planner.limits.yaw_max
            n = int(np.ceil(2 * np.pi / (rate * c.control_dt)))
            for k in range(1, n + 1):
                if self.t >= c.max_time:  # --max-time bounds the look-around too
                    break
                self._tick(target, np.zeros(3), yaw0 + k * rate * c.control_dt)

    def _explore(self, bar: _Progress) -> str:
        c = self.config
        plan: Plan | None = None
        fails = 0
        while self.t < c.max_time:
            s = self.state
            vel = s.velocity if plan is not None else None
            plan = self.planner.replan(s.position, s.yaw, vel)
            if plan is None and self.planner.stranded:
                # the map now says the vehicle's own column is not safe: go back the way it came
                self.fail_log.append(f"t={self.t:.1f} {self.planner.fail_reason}: retracing")
                fails += 1
                if fails <= 4 and self._retrace():
                    continue
            if plan is None:
                # nothing reachable: look around once more before giving up
                self.fail_log.append(f"t={self.t:.1f} {self.planner.fail_reason}")
                fails += 1
                if fails > 3:
                    return "no reachable frontier"
                yaw0 = s.yaw
                self._follow(plan_trajectory(s.position[None], yaw0, yaw0 + np.pi, c.planner.limits), self.t)
                continue
            fails = 0
            self.viewpoints.append(plan.target.position.copy())
            plan.t0 = self.t
            # hand over to the next plan just before the end, in motion (no stop at every viewpoint)
            t_end = plan.t0 + max(plan.trajectory.duration - c.handover, c.control_dt)
            reached = self._follow(plan.trajectory, plan.t0, t_end,
                                   check=lambda p=plan: self.planner.target_still_useful(p))
            if reached:
                self.planner.mark_reached(plan)
            bar.update(self.t, cov=f"{self.coverage.coverage:.3f}", frames=len(self.names),
                       replans=len(self.planner.replan_ms))
        return "max time"

    def _sweep_legs(self) -> list[np.ndarray]:
        """Lawn-mower rows over the reachable ground-truth cells, as a list of waypoint polylines."""
        cov, c = self.coverage, self.config
        cells = cov.reach_cells
        from scipy import ndimage

        clear = ndimage.distance_transform_edt(cells) * cov.cell
        safe = cells & (clear > 0.3)
        nx, ny = cells.shape
        step = max(1, int(round(c.sweep_spacing / cov.cell)))
        z = 0.5 * (self.band.z_lo + self.band.z_hi)
        stops = []
        for r, i in enumerate(range(step // 2, nx, step)):
            js = np.nonzero(safe[i])[0]
            if len(js) == 0:
                continue
            a, b = (js[0], js[-1]) if r % 2 == 0 else (js[-1], js[0])
            stops += [(i, a), (i, b)]
        graph = GridGraph(safe, cov.cell)
        legs = []
        here = nearest_free(safe, tuple(np.floor((self.state.position[:2] - cov.lo[:2]) / cov.cell).astype(int)))
        for stop in stops:
            if here is None:
                break
            _, pred = graph.dijkstra([graph.node(here)])
            cells_path = graph.path(pred[0], graph.node(here), graph.node(stop))
            if not cells_path:
                continue
            cells_path = shortcut(safe, cells_path)
            xy = cov.lo[:2] + (np.array(cells_path, float) + 0.5) * cov.cell
            legs.append(np.column_stack([xy, np.full(len(xy), z)]))
            here = stop
        return legs

    def _sweep(self, bar: _Progress) -> str:
        c = self.config
        for leg in self._sweep_legs():
            if self.t >= c.max_time:
                return "max time"
            s = self.state
            way = np.vstack([s.position[None], leg])
            d = way[-1, :2] - way[-2, :2] if len(way) >= 2 else np.zeros(2)
            heading = float(np.arctan2(d[1], d[0])) if np.linalg.norm(d) > 1e-6 else s.yaw
            # face along the row first, then fly it
            self._follow(plan_trajectory(s.position[None], s.yaw, heading, c.planner.limits), self.t)
            traj = plan_trajectory(way, self.state.yaw, heading, c.planner.limits)
            self._follow(traj, self.t)
            bar.update(self.t, cov=f"{self.coverage.coverage:.3f}", frames=len(self.names))
        return "sweep done"

    def _retrace(self) -> bool:
        """Fly back along the recorded track to the latest point over a traversable column (the track is where
        the vehicle has safely been). False when no such point exists."""
        trav = self.planner.trav
        if trav is None or not self.track:
            return False
        pts = np.array(self.track)
        ok = np.array([trav[self.planner.cell_of(p)] for p in pts[::-1]])
        ok[:3] = False  # at least a few steps back
        if not ok.any():
            return False
        k = len(pts) - 1 - int(np.argmax(ok))
        back = pts[k:][::-1]
        keep = [0]
        for i in range(1, len(back)):  # thin the track to ~0.3 m spacing
            if np.linalg.norm(back[i] - back[keep[-1]]) >= 0.3 or i == len(back) - 1:
                keep.append(i)
        way = np.vstack([self.state.position[None], back[keep]])
        self._follow(plan_trajectory(way, self.state.yaw, self.state.yaw, self.config.planner.limits), self.t)
        return True

    def _return_home(self) -> None:
        """Fly back over the take-off spot (a column known free down to the floor) before landing."""
        home = self.start + np.array([0.0, 0.0, self.state.position[2]])
        trav = self.planner.trav
        if trav is None or np.linalg.norm(self.state.position[:2] - home[:2]) < 0.3:
            return
        graph = GridGraph(trav, self.planner.map.voxel)
        a = nearest_free(trav, self.planner.cell_of(self.state.position), 2)
        if a is None and self._retrace():
            a = nearest_free(trav, self.planner.cell_of(self.state.position), 2)
        b = nearest_free(trav, self.planner.cell_of(home), 2)
        if a is None or b is None:
            return
        _, pred = graph.dijkstra([graph.node(a)])
        cells = graph.path(pred[0], graph.node(a), graph.node(b))
        if not cells:
            return
        xy = np.array([self.planner.cell_center(q) for q in shortcut(trav, cells)])
        xy[-1] = home[:2]
        way = np.vstack([self.state.position[None], np.column_stack([xy, np.full(len(xy), home[2])])])
        self._follow(plan_trajectory(way, self.state.yaw, self.state.yaw, self.config.planner.limits), self.t,
                     until_max_time=False)

    def _land(self) -> None:
        self.link.land()
        pos = self.state.position.copy()
        pos[2] = 0.0
        self._hover_until(pos, self.state.yaw, lambda: self.state.position[2] < 0.05, 20.0)

    def run(self) -> MissionResult:
        c = self.config
        wall0 = time.perf_counter()
        self._connect()
        bar = _Progress(c.max_time, f"simulate ({c.mode})", self.progress)
        try:
            self._takeoff()
            t_takeoff = 0.0
            ended = self._explore(bar) if c.mode == "explore" else self._sweep(bar)
            t_flight = self.t - t_takeoff
            coverage = self.coverage.coverage  # the job's; frames on the way home are kept but not counted
            if c.mode == "explore":
                self._return_home()
            t_return = self.t - t_takeoff - t_flight
            self._land()
        finally:
            bar.close()
            self.link.close()
            self.vehicle.close()
        self.curve = [q for q in self.curve if q[0] <= t_flight + 1e-9]
        track = np.array(self.track) if self.track else np.zeros((0, 3))
        ms = np.array(self.planner.replan_ms) if self.planner.replan_ms else np.zeros(1)
        summary = {
            "coverage": round(coverage, 4),
            "path_length_m": round(float(np.linalg.norm(np.diff(track, axis=0), axis=1).sum()) if len(track) > 1
                                   else 0.0, 3),
            "flight_time_s": round(t_flight, 2),
            "return_time_s": round(t_return, 2),
            "n_frames": len(self.names),
            "n_keyframes": len(self.selector.keyframes) if self.selector is not None else 0,
            "collisions": int(self.vehicle.collisions),
            "collision_reports": [m for m in self.state.statustext if "collision" in m],
            "replan_ms_p95": round(float(np.percentile(ms, 95)), 2),
            "replan_ms_mean": round(float(ms.mean()), 2),
            "n_replans": len(self.planner.replan_ms),
            "replan_ms_all": [round(float(x), 2) for x in self.planner.replan_ms],
            "replan_stage_ms": {k: round(float(np.mean([st.get(k, 0.0) for st in self.planner.stage_ms])), 2)
                                for k in (self.planner.stage_ms[0] if self.planner.stage_ms else {})},
            "coverage_per_min": round(coverage / max(t_flight / 60.0, 1e-9), 4),
            "ended": ended,
            "replan_failures": self.fail_log,
            "mode": c.mode,
            "world": str(self.world.path),
            "seed": c.seed,
            "start": [round(float(x), 3) for x in self.start],
            "wall_s": round(time.perf_counter() - wall0, 2),
            "reachable_samples": int(self.coverage.reachable.sum()),
            "coverage_curve": [[round(t, 2), round(v, 4)] for t, v in self.curve[::max(1, len(self.curve) // 200)]],
            "camera": asdict(c.camera),
            "band": asdict(self.band),
            "limits": asdict(c.planner.limits),
        }
        if self.out is not None:
            self._write(summary, track)
        return MissionResult(summary, self.out, list(self.curve), track, list(self.viewpoints))

    # ------------------------------------------------------------------ outputs
    def _write(self, summary: dict, track: np.ndarray) -> None:
        from shared.datasets import write_transforms
        from shared.pairs import sliding_window_pairs

        out = self.out
        out.mkdir(parents=True, exist_ok=True)
        cams = [self.cam.camera] * len(self.names)
        write_transforms(out / "transforms.json", self.names, np.array(self.poses).reshape(-1, 4, 4), cams,
                         extra={"depth_unit_scale_factor": 0.001, "source": "exploregs simulate",
                                "world": str(self.world.path)},
                         depth_names=self.depth_names)
        if self.selector is not None:
            ps = bridge_components(self.selector.pair_set())
        else:
            ps = PairSet(list(self.names), sliding_window_pairs(len(self.names), 2), "sequential", {})
        summary["n_pairs"] = len(ps.pairs)
        summary["pairs_per_keyframe"] = round(len(ps.pairs) / max(len(ps.keyframes), 1), 3)
        summary["bridged_pairs"] = len(ps.extra.get("bridged_pairs", []))
        ps.save(out / "pairs.json")
        (out / "mission.json").write_text(json.dumps(summary, indent=2))
        self._write_map(out / "map.png", track)

    def _write_map(self, path: Path, track: np.ndarray) -> None:
        import cv2

        from edge.explore.occupancy import FREE, OCCUPIED
        from edge.explore.paths import band_slice

        omap = self.planner.map
        state = omap.state()
        col = state[:, :, band_slice(omap, self.band)]
        occ = (col == OCCUPIED).any(axis=2)
        free = (col == FREE).any(axis=2) & ~occ
        img = np.full(occ.shape + (3,), 160, np.uint8)
        img[free] = 255
        img[occ] = 40
        # rows = -y (north up), cols = x
        img = np.transpose(img, (1, 0, 2))[::-1].copy()
        s = 4
        img = cv2.resize(img, (img.shape[1] * s, img.shape[0] * s), interpolation=cv2.INTER_NEAREST)

        def px(p: np.ndarray) -> tuple[int, int]:
            x = (p[0] - omap.lo[0]) / omap.voxel * s
            y = (omap.shape[1] - (p[1] - omap.lo[1]) / omap.voxel) * s
            return int(round(x)), int(round(y))

        if len(track) > 1:
            pts = np.array([px(p) for p in track[::2]], np.int32)
            cv2.polylines(img, [pts], False, (200, 80, 0), 1, cv2.LINE_AA)
        for v in self.viewpoints:
            cv2.circle(img, px(v), 3, (0, 0, 220), -1)
        cv2.circle(img, px(self.start), 5, (0, 160, 0), 2)
        cv2.putText(img, f"coverage {self.coverage.coverage:.2f}", (5, 15), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                    (0, 0, 0), 1)
        cv2.imwrite(str(path), img)


def run_mission(config: MissionConfig, out_dir: str | Path | None = None, progress: bool = True) -> MissionResult:
    """Fly one mission and (when ``out_dir`` is given) write its dataset; see the module docstring."""
    return Mission(config, out_dir, progress).run()
