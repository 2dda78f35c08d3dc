"""The flight loop: fly over a vehicle link, capture, map, plan, run the Match Selector online, record.

The flight takes its vehicle and camera from outside: a vehicle link (:class:`VehicleLink`: the simulated
vehicle on a lock-step clock, :class:`edge.sim.vehicle.LockstepVehicle`, or a real autopilot on the wall clock,
:class:`edge.autopilot.RealtimeVehicle`) and a frame source (:class:`FrameSource`; :mod:`edge.sim.flight` renders
the simulated one). One control tick (``control_dt``): the flight sends SET_POSITION_TARGET_LOCAL_NED from the
current B-spline and reads back the vehicle's *estimated* state. Every ``frame_period`` the camera captures; the
frame goes into the occupancy map (at the estimated pose, as a real drone would), the selector, the record and
``on_frame`` (the edge agent publishes from there). The planner replans when a trajectory ends, and every
``replan_check`` s when the target's frontier is gone or its path blocked. The mission ends when no frontier
is reachable (or at ``max_time``), flies home and lands.

Engaging follows the autopilot: PX4 gets a stream of hold setpoints before the switch to OFFBOARD, then arms
and climbs on setpoints; ArduPilot switches to GUIDED, arms and takes off with NAV_TAKEOFF.

``legs`` (the lawn-mower baseline of :mod:`edge.sim.sweep`, which reads the simulator's ground truth) replaces
exploration by flying given waypoint polylines. The record is written by :mod:`edge.record`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np

from edge.autopilot import VehicleState
from edge.explore.paths import BandConfig, GridGraph, nearest_free, shortcut
from edge.explore.planner import ExplorationPlanner, Plan
from edge.explore.trajectory import BSpline, plan_trajectory
from edge.sim.config import MissionConfig
from shared.camera import Camera
from shared.errors import InputError


@dataclass
class MissionResult:
    summary: dict
    out_dir: Path | None
    coverage_curve: list[tuple[float, float]]
    trajectory: np.ndarray
    viewpoints: list[np.ndarray]
    flight: Flight | None = None  # the flight itself (its planner map, selector, record)


@dataclass
class Capture:
    """One camera frame: RGB, z-depth (0 = none) and the camera pose the vehicle's estimate gives (OpenCV
    c2w); ``c2w_true`` is the true pose where a simulator knows it (for evaluation only), else None."""

    rgb: np.ndarray
    depth: np.ndarray
    c2w: np.ndarray
    c2w_true: np.ndarray | None = None
    encoded: tuple[str, bytes] | None = None  # (jpeg|png, bytes) of the image as recorded (a replay), if any
    depth_png: bytes | None = None  # the recorded 16-bit depth PNG in millimetres (a replay), if any


@dataclass
class RecordedFrame:
    """What :class:`Flight` hands to ``on_frame``: the capture, its index and name, and the selector's verdict."""

    index: int
    name: str
    stamp: float  # mission seconds
    capture: Capture
    camera: Camera
    new_keyframes: list[int]  # frame indices the selector made keyframes on this frame
    new_pairs: list[tuple[int, int, float]]  # (frame i, frame j, score) the selector emitted on this frame
    state: VehicleState
    features: list[KeyframeFeatures] = field(default_factory=list)  # of the new keyframes
    has_depth: bool = True
    coverage: float = float("nan")  # the simulator's coverage ground truth so far (NaN: unknown)


@dataclass
class KeyframeFeatures:
    """A keyframe's BRIEF keypoints (Nx2 px) and descriptors (Nx32 uint8) and its BoW vector."""

    index: int  # frame index
    keypoints: np.ndarray
    descriptors: np.ndarray
    bow_words: np.ndarray
    bow_weights: np.ndarray


def selector_step(selector, rgb: np.ndarray, name: str,  # noqa: ANN001
                  geometry=None) -> tuple[list[int], list[tuple[int, int, float]], list[KeyframeFeatures]]:  # noqa: ANN001
    """One frame through a :class:`edge.selector.MatchSelector` (with its depth and odometry pose, an
    :class:`edge.selector.FrameGeometry`, where known): the frames it made keyframes, the pairs it emitted (frame
    indices and BoW score) and the new keyframes' features. Every frame must go through it, so that its stream
    index is the frame index."""
    d = selector.add_frame(rgb, name, geometry)
    if not d.admitted:
        return [], [], []
    frames = selector.keyframe_frames
    kf = d.keyframe_index
    feats, bow = selector.keyframe_data(kf)
    xy = feats.xy if feats is not None else np.zeros((0, 2), np.float32)
    desc = feats.descriptors if feats is not None else np.zeros((0, 32), np.uint8)
    out = KeyframeFeatures(d.frame_index, xy, desc, bow.ids, bow.weights)
    return [d.frame_index], [(frames[i], frames[j], selector.pair_score(i, j)) for i, j in d.pairs], [out]


class VehicleLink(Protocol):
    """A vehicle the flight commands: ``tick`` sends one setpoint and returns the next estimated state."""

    link: object  # edge.autopilot.AutopilotLink

    def connect(self, timeout: float = 5.0) -> VehicleState: ...

    def tick(self, position: np.ndarray, velocity: np.ndarray, yaw: float, dt: float, t_ms: int) -> VehicleState: ...

    @property
    def collisions(self) -> int: ...

    def close(self) -> None: ...


class FrameSource(Protocol):
    """A camera on the vehicle: ``capture`` at the vehicle's (estimated) state; ``coverage`` where known."""

    camera: Camera
    coverage: float | None

    def capture(self, state: VehicleState) -> Capture: ...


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


class Flight:
    """Planner, selector and recorder of one flight over a vehicle link and a frame source."""

    def __init__(self, config: MissionConfig, vehicle: VehicleLink, source: FrameSource, lo: np.ndarray,
                 hi: np.ndarray, start: np.ndarray, legs: Callable[[np.ndarray], list[np.ndarray]] | None = None,
                 on_frame: Callable[[RecordedFrame], None] | None = None, progress: bool = True):
        self.config = c = config
        self.vehicle = vehicle
        self.source = source
        self.legs = legs
        self.on_frame = on_frame
        self.progress = progress
        self.lo, self.hi = np.asarray(lo, float).copy(), np.asarray(hi, float).copy()
        self.band: BandConfig = c.planner.band
        self.start = np.asarray(start, float).copy()
        self.camera = source.camera
        self.planner = ExplorationPlanner(self.lo, self.hi, self.camera, c.planner, seed=c.seed)
        self.selector = None
        if c.selector:
            from edge.selector import MatchSelector

            self.selector = MatchSelector()
        self.names: list[str] = []
        self.depth_names: list[str] = []
        self.stamps: list[float] = []
        self.poses: list[np.ndarray] = []  # the estimated camera poses (what the drone knows)
        self.poses_true: list[np.ndarray | None] = []
        self.images: list[np.ndarray] = []  # kept only when ``keep_frames`` (the writer reads them)
        self.depths: list[np.ndarray] = []
        self.track: list[np.ndarray] = []
        self.viewpoints: list[np.ndarray] = []
        self.curve: list[tuple[float, float]] = []
        self.t = 0.0
        self.next_frame = 0.0
        self.fail_log: list[str] = []
        self.writer = None  # edge.record.MissionWriter, set by the caller to stream frames to disk

    @property
    def coverage(self) -> float:
        cov = self.source.coverage
        return float("nan") if cov is None else float(cov)

    # ------------------------------------------------------------------ plumbing
    def _tick(self, position: np.ndarray, velocity: np.ndarray, yaw: float) -> None:
        c = self.config
        self.state = self.vehicle.tick(position, velocity, yaw, c.control_dt, int(round(self.t * 1000)))
        self.t = round(self.t + c.control_dt, 9)
        self.track.append(self.state.position.copy())
        if self.t + 1e-9 >= self.next_frame:
            self.next_frame = self.next_frame + c.frame_period
            if self.state.position[2] >= c.record_above:  # record once airborne
                self._frame()

    def _frame(self) -> None:
        s = self.state
        cap = self.source.capture(s)
        self.planner.integrate(cap.depth, cap.c2w, s.position)
        k = len(self.names)
        name, dname = f"images/{k:06d}.png", f"depth/{k:06d}.png"
        if self.writer is not None:
            self.writer.frame(name, dname, cap)
        new_kf, new_pairs, feats = [], [], []
        if self.selector is not None:
            from edge.selector import FrameGeometry

            geo = FrameGeometry(self.camera, cap.c2w, cap.depth)  # the estimated pose: what the drone knows
            new_kf, new_pairs, feats = selector_step(self.selector, cap.rgb, name, geo)
        self.names.append(name)
        self.depth_names.append(dname)
        self.stamps.append(self.t)
        self.poses.append(cap.c2w)
        self.poses_true.append(cap.c2w_true)
        self.curve.append((self.t, self.coverage))
        if self.on_frame is not None:
            self.on_frame(RecordedFrame(k, name, self.t, cap, self.camera, new_kf, new_pairs, s, feats,
                                        coverage=self.coverage))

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
    def _engage(self, alt: float) -> None:
        """Into the autopilot's setpoint mode, armed, climbing to ``alt`` above the start."""
        link = self.vehicle.link
        here, yaw = self.state.position.copy(), self.state.yaw
        if link.autopilot == "px4":
            for _ in range(max(5, int(np.ceil(1.0 / self.config.control_dt)))):  # a setpoint stream first
                self._tick(here, np.zeros(3), yaw)
            if link.set_mode("offboard") != 0:
                raise InputError(f"the autopilot refused OFFBOARD: {self.state.statustext[-1:]}")
            if link.arm() != 0:
                raise InputError(f"the autopilot refused to arm: {self.state.statustext[-1:]}")
        else:
            if link.set_mode("guided") != 0:
                raise InputError(f"the autopilot refused GUIDED: {self.state.statustext[-1:]}")
            if link.arm() != 0:
                raise InputError(f"the autopilot refused to arm: {self.state.statustext[-1:]}")
            if link.takeoff(alt) != 0:
                raise InputError(f"the autopilot refused to take off: {self.state.statustext[-1:]}")

    def _takeoff(self) -> None:
        c = self.config
        alt = max(c.takeoff_altitude, self.band.z_lo)
        self._engage(alt)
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

    def _bar_info(self) -> dict:
        info = {"frames": len(self.names), "replans": len(self.planner.replan_ms)}
        if np.isfinite(self.coverage):
            info["cov"] = f"{self.coverage:.3f}"
        return info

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
            bar.update(self.t, **self._bar_info())
        return "max time"

    def _fly_legs(self, bar: _Progress) -> str:
        """Fly the given waypoint polylines (the sweep baseline), facing along each."""
        c = self.config
        for leg in self.legs(self.state.position.copy()):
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
            bar.update(self.t, **self._bar_info())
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
        if self.vehicle.link.land() != 0:
            raise InputError(f"the autopilot refused to land: {self.state.statustext[-1:]}")
        pos = self.state.position.copy()
        pos[2] = 0.0
        self._hover_until(pos, self.state.yaw, lambda: self.state.position[2] < 0.05 or not self.state.armed, 20.0)

    def run(self) -> MissionResult:
        """Take off, explore (or fly ``legs``), return home, land; the summary of the flight."""
        c = self.config
        wall0 = time.perf_counter()
        mode = "explore" if self.legs is None else "sweep"
        bar = _Progress(c.max_time, f"flight ({mode})", self.progress)
        try:
            self.state = self.vehicle.connect()
            self._takeoff()
            t_takeoff = 0.0
            ended = self._explore(bar) if self.legs is None else self._fly_legs(bar)
            t_flight = self.t - t_takeoff
            coverage = self.coverage  # the job's; frames on the way home are kept but not counted
            if self.legs is None:
                self._return_home()
            t_return = self.t - t_takeoff - t_flight
            self._land()
        finally:
            bar.close()
        self.curve = [q for q in self.curve if q[0] <= t_flight + 1e-9]
        track = np.array(self.track) if self.track else np.zeros((0, 3))
        ms = np.array(self.planner.replan_ms) if self.planner.replan_ms else np.zeros(1)
        summary = {
            "coverage": round(coverage, 4) if np.isfinite(coverage) else None,
            "path_length_m": round(float(np.linalg.norm(np.diff(track, axis=0), axis=1).sum()) if len(track) > 1
                                   else 0.0, 3),
            "flight_time_s": round(t_flight, 2),
            "return_time_s": round(t_return, 2),
            "n_frames": len(self.names),
            "n_keyframes": len(self.selector.keyframes) if self.selector is not None else 0,
            "collisions": int(self.vehicle.collisions),
            "collision_reports": [m for m in self.state.statustext if "collision" in m],
            "autopilot": self.vehicle.link.autopilot,
            "replan_ms_p95": round(float(np.percentile(ms, 95)), 2),
            "replan_ms_mean": round(float(ms.mean()), 2),
            "n_replans": len(self.planner.replan_ms),
            "replan_ms_all": [round(float(x), 2) for x in self.planner.replan_ms],
            "replan_stage_ms": {k: round(float(np.mean([st.get(k, 0.0) for st in self.planner.stage_ms])), 2)
                                for k in (self.planner.stage_ms[0] if self.planner.stage_ms else {})},
            "coverage_per_min": round(coverage / max(t_flight / 60.0, 1e-9), 4) if np.isfinite(coverage) else None,
            "ended": ended,
            "replan_failures": self.fail_log,
            "frame_stamps": [round(t, 3) for t in self.stamps],
            "start": [round(float(x), 3) for x in self.start],
            "wall_s": round(time.perf_counter() - wall0, 2),
            "coverage_curve": [[round(t, 2), round(v, 4)] for t, v in self.curve[::max(1, len(self.curve) // 200)]],
        }
        return MissionResult(summary, None, list(self.curve), track, list(self.viewpoints))

