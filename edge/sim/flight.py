"""A simulated mission: the world, its ray-cast camera, the MAVLink vehicle and the ground truth, around
:class:`edge.mission.Flight`.

:func:`run_mission` builds the simulator (:class:`SimRig`), a vehicle link (the lock-step
:class:`edge.sim.vehicle.LockstepVehicle`, or any :class:`edge.mission.VehicleLink` given, e.g. a real autopilot
over ``--mavlink``) and the camera (:class:`SimCamera`: renders at the vehicle's *true* pose when the
simulator flies it, at the reported one otherwise, and keeps the coverage ground truth), flies, and writes the
record (:mod:`edge.record`). ``mode="sweep"`` flies the lawn-mower baseline (:mod:`edge.sim.sweep`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from edge.autopilot import VehicleState
from edge.mission import Capture, Flight, MissionResult, VehicleLink
from edge.sim.camera import RGBDCamera, vehicle_camera_pose
from edge.sim.config import MissionConfig
from edge.sim.coverage import CoverageModel
from edge.sim.world import World, load_world
from shared.errors import InputError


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


class SimRig:
    """World, renderer, coverage ground truth and start of a simulated mission."""

    def __init__(self, config: MissionConfig):
        c = config
        self.world = load_world(c.world)
        self.render = RGBDCamera(self.world, c.camera, seed=c.seed)
        lo, hi = self.world.bounds
        self.lo, self.hi = lo.copy(), hi.copy()
        self.lo[2] = max(lo[2], 0.0)
        self.band = c.planner.band
        probe = np.array([0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), 0.0]) if c.start is None else np.array(
            [c.start[0], c.start[1], 0.0])
        self.coverage = CoverageModel(self.render, self.lo, self.hi, probe, self.band, c.coverage, seed=c.seed)
        start_xy = _default_start(self.coverage, self.world) if c.start is None else np.asarray(c.start, float)
        self.start = np.array([start_xy[0], start_xy[1], 0.0])
        self.yaw0 = float(np.random.default_rng(c.seed).uniform(-np.pi, np.pi))

    def distance(self, p: np.ndarray) -> float:
        return float(self.render.distance(p[None])[0])


class SimCamera:
    """The vehicle's forward camera in the simulator: renders at the true pose (``truth()`` of the vehicle link,
    when it has one) and records the pose the estimate gives; marks the coverage ground truth."""

    def __init__(self, rig: SimRig, vehicle: VehicleLink):
        self.rig = rig
        self.vehicle = vehicle
        self.camera = rig.render.camera

    @property
    def coverage(self) -> float:
        return self.rig.coverage.coverage

    def capture(self, state: VehicleState) -> Capture:
        c2w = vehicle_camera_pose(state.position, state.yaw)
        truth = self.vehicle.truth() if hasattr(self.vehicle, "truth") else None
        c2w_true = vehicle_camera_pose(*truth) if truth is not None else None
        rgb, depth = self.rig.render.render(c2w_true if c2w_true is not None else c2w)
        self.rig.coverage.observe(self.rig.render.last_clean_depth, c2w_true if c2w_true is not None else c2w)
        return Capture(rgb, depth, c2w, c2w_true)


def run_mission(config: MissionConfig, out_dir: str | Path | None = None, progress: bool = True,
                on_frame=None, vehicle: VehicleLink | None = None) -> MissionResult:  # noqa: ANN001
    """Fly one simulated mission and (when ``out_dir`` is given) write its record; see the module docstring.

    ``on_frame(RecordedFrame)`` is called for every recorded frame (the edge agent publishes from it);
    ``vehicle`` replaces the simulated vehicle (then frames render at the reported pose: no ground truth)."""
    from edge.record import MissionWriter
    from edge.sim.sweep import sweep_legs
    from edge.sim.vehicle import LockstepVehicle

    c = config
    rig = SimRig(c)
    veh = vehicle if vehicle is not None else LockstepVehicle(rig.start, rig.yaw0, c.vehicle, rig.distance)
    legs = None
    if c.mode == "sweep":
        def legs(pos: np.ndarray) -> list[np.ndarray]:
            return sweep_legs(rig.coverage, rig.band, c.sweep_spacing, pos)
    flight = Flight(c, veh, SimCamera(rig, veh), rig.lo, rig.hi, rig.start, legs, on_frame, progress)
    writer = MissionWriter(out_dir, c.write_images) if out_dir is not None else None
    flight.writer = writer
    try:
        res = flight.run()
    finally:
        veh.close()
    res.summary.update({"world": str(rig.world.path), "reachable_samples": int(rig.coverage.reachable.sum()),
                        "vehicle": "simulated (lock-step)" if vehicle is None else "external autopilot"})
    if writer is not None:
        writer.finish(flight, res.summary, res.trajectory, {"source": "exploregs simulate",
                                                            "world": str(rig.world.path)})
        res.out_dir = Path(out_dir)
    res.flight = flight
    return res
