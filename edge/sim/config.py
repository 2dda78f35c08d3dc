"""A simulated mission's settings, :class:`MissionConfig`, and its parts (standard library only: ``exploregs
simulate`` builds its options from them without loading numpy): the camera of :mod:`edge.sim.camera`, the
vehicle of :mod:`edge.sim.vehicle`, the coverage ground truth of :mod:`edge.sim.coverage` and the planner's
:class:`edge.explore.config.PlannerConfig`. The flight (:mod:`edge.mission`) reads it."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

from edge.explore.config import PlannerConfig
from shared.errors import InputError

if TYPE_CHECKING:
    from shared.camera import Camera


@dataclass
class CameraConfig:
    """Intrinsics and range of the simulated RGB-D camera (default: 320x240, 90 x 74 deg field of view)."""

    width: int = 320
    """image width, pixels"""
    height: int = 240
    """image height, pixels"""
    fx: float = 160.0
    """horizontal focal length, pixels"""
    fy: float = 160.0
    """vertical focal length, pixels"""
    cx: float | None = None
    """principal point x, pixels; none: the image centre"""
    cy: float | None = None
    """principal point y, pixels; none: the image centre"""
    min_depth: float = 0.2
    """nearest depth return, metres (closer: 0, no return)"""
    max_depth: float = 8.0
    """farthest depth return, metres (farther: 0, no return)"""
    noise: bool = False
    """add RealSense-D455-like depth noise (alias: --noise)"""
    noise_coeff: float = 0.005
    """depth noise sigma(z) = noise_coeff * z^2, 1/metres (0.005: the D455's ~2 % RMS at 4 m)"""
    ambient: float = 0.45
    """ambient share of the headlight shading ambient + (1 - ambient) |n . ray|, 0..1"""

    def camera(self) -> Camera:
        """The :class:`shared.camera.Camera` of these intrinsics."""
        from shared.camera import Camera

        cx = self.width / 2 if self.cx is None else self.cx  # centred (pixel centres at +0.5, shared.camera)
        cy = self.height / 2 if self.cy is None else self.cy
        return Camera(self.width, self.height, self.fx, self.fy, cx, cy)


@dataclass
class OdometryConfig:
    """What the vehicle's state estimator (visual-inertial odometry) reports against the truth.

    Horizontal position error: a random walk whose step has standard deviation ``drift_pos`` metres per square
    root of a metre travelled (0.01: ~0.1 m after 100 m); yaw error: a random walk of ``drift_yaw`` rad per
    square root of a simulated second (0.0005: ~0.7 deg after 10 min). Altitude has no drift (range finder).
    Every report adds white noise: ``noise_pos`` metres per axis, ``noise_yaw`` rad. Zeros give perfect odometry.
    """

    drift_pos: float = 0.01
    """horizontal position random walk, metres per square root of a metre travelled"""
    drift_yaw: float = 0.0005
    """yaw random walk, radians per square root of a simulated second"""
    noise_pos: float = 0.003
    """white noise on every position report, metres per axis"""
    noise_yaw: float = 0.001
    """white noise on every yaw report, radians"""
    seed: int = 0
    """random seed of the odometry errors"""


@dataclass
class VehicleConfig:
    """The simulated MAVLink vehicle: its autopilot's rules, motion limits, position controller and odometry."""

    autopilot: Literal["px4", "ardupilot"] = "px4"
    """which autopilot's rules and mode numbers the vehicle follows"""
    v_max: float = 1.5
    """top horizontal speed, metres per second"""
    v_z_max: float = 1.0
    """top vertical speed, metres per second"""
    v_land: float = 0.7
    """descent speed when landing, metres per second"""
    a_max: float = 2.0
    """top acceleration, metres per second squared"""
    yaw_rate_max: float = 1.5
    """top yaw rate, radians per second"""
    kp: float = 1.5
    """position gain: velocity command per metre of error, 1/s (on top of the setpoint's velocity)"""
    k_yaw: float = 3.0
    """yaw gain: yaw rate per radian of error, 1/s"""
    radius: float = 0.15
    """closer than this to the world is a collision, metres"""
    ground_clearance: float = 0.3
    """below this height contact (taking off, landing) is not a collision, metres"""
    heartbeat_timeout: float = 5.0
    """wall seconds without a companion HEARTBEAT: no arming / LAND failsafe"""
    setpoint_timeout: float = 0.5
    """simulated seconds without a setpoint before OFFBOARD is lost (PX4 COM_OF_LOSS_T)"""
    offboard_min_setpoints: int = 3
    """setpoints needed in the last simulated second before OFFBOARD is accepted"""
    odometry: OdometryConfig = field(default_factory=OdometryConfig)
    """the state estimator's errors"""

    def __post_init__(self) -> None:
        if self.autopilot not in ("px4", "ardupilot"):
            raise InputError(f"vehicle autopilot must be 'px4' or 'ardupilot', got {self.autopilot!r}")


@dataclass
class CoverageConfig:
    """The coverage ground truth (see edge.sim.coverage)."""

    n_samples: int = 20000
    """surface samples drawn uniformly over the world mesh's area"""
    cell: float = 0.2
    """cell of the ground-truth traversability grid, metres"""
    spacing: float = 0.6
    """metres between the candidate positions tried when testing a sample's reachability"""
    n_candidates: int = 24
    """reachable positions within range tried per sample"""
    depth_tol: float = 0.06
    """slack in metres: a sample is in sight when nothing is hit this much before it, and seen when a frame's
    depth at it agrees within this (plus depth_tol_rel)"""
    depth_tol_rel: float = 0.01
    """depth tolerance growing with distance: this fraction of the depth, added to depth_tol"""


@dataclass
class MissionConfig:
    """A simulated mission's settings: the world, the flight, and its camera, planner, vehicle and ground truth."""

    world: str = "warehouse"
    """'warehouse' (the vendored AWS small warehouse) or a PATH.world (SDF); model:// URIs resolve from models/
    beside worlds/ or GAZEBO_MODEL_PATH"""
    max_time: float = 600.0
    """longest flight in simulated seconds (the flight home and the landing come after it)"""
    seed: int = 0
    """random seed (start yaw, viewpoint sampling, depth noise, ground-truth samples)"""
    start: tuple[float, float] | None = None
    """take-off spot (x, y) in world metres; none: the reachable cell with 1 m clearance nearest the world's
    centre"""
    takeoff_altitude: float = 1.6
    """climb to this height above the start, metres (at least the flight band's floor)"""
    control_dt: float = 0.1
    """control tick, simulated seconds between setpoints"""
    frame_period: float = 0.25
    """simulated seconds between recorded frames (at 0.5 neighbouring frames overlap too little:
    benchmarks/explore.py --pairs)"""
    replan_check: float = 1.0
    """simulated seconds between checks that the target's frontier is still there and its path free"""
    handover: float = 0.5
    """replan this many simulated seconds before a trajectory ends (no stop at every viewpoint)"""
    record_above: float = 0.5
    """record frames only this many metres above the floor (once airborne)"""
    initial_spin: bool = True
    """turn once on the spot after take-off to map the surroundings"""
    mode: Literal["explore", "sweep"] = "explore"
    """frontier exploration, or the lawn-mower baseline (which reads the simulator's ground truth)"""
    sweep_spacing: float = 3.0
    """metres between the rows of the sweep baseline"""
    selector: bool = True
    """run the onboard Match Selector (without: pairs.json = swin-2 over the sequence)"""
    write_images: bool = True
    """write images/ and depth/ (without: only the poses and the record)"""
    camera: CameraConfig = field(default_factory=CameraConfig)
    """the simulated RGB-D camera"""
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    """the exploration planner"""
    vehicle: VehicleConfig = field(default_factory=VehicleConfig)
    """the simulated MAVLink vehicle"""
    coverage: CoverageConfig = field(default_factory=CoverageConfig)
    """the coverage ground truth"""

    def __post_init__(self) -> None:
        if self.mode not in ("explore", "sweep"):
            raise InputError(f"mission mode must be 'explore' or 'sweep', got {self.mode!r}")
        if not math.isfinite(self.max_time) or self.max_time <= 0:
            raise InputError(f"--max-time must be a positive number of seconds, got {self.max_time}")
        if not math.isfinite(self.frame_period) or self.frame_period <= 0:
            raise InputError(f"--frame-period must be a positive number of seconds, got {self.frame_period}")
