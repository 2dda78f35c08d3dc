"""Settings of the alignment stage, by concern: the Eq. 10 solver, the pair gates, the pose priors, fusion and
the SfM route (standard library only: the command line is built from these without importing numpy)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from shared.config import DEFAULT_MAX_SIZE


@dataclass
class SolverConfig:
    """Global alignment of the pairwise pointmaps (the paper's Eq. 10, :mod:`server.align.global_align`)."""

    method: Literal["closed", "adam"] = "closed"
    """Eq. 10 solver: closed-form block coordinate descent (fast) or DUSt3R's Adam (the reference, slow)"""
    iters: int = 60
    """closed: sweeps at most (stops earlier at tol)"""
    tol: float = 1e-6
    """closed: relative cost change that stops the sweeps"""
    tol_deg: float = 0.001
    """closed: the sweeps also stop once no pair's rotation into the world (its first camera's, as the pair sees
    it) turned by this many degrees in the last one (0: off): the demo
    flight stops at ~21 of 60 (its largest turn a sweep 0.10 deg at the first, 0.0009 at the 22nd); a mission's 808
    views, started from a spanning tree, still turned 0.007 deg at the 60th; started at the priors (``init``) they
    stop at 39 (warehouse:1 at 52; README, "Whole missions")"""
    adam_steps: int = 300
    """adam: optimisation steps (cosine schedule)"""
    adam_lr: float = 0.01
    """adam: learning rate"""
    stride: int | None = None
    """pixel subsampling of the pointmaps inside the aligner; none: 8 when every pair is metric (depth), else 4.
    Scale-free stereo pointmaps converge only at fine strides (fox, stereo, ATE at stride 8/5/4/2, 40 frames
    swin-5: 8.1/0.80/0.41/0.41%) for 2.5-4x the align time"""
    robust: bool = True
    """IRLS for the non-squared norm of Eq. 10 (off: the squared norm)"""
    init: Literal["auto", "tree", "priors"] = "auto"
    """where the sweeps start: ``tree``, DUSt3R's spanning tree over the pair scores (then moved into the priors'
    frame where there are priors); ``priors``, every pair's first camera at its prior pose, scale 1 (metric pairs
    only); auto: priors where there are priors and every pair is metric (the depth route with odometry), else tree.
    On warehouse:0 / :1 the priors reach a lower Eq. 10 cost in 39 / 52 sweeps instead of 60, rotation error 0.101 /
    0.097 deg against 0.103 / 0.099, the same ATE; the demo 0.4157% against 0.4035% (README, "Whole missions")"""
    init_rotations: Literal["pairs", "points"] = "pairs"
    """spanning-tree init: rotations chained from the pairs' relative poses, or fitted to the points"""
    cam_weight: float = 1.0
    """camera centres as extra pointmap points with this weight (the pair's relative pose enters Eq. 10)"""


@dataclass
class PairGateConfig:
    """Pairs dropped before the alignment because they contradict the others or the pose priors."""

    cycle_deg: float = 5.0
    """drop pairs whose rotation breaks most of their triangles by more than this (0: off)"""
    prior: bool = True
    """with pose priors: drop pairs whose relative pose contradicts the priors'"""
    prior_deg: float = 5.0
    """prior gate: rotation off by more than this plus 3x the priors' rotation noise and drift"""
    prior_share: float = 0.02
    """prior gate: metric pairs' translation off by more than this share of the priors' centre bbox diagonal
    plus 3x their position noise and drift (scale-free pairs: direction off by more than 30 deg)"""


@dataclass
class PriorConfig:
    """Pose priors (``--poses prior|given``): their weights, and how noisy recorded odometry is expected to be (the
    tolerance of the prior gates and of pose-prior bundle adjustment; ``benchmarks/priors.py`` makes stand-in
    odometry for posed photo sets with the same numbers)."""

    weight: float = 1.0
    """prior pseudo-points get this share of a pair's (IRLS-weighted) point mass"""
    rot_share: float = 0.1
    """weight of the prior's axis points relative to its centre points"""
    given_weight: float = 50.0
    """the prior weight for --poses given (trusted poses)"""
    noise_pos: float = 0.005
    """poses prior: white noise of the odometry's camera centres, share of the centres' bbox diagonal"""
    noise_rot_deg: float = 0.5
    """poses prior: white noise of the odometry's rotations, degrees"""
    drift_pos: float = 0.02
    """poses prior: random-walk drift of the odometry's centres over the whole sequence, share of the bbox diagonal"""
    drift_rot_deg: float = 1.0
    """poses prior: random-walk drift of the odometry's rotations over the whole sequence, degrees"""
    seed: int = 0
    """seed of the stand-in odometry's noise and drift (benchmarks/priors.py)"""


@dataclass
class FusionConfig:
    """Fusion of the aligned pointmaps into one cloud (:mod:`server.align.fusion`)."""

    conf_threshold: float = 0.3
    """pointmap confidence a point needs to be kept"""
    voxel: float = 0.004
    """voxel size, share of the scene bbox diagonal"""
    stride: int = 2
    """pixel subsampling of the full pointmaps"""
    outlier_neighbors: int = 20
    """statistical outlier removal: neighbours considered"""
    outlier_std: float = 2.0
    """statistical outlier removal: standard deviations kept"""
    max_points: int = 400_000
    """points in the fused cloud at most"""


@dataclass
class SfmConfig:
    """The sfm route: pycolmap SIFT matching on the selected pairs, mapping, dense stereo."""

    mapper: Literal["incremental", "global"] = "incremental"
    """pycolmap mapper"""
    max_features: int = 4096
    """SIFT features per image"""
    first_octave: int | None = None
    """SIFT's first octave; -1 (COLMAP's default) upsamples first: ~3x slower, more features. none: -1 with
    priors (fox every 10th + priors: ATE 0.59% -> 0.16%), else 0, and again at -1 if under half the views
    register"""
    bridge: int = 5
    """retrieval pairs per unregistered view, then map again (0: off)"""
    prior_mode: Literal["triangulate", "mapper"] = "triangulate"
    """with priors: triangulate at the priors + pose-prior bundle adjustment, or the mapper with priors"""
    dense_pairs: Literal["per-view", "all"] = "per-view"
    """dense stereo on each view's best pair, or on all pairs"""
    repeatable: bool = True
    """the same poses on every run: pycolmap's random seed fixed, its extraction, matching and mapping on one thread
    (threaded, entry's poses moved by up to 0.76 between runs, and by 0.009 with the mapping alone on one thread;
    one thread costs entry ~1 s of geometry, fox none; README "Repeatable SfM"); false: all threads"""


@dataclass
class AlignConfig:
    """The alignment stage: which route and pointmap backend, which poses, and each part's settings."""

    route: Literal["auto", "sfm", "pointmaps"] = "auto"
    """sfm: pycolmap on the selected pairs + dense stereo; pointmaps: per-pair pointmaps + Eq. 10; auto:
    pointmaps when the backend is depth or ONNX, else sfm"""
    backend: str = "auto"
    """pointmap backend (route pointmaps): stereo | depth | onnx:MODEL.onnx; auto: depth when the dataset has
    depth, else stereo"""
    poses: Literal["auto", "none", "prior", "given"] = "auto"
    """the dataset's poses: ignored except for the metrics (none), a drone's recorded odometry as weighted priors
    (prior), trusted (given); auto: prior where the dataset says its poses are recorded odometry (a mission:
    transforms.json "poses" names odometry), else none (a posed photo set's poses are ground truth, kept for the
    metrics)"""
    max_size: int | None = DEFAULT_MAX_SIZE
    """long image side (pixels) the geometry is computed at"""
    views: Literal["all", "keyframes"] = "all"
    """all: pose every image, each frame outside the selector's pair graph paired with its neighbouring keyframes
    in file order (every frame trains the splats; linear extra pairs); keyframes: only the pair graph's (the
    edge's minimal set)"""
    attach_pairs: int = 2
    """pairs per attached frame (views all), with its neighbouring views in flight order: 2 (before and after) or 1
    (the nearer: half the attached pairs; with pose priors a frame whose pair fails is still placed)"""
    solver: SolverConfig = field(default_factory=SolverConfig)
    """Eq. 10 solver"""
    gates: PairGateConfig = field(default_factory=PairGateConfig)
    """pair gates"""
    priors: PriorConfig = field(default_factory=PriorConfig)
    """pose priors"""
    fusion: FusionConfig = field(default_factory=FusionConfig)
    """fusion"""
    sfm: SfmConfig = field(default_factory=SfmConfig)
    """the sfm route"""
