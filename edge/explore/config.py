"""The exploration planner's settings (standard library only: ``exploregs simulate`` builds its options from
them without loading numpy); each is used where its module says: the map in :mod:`edge.explore.occupancy`, the
flight band in :mod:`edge.explore.paths`, viewpoints in :mod:`edge.explore.viewpoints`, trajectory limits in
:mod:`edge.explore.trajectory`, the rest in :mod:`edge.explore.planner`."""

from __future__ import annotations

import math
from dataclasses import dataclass, field


@dataclass
class MapConfig:
    """Voxel size and the log-odds model."""

    voxel: float = 0.2
    """voxel edge, metres"""
    l_hit: float = 0.85
    """log-odds added to the voxel a ray ends in"""
    l_miss: float = -0.4
    """log-odds added to the voxels a ray passes"""
    l_min: float = -2.0
    """lowest log-odds a voxel keeps (how fast it can turn occupied again)"""
    l_max: float = 3.5
    """highest log-odds a voxel keeps (how fast it can turn free again)"""
    occupied_above: float = 0.6
    """log-odds above which an observed voxel is occupied"""
    free_below: float = -0.3
    """log-odds below which an observed voxel is free (between the two: unknown)"""
    max_range: float = 8.0
    """metres a ray is cast; a pixel with no return clears its ray this far"""
    stride: int = 4
    """a ray every this many pixels, in both image directions"""
    sticky: bool = True
    """an occupied voxel ignores later misses (rays grazing past low clutter erased it: see
    edge.explore.occupancy)"""
    hit_stride: int = 1
    """every this many pixels a surface point is marked occupied (rays are marched only every stride)"""
    hit_range: float = 4.0
    """surface points are marked within this z-depth, metres"""


@dataclass
class BandConfig:
    """Flight band and clearance."""

    z_lo: float = 1.0
    """lowest flight altitude, metres"""
    z_hi: float = 2.5
    """highest flight altitude, metres"""
    radius: float = 0.45
    """clearance from anything occupied or unknown, metres"""
    min_known: float = 0.6
    """fraction of a column's band voxels known free before the column is traversable"""


@dataclass
class ViewpointConfig:
    """Candidate viewpoints of a frontier cluster and their utility (see edge.explore.viewpoints)."""

    radii: tuple[float, ...] = (1.2, 2.0, 3.0, 4.0)
    """radii of the candidate rings around a cluster's mean, metres"""
    n_angles: int = 12
    """candidates per ring"""
    n_heights: int = 3
    """candidate heights, spread over the flight band"""
    hfov: float = math.radians(90.0)
    """horizontal field of view a candidate sees with, radians (the camera's 90 deg)"""
    vfov: float = math.radians(73.7)
    """vertical field of view a candidate sees with, radians (the camera's 73.7 deg)"""
    fov_margin: float = 0.85
    """fraction of the fields of view counted (points at the image border are not reliably seen)"""
    min_range: float = 0.4
    """nearest distance a point counts as seen from, metres"""
    max_range: float = 6.0
    """farthest distance a point counts as seen from, metres"""
    max_points: int = 16
    """boundary and unknown points sampled (each) to estimate a utility"""
    max_candidates: int = 16
    """candidates scored per cluster (a random subset of the traversable ones)"""
    min_utility: float = 40.0
    """a cluster whose best candidate sees fewer points gets no viewpoint"""


@dataclass
class TrajectoryLimits:
    """Speed, yaw-rate and acceleration limits of the planned trajectories and their knot interval."""

    v_max: float = 1.0
    """top speed, metres per second"""
    yaw_max: float = 1.0
    """top yaw rate, radians per second"""
    a_max: float = 1.0
    """top acceleration, metres per second squared"""
    dt: float = 0.25
    """knot interval of the B-spline, seconds"""
    margin: float = 0.95
    """fraction of the limits used by the control polygon"""


@dataclass
class PlannerConfig:
    """The exploration planner: its map, flight band, viewpoints, trajectory limits and tour."""

    map: MapConfig = field(default_factory=MapConfig)
    """the occupancy map"""
    band: BandConfig = field(default_factory=BandConfig)
    """the flight band"""
    view: ViewpointConfig = field(default_factory=ViewpointConfig)
    """the viewpoints"""
    limits: TrajectoryLimits = field(default_factory=TrajectoryLimits)
    """the trajectory limits"""
    max_viewpoints: int = 16
    """viewpoints in the tour: the cheapest by Eq. 1 with straight-line distance"""
    tsp_time_ms: int = 10
    """time limit of the tour's ATSP solver, milliseconds"""
    tsp_guided: bool = False
    """guided local search, which runs to the time limit (without: greedy descent, deterministic and ~2 ms)"""
    cluster_block: float = 2.0
    """frontier components are cut into cubes of this edge, metres (one viewpoint sees a whole cluster)"""
    exhausted_radius: float = 0.8
    """a cluster whose mean is this close to an exhausted one's (reached, still a frontier) is skipped, metres"""
    min_cluster: int = 10
    """smallest frontier cluster kept, voxels"""
    reuse_radius: float = 0.3
    """a changed cluster whose mean moved less than this (and size within 25 %) keeps its viewpoint, metres"""
    max_new_views: int = 6
    """new viewpoints computed per replan (bounds the replan time; deterministic, unlike a time budget)"""
    clear_radius: float = 0.5
    """never-observed voxels this close to the vehicle are free (it is there), metres"""
