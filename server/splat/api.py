"""Gaussian splatting from an alignment: ``prepare_scene`` -> ``train`` -> ``evaluate`` -> ``export``, and
``train_dataset`` that does all of it and writes ``train.json`` (what ``exploregs train`` runs).

Reading choices: held-out views are every ``test_every``-th image of the *dataset* in file order, starting
with the first (Mip-NeRF 360: ``idx % 8 == 0``); no training step sees their pixels. Images are undistorted
and resized so the long side is ``max_size``; the intrinsics are ALIGN_DIR's (scaled to that size), whose
aspect must agree with the image's. Poses from ALIGN_DIR may be up to scale: learning rates of the means and
the densification thresholds scale with the camera spread (the 3DGS "scene extent").
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import NamedTuple

import numpy as np
import torch

from server.align.api import read_alignment
from server.splat.config import TrainConfig
from server.splat.evaluate import evaluate_views, map_pose, sim3_gt_to_est, stem_png
from server.splat.model import PARAM_NAMES, Gaussians, downsample, init_from_points
from server.splat.rasterize import pick_backend
from server.splat.train import DensifyStrategy, View, correct_c2w, correction_at, default_lrs, fit
from shared.camera import Camera
from shared.config import check_non_negative
from shared.datasets import Dataset
from shared.errors import InputError
from shared.files import write_json
from shared.pairs import held_out

__all__ = ["TrainConfig", "SplatScene", "TrainOutcome", "WarmStart", "prepare_scene", "train", "evaluate",
           "export", "train_dataset"]


@dataclass
class SplatScene:
    train_views: list[View]
    test_views: list[View]
    test_refine: list[bool]
    points: np.ndarray
    colors: np.ndarray
    confidence: np.ndarray | None
    scene_scale: float
    notes: dict = field(default_factory=dict)


@dataclass
class TrainOutcome:
    gaussians: Gaussians
    iterations: int
    seconds: float
    it_per_s: float
    curves: dict
    initial_gaussians: int
    backend: str
    warm_start: dict | None = None
    """what a warm start began from (see :class:`WarmStart`); none: the Gaussians came from the cloud alone"""
    fill: dict | None = None
    """with ``fill_cell``: the cell size and how many Gaussians covered what the cloud missed"""

    def history(self, n: int = 100) -> dict[str, list[float]]:
        """The training loss and training-view PSNR per step, averaged down to at most ``n`` points each."""
        return {k: _thin(self.curves.get(k, []), n) for k in ("loss", "psnr")}


@dataclass
class WarmStart:
    """A model to continue from: the streaming server's in-flight model, trained on the views so far while the
    drone flew (``server.pipeline.in_flight_path``), and the optimisation steps it has had."""

    gaussians: Gaussians
    iterations: int
    n_views: int = 0
    centres: dict[str, list[float]] = field(default_factory=dict)
    """camera centre of each view it was trained on, by name: a final alignment that moved them is another
    frame, where the model does not apply (:func:`warm_start_drift`)"""


def warm_start_drift(warm: WarmStart, scene: SplatScene) -> float | None:
    """Median distance between the camera centres ``warm`` was trained with and ``scene``'s, over the views both
    have, relative to the scene's extent; none when they share fewer than two views."""
    now = {v.name: v.c2w[:3, 3].numpy() for v in scene.train_views}
    common = [n for n in warm.centres if n in now]
    if len(common) < 2:
        return None
    d = [np.linalg.norm(np.asarray(warm.centres[n]) - now[n]) for n in common]
    return float(np.median(d) / scene.scene_scale)


def view_centres(scene: SplatScene) -> dict[str, list[float]]:
    """Camera centre of each training view of ``scene``, by name (:attr:`WarmStart.centres`)."""
    return {v.name: v.c2w[:3, 3].tolist() for v in scene.train_views}


def extend_model(prior: Gaussians, points: np.ndarray, colors: np.ndarray | None, confidence: np.ndarray | None,
                 config: TrainConfig, budget: int | None = None,
                 spacing: np.ndarray | None = None) -> tuple[Gaussians, int]:
    """``prior`` plus new Gaussians where the cloud reaches parts the prior does not cover: the cloud's Gaussians
    (as :func:`init_from_points` places them) whose nearest prior mean is more than 1.5 of their own scales (the
    cloud's local spacing) away. Past the budget (``max_gaussians``) the union is thinned on a voxel grid that
    keeps the prior's Gaussian where a cell has one (:func:`server.splat.model.downsample`), so the newly seen
    parts get their share (``budget``: the run's, default ``max_gaussians``; ``spacing``: the cloud's, as
    :func:`init_spacing` gives it); returns the model and how many were added."""
    from scipy.spatial import cKDTree

    budget = budget or config.max_gaussians
    if len(points) == 0:
        return prior, 0
    cand = init_from_points(points, colors, confidence, budget, config.sh_degree, config.init_opacity, config.seed,
                            spacing=spacing)
    dist, _ = cKDTree(prior.means.detach().numpy()).query(cand.means.numpy())
    far = np.flatnonzero(dist > 1.5 * np.exp(cand.scales.numpy()).max(1))
    if len(far) == 0:
        return prior, 0
    keep_prior = np.arange(len(prior))
    if len(prior) + len(far) > budget:
        both = np.concatenate([prior.means.detach().numpy(), cand.means.numpy()[far]])
        rank = np.concatenate([np.full(len(prior), 2.0), np.ones(len(far))])
        kept = downsample(both.astype(np.float64), budget, rank, config.seed)
        keep_prior, far = kept[kept < len(prior)], far[kept[kept >= len(prior)] - len(prior)]
    base = prior.subset(torch.from_numpy(keep_prior))
    add = cand.subset(torch.from_numpy(np.sort(far)))
    d = min(base.shN.shape[1], add.shN.shape[1])
    merged = {k: torch.cat([getattr(base, k), getattr(add, k)], 0) for k in PARAM_NAMES if k != "shN"}
    merged["shN"] = torch.cat([base.shN[:, :d], add.shN[:, :d]], 0)
    return Gaussians(**merged), len(far)


def _block_max(a: np.ndarray, k: int) -> np.ndarray:
    """``a`` reduced by the maximum over ``k`` x ``k`` blocks (the last row and column of blocks may be partial)."""
    if k == 1:
        return a
    gh, gw = -(-a.shape[0] // k), -(-a.shape[1] // k)
    pad = np.full((gh * k, gw * k), a.min(initial=0), a.dtype)
    pad[:a.shape[0], :a.shape[1]] = a
    return pad.reshape(gh, k, gw, k).max(axis=(1, 3))


def fill_points(views: list[View], points: np.ndarray, cell: int, levels: int = 1, depth: str = "far",
                far_factor: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points for the parts of the training views the cloud leaves empty, on a quadtree of cells per view: each
    ``cell`` x ``cell`` pixel cell that no point of ``points`` projects into (in front of the camera) gets one point
    on its centre ray at the view's far depth (the 95th percentile of its cloud points' depths) times
    ``far_factor``; with ``levels`` > 1, inside each cell the cloud does reach, every empty half-size cell gets one
    too, down ``levels - 1`` halvings, at the far depth or (``depth`` "local") at the largest mean depth of the
    cloud's points in the enclosing cell (the surface around the hole, or the background behind an edge). Each
    point has the mean colour of its cell and a size, the cell's width at its depth. Returns ``(points, colours,
    sizes)`` (empty when everything is covered). The initial Gaussians then cover every pixel, as the sparse SfM
    points' large Gaussians do for COLMAP-initialised splats."""
    if levels < 1 or cell % (1 << (levels - 1)):
        raise InputError(f"fill: cell {cell} cannot be halved {levels - 1} times into whole pixels")
    if depth not in ("far", "local"):
        raise InputError(f"fill depth {depth!r}: expected far or local")
    out_p, out_c, out_s = [], [], []
    pts = np.asarray(points, np.float64)
    fine = cell >> (levels - 1)
    for v in views:
        w2c = np.linalg.inv(v.c2w.numpy().astype(np.float64))
        pc = pts @ w2c[:3, :3].T + w2c[:3, 3]
        z = pc[:, 2]
        front = z > 1e-6
        if not front.any():
            continue
        K = v.K.numpy().astype(np.float64)
        u = K[0, 0] * pc[front, 0] / z[front] + K[0, 2]
        w = K[1, 1] * pc[front, 1] / z[front] + K[1, 2]
        inside = (u >= 0) & (u < v.width) & (w >= 0) & (w < v.height)
        if not inside.any():
            continue
        zi = z[front][inside]
        far = float(np.percentile(zi, 95))
        cnt = np.zeros((-(-v.height // fine), -(-v.width // fine)))
        dsum = np.zeros_like(cnt)
        at = ((w[inside] // fine).astype(int), (u[inside] // fine).astype(int))
        np.add.at(cnt, at, 1.0)
        np.add.at(dsum, at, zi)
        mean_depth = dsum / np.maximum(cnt, 1.0)
        c2w = v.c2w.numpy().astype(np.float64)
        img = v.image.numpy()
        parent_hit = None
        for lvl in range(levels):
            size = cell >> lvl
            k = size // fine
            hit = _block_max(cnt, k) > 0
            if lvl == 0:
                empty = ~hit
                d_cell = np.full(hit.shape, far * far_factor)
            else:
                up = parent_hit.repeat(2, 0).repeat(2, 1)[:hit.shape[0], :hit.shape[1]]
                empty = ~hit & up
                local = _block_max(mean_depth, 2 * k).repeat(2, 0).repeat(2, 1)[:hit.shape[0], :hit.shape[1]]
                d_cell = local if depth == "local" else np.full(hit.shape, far)
            parent_hit = hit
            if not empty.any():
                continue
            cy, cx = np.nonzero(empty)
            d = d_cell[cy, cx]
            px = np.minimum((cx + 0.5) * size, v.width - 0.5)
            py = np.minimum((cy + 0.5) * size, v.height - 0.5)
            rays = np.stack([(px - K[0, 2]) / K[0, 0], (py - K[1, 2]) / K[1, 1], np.ones_like(px)], 1)
            out_p.append((rays * d[:, None]) @ c2w[:3, :3].T + c2w[:3, 3])
            out_c.append(np.array([img[y * size:(y + 1) * size, x * size:(x + 1) * size].reshape(-1, 3).mean(0)
                                   for y, x in zip(cy, cx, strict=True)]))
            out_s.append(size * d / (0.5 * (K[0, 0] + K[1, 1])))
    if not out_p:
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0)
    return np.concatenate(out_p), np.concatenate(out_c), np.concatenate(out_s)


def _view(dataset: Dataset, i: int, cam: Camera, c2w: np.ndarray, max_size: int | None, where: str) -> View:
    img = dataset.image(i, max_size, undistort=True)
    h, w = img.shape[:2]
    if abs(cam.width / cam.height - w / h) > 0.01 * (w / h):
        raise InputError(f"{where}: camera is {cam.width}x{cam.height} but image {dataset.frames[i].name} is "
                         f"{dataset.frames[i].camera.width}x{dataset.frames[i].camera.height} (aspect differs)")
    k = torch.tensor(cam.scaled_to(w, h).K, dtype=torch.float32)
    return View(dataset.frames[i].name, torch.from_numpy(np.ascontiguousarray(img)), k,
                torch.tensor(c2w, dtype=torch.float64), i)


def prepare_scene(dataset: Dataset, align_dir: Path, config: TrainConfig) -> SplatScene:
    """Read ALIGN_DIR and the dataset images; split train/test; place every test view (see evaluate.py)."""
    al = read_alignment(Path(align_dir))
    names, c2w, cams, pts, cols, conf, meta = al.names, al.c2w, al.cameras, al.points, al.colors, al.confidence, \
        al.stats
    where = str(Path(align_dir) / "transforms.json")
    reg: dict[int, int] = {}
    for k, nm in enumerate(names):
        try:
            reg[dataset.index_of(nm)] = k
        except InputError:
            try:
                reg[dataset.index_of(Path(nm).name)] = k
            except InputError as e:
                raise InputError(f"{where}: frame {nm!r} is not an image of dataset {dataset.root}") from e
    te = config.test_every
    test_ids = set(held_out(len(dataset), te, config.test_views))
    is_test = [i in test_ids for i in range(len(dataset))]
    train_ids = [i for i in range(len(dataset)) if not is_test[i] and i in reg]
    if not train_ids:
        raise InputError(f"{where}: no registered training views (test_every={te}, {len(reg)} registered)")
    pose_source = {"given": "given", "prior": "prior"}.get(meta.get("poses", "none"), "estimated")
    refine_mode = config.test_pose_refinement
    if refine_mode not in ("auto", "on", "off"):
        raise InputError(f"test_pose_refinement {refine_mode!r}: expected auto, on or off")
    check_non_negative(config, ("refine_steps", "refine_patience"), "train: ")
    do_refine = refine_mode == "on" or (refine_mode == "auto" and pose_source == "estimated")
    trains = [_view(dataset, i, cams[reg[i]], c2w[reg[i]], config.max_size, where) for i in train_ids]
    tests, refine, reg_notes = [], [], {}
    sim = None
    if dataset.has_poses and len(train_ids) >= 3:
        gt = dataset.true_poses()
        est_tr = np.stack([c2w[reg[i]] for i in train_ids])
        gt_tr = gt[train_ids]
        sim = sim3_gt_to_est(est_tr, gt_tr) + (est_tr, gt_tr)
    for i in range(len(dataset)):
        if not is_test[i]:
            continue
        nm = dataset.frames[i].name
        if i in reg:
            tests.append(_view(dataset, i, cams[reg[i]], c2w[reg[i]], config.max_size, where))
            how = "aligned"
        elif sim is not None:
            s, r, t, est_tr, gt_tr = sim
            pose = map_pose(dataset.true_poses()[i], s, r, t, est_tr, gt_tr)
            tests.append(_view(dataset, i, cams[0], pose, config.max_size, where))
            how = "sim3 from ground truth"
        else:
            reg_notes[nm] = "skipped: not registered and the dataset has no ground-truth poses"
            continue
        refine.append(do_refine)
        reg_notes[nm] = how + (" + test-time pose refinement (Gaussians frozen)" if do_refine else "")
    centres = np.stack([v.c2w[:3, 3].numpy() for v in trains])
    scale = float(1.1 * np.linalg.norm(centres - centres.mean(0), axis=1).max()) if len(trains) > 1 else 1.0
    if not scale > 0:
        scale = 1.0
    notes = {"poses": meta.get("poses", "unknown"), "pose_source": pose_source,
             "registration": reg_notes, "train_views": len(trains), "test_views": len(tests),
             "resolution": f"{trains[0].width}x{trains[0].height}", "points": len(pts)}
    return SplatScene(trains, tests, refine, pts, cols, conf, scale, notes)


def _set_threads(config: TrainConfig) -> None:
    if config.threads:
        torch.set_num_threads(config.threads)
    from server.splat.cpu import set_threads

    set_threads(torch.get_num_threads())


class Schedule(NamedTuple):
    iterations: int
    budget: int
    """Gaussians at most"""
    rate: float
    """every learning rate times this, on top of ``lr_scale``"""


def schedule(config: TrainConfig, n_views: int, pixels: int = 0) -> Schedule:
    """Iterations, Gaussian budget and learning-rate factor of a run on ``n_views`` training views of ``pixels``
    pixels in all: at least ``iterations`` and ``iterations_per_view`` per view; at least ``max_gaussians``, grown in
    proportion past ``budget_views`` views and to ``gaussians_per_view`` per view, at most ``max_gaussians_cap``
    and ``gaussians_per_megapixel`` per megapixel
    (where ``pixels`` is given); the rates times ``sqrt(lr_views / n_views)`` past ``lr_views`` views (a 50-frame
    demo and a 700-frame mission get what their size needs). A negative setting is an InputError naming it (0 is
    each one's "off")."""
    check_non_negative(config, ("iterations", "iterations_per_view", "max_gaussians", "budget_views",
                                "gaussians_per_view", "max_gaussians_cap", "gaussians_per_megapixel", "lr_views"),
                       "train: ")
    iterations = max(config.iterations, math.ceil(config.iterations_per_view * n_views))
    grown = config.gaussians_per_view * n_views
    if 0 < config.budget_views < n_views:
        grown = max(grown, math.ceil(config.max_gaussians * n_views / config.budget_views))
    budget = max(config.max_gaussians, min(grown, config.max_gaussians_cap))
    if config.gaussians_per_megapixel > 0 and pixels > 0:
        budget = max(1, min(budget, math.ceil(config.gaussians_per_megapixel * pixels / 1e6)))
    rate = math.sqrt(config.lr_views / n_views) if 0 < config.lr_views < n_views else 1.0
    return Schedule(iterations, budget, rate)


def train(scene: SplatScene, config: TrainConfig, progress: bool = True, warm: WarmStart | None = None,
          iterations: int | None = None, extend: bool = True) -> TrainOutcome:
    """Initialise Gaussians from the cloud and optimise them on the training views (the schedule's length and
    budget from :func:`schedule`).

    ``warm``: start from that model instead, extended where the cloud reaches further (:func:`extend_model`),
    at step ``min(warm.iterations, (1 - warm_min_fraction) * schedule)`` of the schedule, and train
    ``iterations`` steps (default: to the schedule's end, at least ``warm_min_fraction`` of it); ``extend``
    false: the model as it is (the scene's cloud is the one it was extended with already)."""
    if not 0.0 <= config.prune_mass <= 1.0 or not 0.0 < config.prune_at < 1.0:
        raise InputError(f"train: prune_mass {config.prune_mass} must be in [0, 1] (0: no pruning) and prune_at "
                         f"{config.prune_at} in (0, 1)")
    _set_threads(config)
    backend = pick_backend(config.rasterizer)
    total, budget, rate = schedule(config, len(scene.train_views),
                                   sum(v.width * v.height for v in scene.train_views))
    step0, warm_notes, fill = 0, None, None
    spacing = init_spacing(config, scene.points, scene.train_views)
    if warm is not None:
        g, added = extend_model(warm.gaussians, scene.points, scene.colors, scene.confidence, config, budget,
                                spacing) if extend else (warm.gaussians.detach(), 0)
        step0 = min(warm.iterations, int((1.0 - config.warm_min_fraction) * total))
        warm_notes = {"from_iterations": warm.iterations, "from_views": warm.n_views, "kept": len(warm.gaussians),
                      "added": added, "schedule_step": step0}
    else:
        g = init_from_points(scene.points, scene.colors, scene.confidence, budget, config.sh_degree,
                             config.init_opacity, config.seed, spacing=spacing)
        if config.fill_cell > 0:
            g, fill = _with_fill(g, scene, config, budget)
    n_it = total - step0 if iterations is None else iterations
    n0 = len(g)
    lrs = {k: v * rate * config.lr_scale * (config.means_lr_scale if k == "means" else 1.0)
           for k, v in default_lrs(scene.scene_scale).items()}
    strategy = DensifyStrategy(max_gaussians=max(budget, n0), refine_stop=total // 2,
                               reset_every=0) if config.densify else None
    bg = torch.tensor(config.background, dtype=torch.float32)
    res = fit(g, scene.train_views, n_it, lrs, scene.scene_scale, seed=config.seed + step0,
              ssim_lambda=config.ssim_lambda, sh_degree=config.sh_degree, strategy=strategy, lr_final=config.lr_final,
              means_lr_final=config.means_lr_final, refine_cameras=refines_cameras(config, scene),
              camera_lr=config.camera_lr, camera_span=config.camera_span,
              camera_rot_lr=config.camera_rot_lr, background=bg, coarse_factor=config.coarse_factor,
              coarse_fraction=config.coarse_fraction, prune_mass=config.prune_mass, prune_at=config.prune_at,
              backend=backend, progress=progress, step0=step0, schedule=total)
    return TrainOutcome(g, n_it, res["seconds"], res["it_per_s"], res, n0, backend, warm_notes, fill)


def init_spacing(config: TrainConfig, points: np.ndarray, views: list[View]) -> np.ndarray | None:
    """How far apart the initial Gaussians may be at each point of the cloud, relative to each other
    (``init_spacing``): ``views``, its distance to the nearest training camera centre, clipped to within 16x of the
    median (so a pixel's footprint, not one world grid, sets how densely the budget covers a surface); ``world``:
    none (one grid)."""
    if config.init_spacing not in ("world", "views"):
        raise InputError(f"train: init_spacing {config.init_spacing!r}: expected world or views")
    if config.init_spacing == "world" or len(points) == 0 or not views:
        return None
    from scipy.spatial import cKDTree

    centres = np.stack([v.c2w[:3, 3].numpy() for v in views]).astype(np.float64)
    d, _ = cKDTree(centres).query(np.asarray(points, np.float64))
    med = max(float(np.median(d)), 1e-9)
    return np.clip(d, med / 16, med * 16)


def refines_cameras(config: TrainConfig, scene: SplatScene) -> bool:
    """Whether training refines the training poses: ``refine_cameras`` on, or auto where the poses rest on
    odometry priors (the scene's ``pose_source``)."""
    if config.refine_cameras not in ("auto", "on", "off"):
        raise InputError(f"train: refine_cameras {config.refine_cameras!r}: expected auto, on or off")
    return config.refine_cameras == "on" or (config.refine_cameras == "auto"
                                             and scene.notes.get("pose_source") == "prior")


def camera_refinement_note(config: TrainConfig, outcome: TrainOutcome) -> dict:
    """What train.json says of camera refinement: the setting, whether it ran, its knots and how far it moved the
    knots' centres (median and largest, scene units)."""
    deltas = outcome.curves.get("camera_deltas")
    if deltas is None:
        return {"setting": config.refine_cameras, "ran": False}
    shift = np.linalg.norm(np.asarray(deltas)[:, 3:], axis=1)
    return {"setting": config.refine_cameras, "ran": True, "knots": len(deltas), "span": config.camera_span,
            "median_shift": float(np.median(shift)), "max_shift": float(shift.max())}


def _with_fill(g: Gaussians, scene: SplatScene, config: TrainConfig, budget: int) -> tuple[Gaussians, dict]:
    """``g`` plus Gaussians for what the cloud misses (:func:`fill_points`), each as wide as ``fill_scale`` times
    its cell at its depth, at opacity ``fill_opacity``; the cloud's Gaussians give way past the budget; returns the
    model and a note (cell, levels, how many added)."""
    pts, cols, sizes = fill_points(scene.train_views, g.means.numpy(), config.fill_cell, config.fill_levels,
                                   config.fill_depth, config.fill_far)
    note = {"cell": config.fill_cell, "levels": config.fill_levels, "gaussians": 0}
    if len(pts) < 2:
        return g, note
    opacity = config.init_opacity if config.fill_opacity is None else config.fill_opacity
    add = init_from_points(pts, cols, None, min(len(pts), budget // 2), config.sh_degree, opacity, config.seed,
                           name="fill points", sizes=config.fill_scale * sizes)
    if len(g) + len(add) > budget:
        means = g.means.numpy().astype(np.float64)
        g = g.subset(torch.from_numpy(np.sort(downsample(means, budget - len(add), None, config.seed,
                                                           init_spacing(config, means, scene.train_views)))))
    d = min(g.shN.shape[1], add.shN.shape[1])
    merged = {k: torch.cat([getattr(g, k), getattr(add, k)], 0) for k in PARAM_NAMES if k != "shN"}
    merged["shN"] = torch.cat([g.shN[:, :d], add.shN[:, :d]], 0)
    return Gaussians(**merged), {**note, "gaussians": len(add)}


def _corrected(views: list[View], outcome: TrainOutcome) -> list[View]:
    deltas = outcome.curves.get("camera_deltas")
    if deltas is None:
        return views
    d, knots = torch.tensor(deltas, dtype=torch.float64), np.asarray(outcome.curves["camera_knots"])
    with torch.no_grad():
        return [replace(v, c2w=correct_c2w(v.c2w, correction_at(knots, d, v.index))) for v in views]


def refined_train_views(scene: SplatScene, outcome: TrainOutcome) -> list[View]:
    """The training views at the poses training ended with (``refine_cameras``), else as they were."""
    return _corrected(scene.train_views, outcome)


def corrected_test_views(scene: SplatScene, outcome: TrainOutcome) -> list[View]:
    """The held-out views moved the way training moved the training poses around them: the correction
    interpolated at their dataset index between the neighbouring knots (with one knot per training view: between
    the training views before and after them in the flight). No held-out pixel is used, and a drift of the whole
    frame during training moves the held-out views with it. Without ``refine_cameras``: the views as they were."""
    return _corrected(scene.test_views, outcome)


def evaluate(scene: SplatScene, outcome: TrainOutcome, out_dir: Path, config: TrainConfig,
             progress: bool = True) -> dict:
    """Score the held-out views; writes ``renders/test/<name>.png`` and ``renders/gt/<name>.png``; says on stderr
    (with ``progress``) and in ``test_view_registration`` how the test views were placed."""
    _set_threads(config)
    bg = torch.tensor(config.background, dtype=torch.float32)
    res = evaluate_views(outcome.gaussians, corrected_test_views(scene, outcome), Path(out_dir), scene.test_refine,
                         config.refine_steps, bg, outcome.backend, config.refine_patience)
    summary = registration_summary(scene, config)
    if outcome.curves.get("camera_deltas") is not None:
        summary += ("; the training poses were refined during training and each test view moved with the "
                    "training views' corrections around it")
    if progress:
        print(f"evaluate: {summary}", file=sys.stderr, flush=True)
    return {"psnr": res["psnr"], "ssim": res["ssim"], "test_images": [v.name for v in scene.test_views],
            "renders": [stem_png(v.name) for v in scene.test_views], "test_view_registration": summary,
            "registration": scene.notes["registration"], "per_view": res["per_view"],
            "lpips": "not computed (needs network weights that cannot be fetched)"}


def registration_summary(scene: SplatScene, config: TrainConfig) -> str:
    """One plain sentence: where the test views' poses came from and whether they were refined."""
    plain = {"aligned": "the alignment's pose (the aligner saw the image, the splat trainer did not)",
             "sim3 from ground truth": "a Sim(3) fit (Umeyama) from ground truth to the training cameras, the "
                                       "ground-truth test pose mapped through it"}
    counts: dict[str, int] = {}
    for note in scene.notes["registration"].values():
        base = note.split(" + ")[0]
        counts[plain.get(base, base)] = counts.get(plain.get(base, base), 0) + 1
    n = len(scene.test_views)
    if scene.notes["pose_source"] == "estimated":
        text = f"poses were estimated ({scene.notes['poses']}), so the {n} test views were registered first: "
    elif scene.notes["pose_source"] == "prior":
        text = (f"poses were estimated with the dataset's odometry as priors, in its frame; the {n} test views were "
                "registered first: ")
    else:
        text = f"poses were given (the dataset's own); the {n} test views were placed: "
    text += "; ".join(f"{k} by {how}" for how, k in counts.items())
    refined = sum(scene.test_refine) if config.refine_steps > 0 else 0
    if refined:
        text += (f"; then test-time pose refinement with the Gaussians frozen ({config.refine_steps} Adam steps on "
                 f"an se(3) correction, as InstantSplat) on {refined} of them")
    else:
        text += "; no test-time pose refinement"
    return text


def export(outcome: TrainOutcome, out_dir: Path) -> None:
    """``splat.ply`` (INRIA 3DGS layout) and ``splat.splat``."""
    from server.splat.export import save_ply, save_splat

    save_ply(outcome.gaussians, Path(out_dir) / "splat.ply")
    save_splat(outcome.gaussians, Path(out_dir) / "splat.splat")


def _fit_psnr(curve: list[float]) -> float | None:
    """Mean training-view PSNR over the last tenth of the steps (each step's view before its update): how well
    the model fits what it trains on, beside the held-out PSNR."""
    if not curve:
        return None
    return round(float(np.mean(curve[-max(1, len(curve) // 10):])), 3)


def _thin(curve: list[float], n: int = 100) -> list[float]:
    if len(curve) <= n:
        return [round(x, 5) for x in curve]
    step = len(curve) / n
    return [round(float(np.mean(curve[int(k * step):int((k + 1) * step)])), 5) for k in range(n)]


def train_dataset(dataset: Dataset, align_dir: Path, out_dir: Path, config: TrainConfig | None = None,
                  progress: bool = True) -> dict:
    """Prepare, train, evaluate, export; writes ``OUT/train.json`` and returns its content."""
    config = config or TrainConfig()
    t0 = time.perf_counter()
    scene = prepare_scene(dataset, Path(align_dir), config)
    outcome = train(scene, config, progress)
    t_train = time.perf_counter()
    ev = evaluate(scene, outcome, Path(out_dir), config, progress)
    export(outcome, Path(out_dir))
    out = {"psnr": ev["psnr"], "ssim": ev["ssim"], "iterations": outcome.iterations,
           "seconds": round(outcome.seconds, 3), "gaussians": len(outcome.gaussians),
           "it_per_s": round(outcome.it_per_s, 3), "test_images": ev["test_images"],
           "initial_gaussians": outcome.initial_gaussians, "fill": outcome.fill, "rasterizer": outcome.backend,
           "coarse_steps": outcome.curves.get("coarse_steps", 0), "pruning": outcome.curves.get("pruning"),
           "resolution": scene.notes["resolution"], "train_views": scene.notes["train_views"],
           "pose_source": scene.notes["pose_source"], "test_view_registration": ev["test_view_registration"],
           "registration": ev["registration"],
           "per_view": ev["per_view"], "lpips": ev["lpips"], "eval_seconds": round(time.perf_counter() - t_train, 3),
           "total_seconds": round(time.perf_counter() - t0, 3), "loss_curve": outcome.history()["loss"],
           "train_psnr_end": _fit_psnr(outcome.curves["psnr"]),
           "densify_events": outcome.curves["events"], "config": asdict(config),
           "skipped_files": list(dataset.skipped)}
    write_json(Path(out_dir) / "train.json", out, default=float)
    return out
