"""The pipeline's stages as plain functions over files in the run folder.

Each stage reads what the previous one wrote under ``RunConfig.out`` and returns a small JSON-able dict, so
the Prefect flow (:mod:`flows.pipeline`) can persist and cache it, and the local engine (:mod:`flows.local`)
can run the same code in one process with no Prefect at all. Heavy imports stay inside the functions.
"""

from __future__ import annotations

import contextvars
import hashlib
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from flows.config import RunConfig
from shared.datasets import Dataset, open_dataset
from shared.errors import InputError
from shared.files import write_bytes, write_json
from shared.pairs import PairSet, attach_frames, bridge_components

STAGES = ("select", "pointmaps", "align", "train", "eval", "report")


class InjectedFailure(RuntimeError):
    """Raised by a stage named in ``RunConfig.fail_stage`` (tests of resume)."""


_LISTENER: contextvars.ContextVar[Callable[[str], None] | None] = contextvars.ContextVar("exploregs_stage_listener",
                                                                                       default=None)


def listen(callback: Callable[[str], None] | None) -> contextvars.Token:
    """Route this context's stage messages (:func:`log` lines and ``"<stage>: started"``) to ``callback`` too
    (the streaming server publishes them as progress); Prefect task threads inherit the context."""
    return _LISTENER.set(callback)


def _notify(msg: str) -> None:
    cb = _LISTENER.get()
    if cb is not None:
        cb(msg)


def log(msg: str) -> None:
    print(f"[exploregs] {msg}", file=sys.stderr, flush=True)
    _notify(msg)


def maybe_fail(cfg: RunConfig, stage: str) -> None:
    """Record that ``stage`` executed (``.cache/executions.log``) and raise if the config injects a failure."""
    cfg.cache_dir.mkdir(parents=True, exist_ok=True)
    with open(cfg.cache_dir / "executions.log", "a") as f:
        f.write(stage + "\n")
    _notify(f"{stage}: started")
    if cfg.fail_stage == stage:
        raise InjectedFailure(f"injected failure in stage {stage}")


def open_run_dataset(cfg: RunConfig) -> Dataset:
    """Open the dataset, failing at once with a message naming it when it is missing or empty."""
    p = Path(cfg.dataset)
    if not p.exists():
        raise InputError(f"dataset not found: {p}")
    if p.is_dir() and not any(p.iterdir()):
        raise InputError(f"dataset folder is empty: {p}")
    ds = open_dataset(p, cfg.intrinsics, cfg.strict)
    if len(ds) < 2:
        raise InputError(f"dataset {p} has {len(ds)} image(s); a reconstruction needs at least 2")
    return ds


def dataset_fingerprint(cfg: RunConfig) -> str:
    """Hash of the dataset's file list, sizes and mtimes plus the options that change results."""
    ds = open_run_dataset(cfg)
    h = hashlib.sha1()
    for f in ds.frames:
        st = f.path.stat()
        h.update(f"{f.name}:{st.st_size}:{int(st.st_mtime)};".encode())
    opts = cfg.to_dict()
    for k in ("out", "engine"):
        opts.pop(k)
    h.update(json.dumps(opts, sort_keys=True).encode())
    return h.hexdigest()[:16]


def resolve_backend(cfg: RunConfig, ds: Dataset) -> tuple[str, str]:
    """``(route, backend)`` for "auto": depth pointmaps with RGB-D, otherwise the route measured best on CPU."""
    route, backend = cfg.route, cfg.backend
    if backend == "auto":
        backend = "depth" if ds.has_depth else "stereo"
    if route == "auto":
        route = "pointmaps" if backend == "depth" or backend.startswith("onnx") else "sfm"
    return route, backend


def split_views(ds: Dataset, test_every: int) -> tuple[list[int], list[int]]:
    """Train and test frame indices: every ``test_every``-th frame in file order is held out (i % k == 0)."""
    if test_every and test_every > 0 and len(ds) >= 2 * test_every // 2 + 2:
        test = [i for i in range(len(ds)) if i % test_every == 0]
    else:
        test = []
    train = [i for i in range(len(ds)) if i not in set(test)]
    return train, test


# ------------------------------------------------------------------------------------------- select


def _bridge(ps: PairSet) -> tuple[PairSet, int]:
    """:func:`shared.pairs.bridge_components` and the number of pairs it added."""
    out = bridge_components(ps)
    return out, len(out.pairs) - len(ps.pairs)


def select(cfg: RunConfig) -> dict:
    """Keyframes and pairs over the training frames; writes ``pairs.json``."""
    maybe_fail(cfg, "select")
    ds = open_run_dataset(cfg)
    t0 = time.perf_counter()
    train, test = split_views(ds, cfg.test_every)
    test_names = [ds.frames[i].name for i in test]
    note = None
    given = Path(cfg.dataset) / "pairs.json"
    if cfg.strategy == "bow" and given.is_file():
        # A mission dataset carries the pairs its onboard selector emitted: keep them, less the test views.
        ps0 = PairSet.load(given).without(test_names + [s["name"] for s in ds.skipped])
        ps = PairSet(ps0.keyframes, ps0.pairs, ps0.strategy, ps0.params, ps0.ms_per_frame,
                     {"source": "onboard selector (dataset pairs.json)"})
        note = "pairs from the dataset's onboard selector"
    else:
        from edge.select import select_pairs

        ps = select_pairs(ds.subset(train), cfg.strategy, max_size=640, progress=True)
    if len(ps.keyframes) < 2:
        raise InputError(f"dataset {cfg.dataset}: the {cfg.strategy!r} pair selection kept {len(ps.keyframes)} "
                         f"keyframe(s) of {len(train)} training images, a reconstruction needs at least 2 (images "
                         "too small or without texture for FAST corners? try --strategy swin-2)")
    selected, n_selected_pairs = list(ps.keyframes), len(ps.pairs)
    if cfg.views == "all":
        # every frame gets a pose from the alignment: the training frames the selector skipped (for the splats)
        # and the test views (registered like the peer's SfM does), each paired with its neighbouring keyframes
        ps, bridged = _attach_test_views(ds, ps, list(range(len(ds))))
        note = (note or cfg.strategy) + "; all frames attached to their neighbouring keyframes"
    elif ds.has_poses:
        ps, bridged = _bridge(ps)
    else:
        ps, bridged = _attach_test_views(ds, ps, test)
    ps.extra["test_views"] = test_names
    ps.extra["skipped_files"] = list(ds.skipped)
    ps.extra["selector"] = {"keyframes": selected, "pairs": n_selected_pairs}  # before any frame was attached
    ps.save(cfg.out_dir / "pairs.json")
    log(f"select: {len(ds)} images -> {len(selected)} keyframes, {n_selected_pairs} pairs ({note or cfg.strategy}); "
        f"{len(ps.keyframes)} views and {len(ps.pairs)} pairs go to the alignment, {len(test)} held out for "
        "evaluation" + (f"; {len(ds.skipped)} broken image file(s) skipped: "
                        f"{', '.join(s['name'] for s in ds.skipped)}" if ds.skipped else ""))
    return {"n_images": len(ds), "skipped_files": list(ds.skipped), "n_keyframes": len(selected),
            "n_views": len(ps.keyframes), "n_pairs": len(ps.pairs), "seconds": time.perf_counter() - t0,
            "ms_per_frame": ps.ms_per_frame, "bridged": bridged}


def _attach_test_views(ds: Dataset, ps: PairSet, test: list[int]) -> tuple[PairSet, int]:
    """Give the frames ``test`` poses from the alignment (:func:`shared.pairs.attach_frames`), then bridge."""
    if not test:
        return _bridge(ps)
    return _bridge(attach_frames(ps, ds.names, [ds.frames[t].name for t in test]))


# ---------------------------------------------------------------------------------------- pointmaps


def pointmap_path(cfg: RunConfig, ds: Dataset, a: str, b: str) -> Path:
    """Where the pointmaps of pair (a, b) are cached: keyed by both images' files, the backend and the size, so
    a file there was made from these very images (the streaming server computes them while the drone flies)."""
    key = [a, b, cfg.backend, str(cfg.max_size)]
    for n in (a, b):
        st = ds.frames[ds.index_of(n)].path.stat()
        key.append(f"{st.st_size}:{st.st_mtime_ns}")
    safe = hashlib.sha1("|".join(key).encode()).hexdigest()[:16]
    return cfg.cache_dir / "pointmaps" / f"{safe}.npz"


def cached_pointmap(cfg: RunConfig, ds: Dataset, ps: PairSet, i: int, j: int) -> str | None:
    """The file of pair (i, j) when it was made earlier from the same two image files (e.g. while the drone flew),
    with the same backend and size; None when it must be computed."""
    out = pointmap_path(cfg, ds, ps.keyframes[i], ps.keyframes[j])
    if not out.is_file():
        return None
    from server.pointmaps.base import PairPointmap

    pm = PairPointmap.load(out)
    if (pm.i, pm.j) != (i, j):  # the pair graph grew since: the same views sit at other indices now
        pm.i, pm.j = i, j
        pm.save(out)
    return str(out)


def pointmap(cfg: RunConfig, i: int, j: int) -> str:
    """Pointmaps of one pair (keyframe indices into pairs.json), saved to the cache; returns the file."""
    from server.pointmaps.base import get_backend
    from server.views import load_views

    maybe_fail(cfg, "pointmaps")
    ds = open_run_dataset(cfg)
    ps = PairSet.load(cfg.out_dir / "pairs.json")
    out = pointmap_path(cfg, ds, ps.keyframes[i], ps.keyframes[j])
    cached = cached_pointmap(cfg, ds, ps, i, j)
    if cached is not None:
        return cached
    _, backend = resolve_backend(cfg, ds)
    vi, vj = load_views(ds, [ps.keyframes[i], ps.keyframes[j]], cfg.max_size, progress=False)
    pm = get_backend(backend).infer(vi, vj, i, j)
    out.parent.mkdir(parents=True, exist_ok=True)
    pm.save(out)  # keeps the backend's relative pose and pair score, which the aligner needs
    return str(out)


# -------------------------------------------------------------------------------------------- align


def align(cfg: RunConfig, pointmap_files: list[str] | None) -> dict:
    """Global alignment and fusion; writes points.ply, sparse/0, transforms.json, align.json."""
    from server.align.api import align_dataset, align_pointmaps, write_alignment

    maybe_fail(cfg, "align")
    ds = open_run_dataset(cfg)
    ps = PairSet.load(cfg.out_dir / "pairs.json")
    route, backend = resolve_backend(cfg, ds)
    t0 = time.perf_counter()
    if route == "pointmaps":
        from server.pointmaps.base import PairPointmap
        from server.views import load_views

        views = load_views(ds, ps.keyframes, cfg.max_size, progress=False)
        pms = [PairPointmap.load(f) for f in pointmap_files or []]
        result = align_pointmaps(views, pms, poses=cfg.poses, progress=True)
        result.stats.update({"route": route, "backend": backend, "skipped_files": list(ds.skipped)})
    else:
        result = align_dataset(ds, ps, route=route, backend=backend, poses=cfg.poses, max_size=cfg.max_size,
                               progress=True)
    if len(result.names) < 2 or len(result.points) == 0:
        raise InputError(f"dataset {cfg.dataset}: the alignment ({route}, {backend}) registered {len(result.names)} "
                         f"of {len(ps.keyframes)} views and {len(result.points)} points; a splat needs at least 2 "
                         "posed views and a cloud (images too small or too few overlapping pairs? try a larger "
                         "--max-size or --strategy swin-2)")
    write_alignment(result, cfg.out_dir)
    stats = dict(result.stats)
    stats["wall_seconds"] = time.perf_counter() - t0
    log(f"align: {stats.get('n_registered')}/{stats.get('n_views')} views registered, "
        f"{stats.get('n_placed_by_prior', 0)} placed by their prior, {len(result.points)} points "
        f"({stats.get('points_source')}), ATE {_pct(stats.get('ate_estimated'))} over the estimated views, "
        f"{_pct(stats.get('ate_all'))} over all")
    return stats


# ---------------------------------------------------------------------------------------- train/eval


def _train_config(cfg: RunConfig):
    from server.splat.api import TrainConfig

    kw = {"test_every": cfg.test_every, "seed": cfg.seed}
    if cfg.iterations is not None:
        kw["iterations"] = cfg.iterations
    if cfg.max_size is not None:
        kw["max_size"] = cfg.max_size
    return TrainConfig(**kw)


def train(cfg: RunConfig) -> str:
    """Train the splats from the fused cloud; saves the trained model in the cache, returns its path."""
    import pickle

    from server.splat.api import prepare_scene
    from server.splat.api import train as train_splats

    maybe_fail(cfg, "train")
    ds = open_run_dataset(cfg)
    tcfg = _train_config(cfg)
    scene = prepare_scene(ds, cfg.out_dir, tcfg)
    outcome = train_splats(scene, tcfg, progress=True)
    path = cfg.cache_dir / "trained.pkl"
    path.parent.mkdir(parents=True, exist_ok=True)
    write_bytes(path, pickle.dumps(outcome))
    return str(path)


def evaluate(cfg: RunConfig, trained: str) -> dict:
    """Held-out evaluation and export: renders/{test,gt}, splat.ply, train.json."""
    import pickle

    from server.splat.api import evaluate as evaluate_splats
    from server.splat.api import export, prepare_scene

    maybe_fail(cfg, "eval")
    ds = open_run_dataset(cfg)
    tcfg = _train_config(cfg)
    scene = prepare_scene(ds, cfg.out_dir, tcfg)
    with open(trained, "rb") as f:
        outcome = pickle.load(f)
    t0 = time.perf_counter()
    metrics = evaluate_splats(scene, outcome, cfg.out_dir, tcfg)
    export(outcome, cfg.out_dir)
    metrics["eval_seconds"] = time.perf_counter() - t0
    metrics.update(_train_summary(outcome))
    metrics["skipped_files"] = list(ds.skipped)
    write_json(cfg.out_dir / "train.json", metrics, default=_json_default)
    log(f"eval: PSNR {metrics.get('psnr')} dB, SSIM {metrics.get('ssim')} on {len(metrics.get('test_images', []))} "
        "held-out views")
    return json.loads(json.dumps(metrics, default=_json_default))


def _train_summary(outcome) -> dict:  # noqa: ANN001 - server.splat.api.TrainOutcome
    return {"iterations": outcome.iterations, "seconds": outcome.seconds, "gaussians": len(outcome.gaussians),
            "it_per_s": outcome.it_per_s, "history": outcome.history()}


def _pct(x: float | None) -> str:
    return "n/a" if x is None else f"{100 * x:.3f}%"


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    return str(o)
