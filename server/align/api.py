"""Scene geometry from the selected pairs: ``align_dataset`` (both routes), ``align_pointmaps`` (Eq. 10 +
fusion + metrics, after per-pair inference), and the output folder (``write_alignment`` / ``read_alignment``).

Reading choices (see the issue): a reconstruction from images alone (``--poses none``) is in its own frame, up
to a similarity; the metrics fit a Sim(3) to the ground truth (``ground_truth.json`` where present, else the
dataset poses) only to measure. ``--poses prior`` takes the dataset poses as they are (a drone mission's recorded
odometry) as weighted priors; nothing here makes priors up from ground truth (``benchmarks/priors.py`` perturbs a
posed photo set's poses for benchmarks). ``--poses given`` trusts the dataset poses (strong priors). With priors
every view gets a pose, but only those the images constrained count as registered (``n_registered``); the others
keep their prior pose (or its rotation) and are counted as ``n_placed_by_prior``, with ATE over the estimated views
(``ate_estimated``) beside the ATE of every pose written out (``ate_all`` = ``ate``). ``points_source`` says what
the cloud is. Pairs whose backend failed are dropped; without priors only the largest connected component of what
is left is registered (the input pair graph itself must be connected, else an InputError names its components)."""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from server.align.config import AlignConfig
from server.align.global_align import global_align
from server.pointmaps.base import PairPointmap
from server.views import View, load_views
from shared.camera import Camera, invert_pose
from shared.datasets import (
    Dataset,
    read_ply_vertices,
    read_transforms,
    write_colmap_text,
    write_points_ply,
    write_transforms,
)
from shared.errors import InputError
from shared.files import write_json
from shared.images import fit_size
from shared.metrics import ate as ate_metric
from shared.pairs import PairSet, strategy_pairs

__all__ = ["AlignConfig", "AlignResult", "align_dataset", "align_pointmaps", "write_alignment", "read_alignment",
           "resolve_pairs", "resolve_route", "resolve_poses", "check_pair_graph"]

ROUTES = ("pointmaps", "sfm")
POSES = ("none", "prior", "given")


@dataclass
class AlignResult:
    names: list[str]  # registered views (input file names)
    c2w: np.ndarray  # (N,4,4) OpenCV camera-to-world
    cameras: list[Camera]  # at the evaluated size (undistorted)
    points: np.ndarray  # fused cloud (M,3)
    colors: np.ndarray  # (M,3) float in [0, 1]
    confidence: np.ndarray | None
    stats: dict  # align.json


# ------------------------------------------------------------------------------------------- inputs


def resolve_pairs(dataset: Dataset, pairs: PairSet | None) -> tuple[PairSet, str]:
    """The pairs to use and where they came from: given, ``DIR/pairs.json`` beside the dataset, or swin-5."""
    skipped = [s["name"] for s in dataset.skipped]  # broken files the reader left out: no pairs with them
    if pairs is not None:
        return pairs.without(skipped), "given"
    p = Path(dataset.root) / "pairs.json"
    if p.is_file():
        return PairSet.load(p).without(skipped), str(p)
    return strategy_pairs(list(dataset.names), "swin-5"), "swin-5 (no pairs given)"


def check_pair_graph(pairs: PairSet, allow_disconnected: bool = False) -> None:
    """An empty or disconnected pair graph is an InputError naming its components (a disconnected one is allowed
    with pose priors, which place every component)."""
    if len(pairs.keyframes) < 2:
        raise InputError(f"pair graph: need at least 2 keyframes, got {len(pairs.keyframes)}")
    if not pairs.pairs:
        raise InputError(f"pair graph is empty: {len(pairs.keyframes)} keyframes and no pairs")
    comps = pairs.components()
    if len(comps) > 1 and not allow_disconnected:
        def show(c: list[int]) -> str:
            names = [pairs.keyframes[k] for k in c]
            return "[" + ", ".join(names[:4]) + (f", ... ({len(c)} views)" if len(c) > 4 else "") + "]"

        raise InputError(f"pair graph is disconnected: {len(comps)} components " + "; ".join(show(c) for c in comps))


def _metrics(c2w: np.ndarray, views: list[View], reg: np.ndarray) -> dict:
    gts = [v.c2w_gt for v, r in zip(views, reg, strict=True) if r]
    if len(gts) < 3 or any(g is None for g in gts):
        return {"ate": None, "rre_deg": None}
    m = ate_metric(c2w[reg], np.stack(gts))
    return {"ate": m["ate"], "rre_deg": m["rre_deg"], "ate_rms": m["ate_rms"]}


def _pose_stats(c2w: np.ndarray, views: list[View], estimated: np.ndarray, placed: np.ndarray) -> dict:
    """Counts and ATE that say what the geometry estimated: ``n_registered`` counts the views the images posed,
    ``n_placed_by_prior`` those that only kept their prior pose (or its rotation); ``ate_estimated`` is over the
    former, ``ate_all`` (= ``ate``, the poses written out) over both."""
    posed = estimated | placed
    m_all, m_est = _metrics(c2w, views, posed), _metrics(c2w, views, estimated)
    return {"n_registered": int(estimated.sum()), "n_placed_by_prior": int(placed.sum()),
            "views_placed_by_prior": [v.name for v, p in zip(views, placed, strict=True) if p],
            "views_unposed": [v.name for v, p in zip(views, posed, strict=True) if not p],
            **m_all, "ate_all": m_all["ate"], "ate_estimated": m_est["ate"], "rre_deg_estimated": m_est["rre_deg"]}


def _priors_for(views: list[View], poses: str, cfg: AlignConfig) -> tuple[np.ndarray | None, float | None]:
    if poses not in POSES:
        raise InputError(f"--poses {poses!r}: expected one of {', '.join(POSES)}")
    if poses == "none":
        return None, None
    if any(v.c2w_prior is None for v in views):
        raise InputError(f"--poses {poses}: the dataset has no poses for every view")
    recorded = np.stack([v.c2w_prior for v in views])  # what the dataset (the drone's odometry) says
    return recorded, cfg.priors.given_weight if poses == "given" else cfg.priors.weight


# ------------------------------------------------------------------------------------------ pointmaps


def _fuse(views: list[View], pms: list[PairPointmap], sims: list, cfg: AlignConfig, progress: bool
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    from server.align.fusion import fuse_pointmaps

    f = cfg.fusion
    return fuse_pointmaps([v.image for v in views], pms, sims, f.conf_threshold, f.voxel, f.stride,
                          f.outlier_neighbors, f.outlier_std, f.max_points, progress)


def align_pointmaps(views: list[View], pointmaps: list[PairPointmap], poses: str = "none",
                    config: AlignConfig | None = None, progress: bool = True) -> AlignResult:
    """Global alignment (Eq. 10) + fusion + metrics, after per-pair inference."""

    cfg = config or AlignConfig()
    t0 = time.perf_counter()
    if not pointmaps:
        raise InputError("pair graph is empty: no pointmaps to align")
    for p in pointmaps:
        if not (0 <= p.i < len(views) and 0 <= p.j < len(views)):
            raise InputError(f"pointmap pair ({p.i}, {p.j}) is out of range for {len(views)} views")
        p.validate(f"pointmap of pair ({views[p.i].name}, {views[p.j].name})")
        for v, conf in ((views[p.i], p.conf_i), (views[p.j], p.conf_j)):  # validate: conf is pts' size
            if conf.shape != v.image.shape[:2]:
                raise InputError(f"pointmap of view {v.name!r} is {conf.shape} but its image is "
                                 f"{v.image.shape[:2]}")
    check_pair_graph(PairSet([v.name for v in views], [(p.i, p.j) for p in pointmaps]), poses != "none")
    priors, pw = _priors_for(views, poses, cfg)
    al = global_align(len(views), pointmaps, [v.camera for v in views], priors, pw, cfg, progress)
    t_align = time.perf_counter() - t0
    t0 = time.perf_counter()
    pts, cols, conf = _fuse(views, al.edges, al.sim3, cfg, progress)
    t_fuse = time.perf_counter() - t0
    reg = al.registered
    placed = al.placed_by_prior if al.placed_by_prior is not None else np.zeros(len(views), bool)
    stats = {"n_views": len(views), **_pose_stats(al.c2w, views, reg & ~placed, placed), "n_pairs": len(pointmaps),
             "n_pairs_used": len(al.edges), "dropped_pairs": [[int(i), int(j)] for i, j in al.dropped],
             # used pairs whose relative pose the backend refined from the odometry (matching failed on them)
             "n_pairs_seeded": sum(bool(p.seeded) for p in al.edges),
             "seconds": t_align + t_fuse, "route": "pointmaps",
             "backend": None, "poses": poses, "solver": cfg.solver.method,
             "seconds_detail": {"align": t_align, "fusion": t_fuse}, "n_points": len(pts),
             "points_source": "fused pointmaps", "align_cost": al.cost[-1] if al.cost else None,
             "align_iters": len(al.cost), "align_init": al.init}
    if priors is not None:
        stats["prior_metrics"] = _metrics(priors, views, np.ones(len(views), bool))
    return AlignResult([v.name for v, r in zip(views, reg, strict=True) if r], al.c2w[reg],
                       [v.camera for v, r in zip(views, reg, strict=True) if r], pts, cols, conf, stats)


def infer_pointmaps(views: list[View], pairs: list[tuple[int, int]], backend: str = "stereo",
                    progress: bool = True) -> list[PairPointmap]:
    """Run the backend on every pair (one call per pair; the Prefect flow maps this over pairs)."""
    from server.pointmaps import get_backend

    be = get_backend(backend)
    it = pairs
    if progress:
        from shared.progress import progress as bar

        it = bar(pairs, desc=f"pointmaps ({backend})", unit="pair")
    return [be.infer(views[i], views[j], i, j) for i, j in it]


# -------------------------------------------------------------------------------------------- sfm route


def _dense_pairs(pairs: list[tuple[int, int]], sr, c2w: np.ndarray, mode: str) -> list[tuple[int, int]]:  # noqa: ANN001
    """Pairs to densify: registered, with shared tracks; ``per-view`` keeps for each view its pair with the most
    shared tracks among those with a triangulation angle of at least 3 degrees at the median track depth."""
    ok = [(i, j) for i, j in pairs if sr.registered[i] and sr.registered[j] and (i, j) in sr.tracks
          and len(sr.tracks[(i, j)][0]) >= 8]
    if mode == "all":
        return ok
    if mode != "per-view":
        raise InputError(f"dense_pairs {mode!r}: expected per-view or all")
    depth = 1.0
    cen = np.array([c2w[k][:3, 3] for k in range(len(c2w)) if sr.registered[k]]).reshape(-1, 3)
    if len(sr.points) and len(cen):
        depth = float(np.median(np.linalg.norm(sr.points[:, None, :] - cen[None, :min(len(cen), 8)], axis=2)))
    best: dict[int, tuple[int, tuple[int, int]]] = {}
    for i, j in ok:
        base = float(np.linalg.norm(c2w[i][:3, 3] - c2w[j][:3, 3]))
        if np.degrees(2 * np.arctan2(base / 2, depth)) < 3.0:
            continue
        n = len(sr.tracks[(i, j)][0])
        for v in (i, j):
            if v not in best or n > best[v][0]:
                best[v] = (n, (i, j))
    return sorted({q for _, q in best.values()})


def _rot_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip((np.trace(a[:3, :3].T @ b[:3, :3]) - 1) / 2, -1, 1))))


def _sfm_route(views: list[View], pairs: list[tuple[int, int]], poses: str, cfg: AlignConfig,
               progress: bool) -> AlignResult:
    from server.align.sfm import run_sfm
    from server.pointmaps.stereo import StereoConfig, stereo_pointmaps

    priors, _ = _priors_for(views, poses, cfg)
    prior_std, n_reset = None, 0
    if priors is not None:
        c = priors[:, :3, 3]
        diag = float(np.linalg.norm(c.max(0) - c.min(0))) or 1.0
        prior_std = diag * (0.001 if poses == "given" else max(cfg.priors.noise_pos, 1e-4) * 2)
    t0 = time.perf_counter()
    fo = cfg.sfm.first_octave if cfg.sfm.first_octave is not None else (-1 if priors is not None else 0)

    def sfm(first_octave: int):  # noqa: ANN202
        return run_sfm(views, pairs, cfg.sfm.mapper, priors, prior_std, progress=progress,
                       max_features=cfg.sfm.max_features, first_octave=first_octave, bridge=cfg.sfm.bridge,
                       prior_mode=cfg.sfm.prior_mode, repeatable=cfg.sfm.repeatable)

    sr = sfm(fo)
    retried = False
    if cfg.sfm.first_octave is None and fo == 0 and sr.registered.sum() < 0.5 * len(views):
        sr, retried = sfm(-1), True  # too few registered: again with the upsampled octave (more features)
    c2w, est = sr.c2w, sr.registered.copy()
    placed = np.zeros(len(views), bool)
    if priors is not None:
        # the reconstruction is in the priors' frame (pose-prior BA); views it could not register keep the prior
        # and are counted as placed by it, not registered
        for k in np.nonzero(~est)[0]:
            if np.allclose(c2w[k], np.eye(4)):  # not posed at all (mapper mode): keep the prior
                c2w[k] = priors[k]
        placed = ~est
        # a view the images turned away from its prior by more than the priors' tolerance (aliased matches on
        # repeated structure) keeps the prior's rotation (the same gate as the pointmaps route's prior_gate; its
        # centre is held by the position priors already). Simulated warehouse, --poses prior: ~40 of 96 views,
        # mean rotation error 14.9 -> 2.8 deg, ATE 1.25% -> 1.43% (BA runs differ; the priors alone 1.44%)
        tol = cfg.gates.prior_deg + 3 * (np.sqrt(2) * cfg.priors.noise_rot_deg + cfg.priors.drift_rot_deg)
        off = [k for k in range(len(views)) if _rot_deg(c2w[k], priors[k]) > tol]
        for k in off:
            c2w[k][:3, :3] = priors[k][:3, :3]
            placed[k], est[k] = True, False  # its rotation is the prior's, not the images'
        n_reset = len(off)
    reg = est | placed
    t_sfm = time.perf_counter() - t0
    t0 = time.perf_counter()
    scfg = StereoConfig()
    pms, sims = [], []
    it = _dense_pairs(pairs, sr, c2w, cfg.sfm.dense_pairs)
    if progress:
        from shared.progress import progress as bar

        it = bar(it, desc="dense stereo", unit="pair")
    for i, j in it:
        t_ji = invert_pose(c2w[j]) @ c2w[i]
        d = stereo_pointmaps(views[i].image, views[j].image, views[i].camera, views[j].camera, t_ji[:3, :3],
                             t_ji[:3, 3], scfg, sr.tracks[(i, j)])
        if d is None:
            continue
        pi, pj, ci, cj, _ = d
        pms.append(PairPointmap(i, j, pi, pj, ci, cj, invert_pose(t_ji), float(len(sr.tracks[(i, j)][0]))))
        sims.append((1.0, c2w[i][:3, :3], c2w[i][:3, 3]))
    t_dense = time.perf_counter() - t0
    t0 = time.perf_counter()
    pts, cols, conf = _fuse(views, pms, sims, cfg, progress)
    points_source = "dense stereo"
    if len(pts) == 0 and len(sr.points):
        pts, cols, conf = sr.points, sr.colors, np.ones(len(sr.points))
        points_source = "sparse SfM points (dense fusion was empty)"
        if progress:
            print(f"align: dense fusion of {len(pms)} pairs gave no points; using the {len(pts)} sparse SfM points",
                  file=sys.stderr)
    t_fuse = time.perf_counter() - t0
    stats = {"n_views": len(views), **_pose_stats(c2w, views, est, placed), "n_pairs": len(pairs),
             "n_pairs_dense": len(pms), "seconds": t_sfm + t_dense + t_fuse, "route": "sfm",
             "backend": "pycolmap+stereo", "poses": poses, "mapper": cfg.sfm.mapper, "n_points": len(pts),
             "points_source": points_source, "n_sparse_points": len(sr.points),
             "n_bridge_pairs": sr.n_bridge_pairs, "n_reset_to_prior": n_reset,
             "sfm_first_octave": -1 if retried else fo,
             "seconds_detail": {**sr.seconds, "dense": t_dense, "fusion": t_fuse}}
    if priors is not None:
        stats["prior_metrics"] = _metrics(priors, views, np.ones(len(views), bool))
    return AlignResult([v.name for v, r in zip(views, reg, strict=True) if r], c2w[reg],
                       [v.camera for v, r in zip(views, reg, strict=True) if r], pts, cols, conf, stats)


# ------------------------------------------------------------------------------------------------- API


def resolve_route(route: str, backend: str, has_depth: bool) -> tuple[str, str]:
    """``(route, backend)`` with "auto" resolved: the depth backend with RGB-D, otherwise stereo; the pointmaps
    route for depth and ONNX backends, otherwise sfm (the route measured best on CPU, README)."""
    if backend == "auto":
        backend = "depth" if has_depth else "stereo"
    if route == "auto":
        route = "pointmaps" if backend == "depth" or backend.startswith("onnx") else "sfm"
    if route not in ROUTES:
        raise InputError(f"--route {route!r}: expected auto or one of {', '.join(ROUTES)}")
    return route, backend


def resolve_poses(poses: str, dataset: Dataset) -> tuple[str, str]:
    """``(poses, why)`` with "auto" resolved: ``prior`` when every frame has a pose and the dataset says they are
    recorded odometry (``transforms.json``'s ``poses`` field, as ``exploregs simulate`` and the mission store write
    it), else ``none``; ``why`` is one phrase for the summary."""
    if poses not in ("auto", *POSES):
        raise InputError(f"--poses {poses!r}: expected auto or one of {', '.join(POSES)}")
    said = str(dataset.meta.get("poses", ""))
    if poses != "auto":
        return poses, f"--poses {poses}"
    if dataset.has_poses and "odometry" in said.lower():
        return "prior", f"auto: the dataset's poses are recorded odometry ({said})"
    if dataset.has_poses:
        return "none", "auto: the dataset's poses are not marked as odometry (kept for the metrics only)"
    return "none", "auto: the dataset has no poses"


def align_dataset(dataset: Dataset, pairs: PairSet | None = None, config: AlignConfig | None = None,
                  progress: bool = True) -> AlignResult:
    """Poses and a fused cloud for the keyframes of ``pairs`` (see the module docs for where pairs come from);
    ``config.route``/``backend`` "auto" resolve by :func:`resolve_route`."""
    cfg = config or AlignConfig()
    route, backend = resolve_route(cfg.route, cfg.backend, dataset.has_depth)
    max_size = cfg.max_size
    poses, poses_why = resolve_poses(cfg.poses, dataset)
    t_all = time.perf_counter()
    ps, source = resolve_pairs(dataset, pairs)
    check_pair_graph(ps, poses != "none")
    views = load_views(dataset, ps.keyframes, max_size, progress)
    t_load = time.perf_counter() - t_all
    if route == "sfm":
        res = _sfm_route(views, ps.pairs, poses, cfg, progress)
        res.stats["seconds_detail"]["load"] = t_load
    else:
        t0 = time.perf_counter()
        pms = infer_pointmaps(views, ps.pairs, backend, progress)
        t_inf = time.perf_counter() - t0
        res = align_pointmaps(views, pms, poses, cfg, progress)
        res.stats["backend"] = backend
        res.stats["seconds_detail"].update({"load": t_load, "pointmaps": t_inf})
    res.stats["seconds"] = time.perf_counter() - t_all
    res.stats["pairs_source"] = source
    res.stats["poses_source"] = poses_why
    res.stats["max_size"] = max_size
    res.stats["dataset"] = str(dataset.root)
    res.stats["skipped_files"] = list(dataset.skipped)
    return res


def _jsonable(x):  # noqa: ANN001, ANN202
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, float) and not np.isfinite(x):
        return None
    return x


def write_alignment(result: AlignResult, out_dir: Path, dataset: Dataset | None = None) -> None:
    """``points.ply``, ``sparse/0/{cameras,images,points3D}.txt``, ``transforms.json``, ``align.json``.

    COLMAP and transforms.json carry the cameras at the evaluated size without distortion (the images the
    poses were found on are the undistorted ones); ``file_path`` is the input's file name and
    ``dataset_root`` says where those files are."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_points_ply(out / "points.ply", result.points, result.colors, confidence=result.confidence)
    write_colmap_text(out / "sparse" / "0", result.names, result.c2w, result.cameras, result.points, result.colors)
    root = result.stats.get("dataset") or (str(dataset.root) if dataset is not None else None)
    extra = {"dataset_root": root, "undistorted": True, "max_size": result.stats.get("max_size")}
    write_transforms(out / "transforms.json", result.names, result.c2w, result.cameras, extra)
    write_json(out / "align.json", _jsonable(result.stats))


def read_alignment(align_dir: Path, where: str = "--points") -> AlignResult:
    """What :func:`write_alignment` wrote (the splat trainer's input); ``stats`` is align.json (empty when the
    folder has none). A missing file, malformed JSON, an empty cloud or non-finite points raise an InputError
    naming the file (``where`` names the option the folder came from)."""
    d = Path(align_dir)
    if not d.is_dir():
        raise InputError(f"{where} {d}: alignment folder not found")
    for f in ("transforms.json", "points.ply"):
        if not (d / f).is_file():
            raise InputError(f"{where} {d}: no {f} (is this an `exploregs align` output folder?)")
    stats: dict = {}
    if (d / "align.json").is_file():
        try:
            stats = json.loads((d / "align.json").read_text())
        except ValueError as e:
            raise InputError(f"{d / 'align.json'}: not valid JSON ({e})") from e
    ds = read_transforms(d / "transforms.json")
    try:
        names = [fr["file_path"] for fr in json.loads((d / "transforms.json").read_text())["frames"]]
    except (ValueError, KeyError, TypeError) as e:
        raise InputError(f"{d / 'transforms.json'}: malformed ({e})") from e
    v = read_ply_vertices(d / "points.ply")
    fields = v.dtype.names or ()
    if not {"x", "y", "z"} <= set(fields):
        raise InputError(f"{d / 'points.ply'}: PLY has no x/y/z")
    pts = np.stack([v["x"], v["y"], v["z"]], 1).astype(np.float64)
    cols = (np.stack([v["red"], v["green"], v["blue"]], 1).astype(np.float64) / 255.0
            if {"red", "green", "blue"} <= set(fields) else np.full((len(pts), 3), 0.5))
    conf = np.asarray(v["confidence"], np.float64) if "confidence" in fields else None
    if len(pts) == 0:
        raise InputError(f"{d / 'points.ply'}: the point cloud is empty (nothing to initialise the Gaussians)")
    bad = int((~np.isfinite(pts)).any(1).sum())
    if bad:
        raise InputError(f"{d / 'points.ply'}: {bad} of {len(pts)} points contain NaN or infinite coordinates")
    return AlignResult(names, ds.poses(), [f.camera for f in ds.frames], pts, cols, conf, stats)


def eval_size_camera(camera: Camera, max_size: int | None) -> Camera:
    """The undistorted camera at the evaluated size (what :func:`server.views.load_views` gives)."""
    w, h = fit_size(camera.width, camera.height, max_size)
    return camera.scaled_to(w, h).undistorted()
