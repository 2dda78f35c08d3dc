"""Settings of splat training and evaluation (standard library only, so commands build their options from it
without importing torch)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from shared.config import DEFAULT_MAX_SIZE


@dataclass
class TrainConfig:
    """Settings of a training run (defaults chosen by measurement on fox, see benchmarks/splat.py): 400
    iterations with gsplat's learning rates x5 (the means' x10, decaying to a tenth instead of a hundredth) end
    within 0.4 dB of a 5x run; gsplat's own rates at 300 iterations ended 1.4 dB short (README, "Splats")."""

    iterations: int = 400
    """optimisation steps"""
    test_every: int = 8
    """hold out every N-th image in file order (i % N == 0) for evaluation, never trained on; 0: none"""
    test_views: int = 24
    """held-out views at most: the test_every grid thinned evenly over the flight to this many, so evaluation
    costs the same on a 50-frame demo and a 700-frame mission (the frames left out of the grid train); 0: no cap"""
    sh_degree: Literal[0, 1, 2, 3] = 1
    """spherical-harmonics degree of the colours"""
    seed: int = 0
    """seed of the initialisation and of the training order"""
    rasterizer: Literal["auto", "cpu", "torch", "gsplat"] = "auto"
    """splat rasterizer: cpu (numba tiles), torch (the dense reference), gsplat (CUDA); auto: gsplat on a CUDA
    device, else cpu"""
    iterations_per_view: float = 3.0
    """at least this many iterations per training view (0: iterations alone); one iteration trains on one view
    (3: a 784-view mission gets 2352 iterations, any scene under 134 views keeps 400; against 0.75 on warehouse:0 and
    :1, +1.46 / +1.49 dB in +50 / +44 s of training; README, "Whole missions")"""
    max_gaussians: int = 50_000
    """Gaussians initialised from the fused cloud at most (and the densification budget) on a scene of up to
    budget_views training views; past that the budget grows in proportion"""
    budget_views: int = 390
    """max_gaussians serves up to this many training views, and the budget grows in proportion past it, up to
    max_gaussians_cap (0: never; a mission's 784 views get 100.5k, 620 views 79.5k: +0.40 / +0.26 dB on
    warehouse:0 / :1 for ~1.1-1.2x the training, README "Whole missions"; every other scene here has under 100)"""
    gaussians_per_view: int = 0
    """the budget grows to at least this many Gaussians per training view, up to max_gaussians_cap (0: off); the
    fused cloud (align.fusion.max_points) bounds what initialisation can use"""
    max_gaussians_cap: int = 500_000
    """the most Gaussians budget_views and gaussians_per_view grow the budget to"""
    init_spacing: Literal["world", "views"] = "world"
    """how the cloud is thinned to the budget: one voxel grid in the world (``world``), or cells that grow with
    each point's distance to the nearest training camera (``views``: near surfaces, which cover more pixels, keep
    more Gaussians; :func:`server.splat.api.init_spacing`)"""
    gaussians_per_megapixel: int = 14_000
    """the budget is at most this many Gaussians per megapixel of training views (their pixels summed at the
    training size: 8 photos at 512x341 get 19.6k, a 42-frame 320x240 flight 45k, fox's 58 views and missions keep
    max_gaussians); 0: no such bound. 14k against none, five scenes: train + eval 0.66x on entry, 0.85x on the demo,
    PSNR -0.19 (castle) to +0.22 dB (entry); 10k cost castle 0.50 dB (README, "Gaussians per megapixel")"""
    max_size: int | None = DEFAULT_MAX_SIZE
    """long image side (pixels) of training and evaluation"""
    densify: bool = False
    """adaptive density control (clone, split, prune)"""
    refine_cameras: Literal["auto", "on", "off"] = "auto"
    """optimise the training poses too, as world-frame corrections of their centres on knots every camera_span
    frames along the flight (each view's interpolated between its two); the held-out views then take the correction
    interpolated at their place in the flight, no held-out pixel used (:func:`server.splat.api.corrected_test_views`).
    auto: where the poses rest on odometry priors (a mission, the demo flight: their error is a drift, smooth along
    the flight), not where the images alone or the dataset gave them (warehouse:0 +1.00 dB, README "Camera
    refinement")"""
    camera_lr: float = 1e-3
    """Adam's rate of the training poses' corrections (with refine_cameras; scene units)"""
    camera_rot_lr: float | None = 0.0
    """Adam's rate of the corrections' rotations (radians); 0: centres only (the priors' rotations are within
    ~0.06 deg, turning them cost 0.5 dB); none: camera_lr"""
    camera_span: int = 32
    """frames (dataset index) between two pose corrections, each view's interpolated between its two (0: one per
    training view)"""
    test_pose_refinement: Literal["auto", "on", "off"] = "auto"
    """refine each held-out view's pose with the Gaussians frozen before scoring it; auto: where the poses were
    estimated from the images alone (``--poses none``), not where they rest on the dataset's (odometry priors or
    given poses)"""
    refine_steps: int = 20
    """Adam steps of test-time pose refinement at most (40 before: on four scenes and their peers 20 changed PSNR by
    -0.09 to +0.02 dB in 0.47-0.68x the evaluation time, fox 34.6 -> 18.0 s; README, "Test-time pose
    refinement")"""
    refine_patience: int = 0
    """test-time pose refinement: a stage (coarse, fine) ends once this many steps in a row did not lower its loss
    (0: every step of refine_steps). 5 was PSNR-neutral on the real scenes (their test poses start close) but
    stopped a 7 cm push on a plateau at 27 of 150 steps (tests): off"""
    ssim_lambda: float = 0.2
    """weight of the D-SSIM term in the loss (1 - lambda on L1)"""
    lr_scale: float = 5.0
    """every learning rate times this (gsplat's defaults at 1.0, see train.default_lrs)"""
    lr_views: int = 100
    """past this many training views every learning rate is scaled by ``sqrt(lr_views / views)`` (0: never): the
    rates measured on fox (~60 views, ~7 passes over them) are too large for a mission's ~780 views seen three
    times each (warehouse:0, 400 iterations: rates x0.5 +0.5 dB, x2 -3.8 dB; with camera refinement at 3 a view,
    100 against 200: +0.20 / +0.08 dB on warehouse:0 / :1, README "Camera refinement")"""
    means_lr_scale: float = 2.0
    """the means' learning rate times this, on top of lr_scale"""
    lr_final: float = 1.0
    """every learning rate but the means' decays to this fraction of its start"""
    means_lr_final: float = 0.1
    """the means' learning rate decays to this fraction of its start"""
    background: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """background colour, RGB in [0, 1]"""
    threads: int | None = None
    """CPU threads of torch and the numba kernels; none: torch's default"""
    coarse_fraction: float = 0.5
    """the first fraction of the iterations trains on the views box-filtered by coarse_factor (coarse to fine:
    a quarter of the pixels and of most footprints per step); 0: every step at full resolution. 0.5 on five
    scenes: training in 0.58-0.77x the time, PSNR -0.06 to +0.89 dB (README, "Splat rasterizer and training")"""
    coarse_factor: int = 2
    """the box filter's factor of the coarse steps"""
    prune_mass: float = 0.97
    """at ``prune_at`` of the schedule keep only the fewest Gaussians that carry this fraction of all blending
    weight (alpha T summed over the training views' pixels) and train those on, where the steps before it are at
    least as many as the training views (not on a mission: a pass over its views costs more than it saves); 0: no
    pruning. 0.97 on five scenes and their peers: train + eval in 0.65-0.83x the time, PSNR -0.17 to +0.23 dB
    (README, "Pruning by contribution")"""
    prune_at: float = 0.5
    """with prune_mass: the fraction of the schedule at which to prune (0.5: where coarse to fine turns fine)"""
    init_opacity: float = 0.1
    """opacity of the initial Gaussians"""
    fill_cell: int = 32
    """cover what the cloud misses: every cell of this many pixels of a training view that no initial Gaussian
    projects into gets one on its centre ray, at the far depth (the view's 95th-percentile cloud depth) in the
    image's colour there, as wide as the cell (sky, far walls, what stereo could not match); 0: off"""
    fill_levels: int = 3
    """with fill_cell: quadtree levels of the fill; past the first, every empty half-size cell inside a cell the
    cloud reaches gets a Gaussian too (holes in a surface, the background at an edge), down to
    ``fill_cell / 2**(levels - 1)`` pixels. 32 px in 3 levels (32, 16, 8) against one level of 16 px, coarse to
    fine training: entry +0.66, castle -0.20, TUM +0.01, fox -0.02, the demo +0.38 dB (README, "Coverage")"""
    fill_depth: Literal["far", "local"] = "far"
    """depth of the fill's finer levels: the view's far depth, or the largest mean depth of the cloud in the
    enclosing cell"""
    fill_far: float = 1.0
    """the first level's cells (nothing of the cloud in them: sky, far walls) at this times the far depth"""
    fill_scale: float = 1.0
    """a fill Gaussian's standard deviation: this times its cell's width at its depth"""
    fill_opacity: float | None = None
    """opacity of the fill's Gaussians; none: init_opacity"""
    warm_start: bool = True
    """where the run folder holds a model trained while the drone flew (the streaming server's), start from it,
    extended where the final cloud reaches further, instead of from the cloud alone"""
    warm_min_fraction: float = 0.5
    """a warm start trains at least this fraction of ``iterations`` after landing, on every view"""
