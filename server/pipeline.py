"""The reconstruction as one list of stages over files in a run folder, and the policy between them.

:data:`STAGES` is the chain every engine runs: the Prefect flow (:mod:`flows.pipeline`, one task per stage and
one per pair), the local engine (:func:`run_stages`, one process) and the streaming server (per mission, as
its inputs arrive). Each stage is a plain function

    stage(config: RunConfig, run_dir: Path, **hooks) -> dict   (small, JSON-able: what the stage did)

that reads what the stages before it wrote under ``run_dir`` and writes its own files there (intermediate
files under ``run_dir/.cache``), so a stage can run in another process than the one before it:

    select     pairs.json                       (``selector=`` hook: the Match Selector, see below)
    pointmaps  .cache/pointmaps/<pair>.npz      (route pointmaps only; per pair: :func:`pointmap`)
    align      points.ply, sparse/0/, transforms.json, align.json
    train      .cache/trained.pkl               (from .cache/in_flight.pkl where the streaming server made one)
    evaluate   renders/{test,gt}/, splat.ply, splat.splat, train.json

then :func:`write_summary` writes ``summary.json`` (engines add the report). :func:`listen` routes the stages'
messages (``"<stage>: started"`` and every :func:`log` line) to a callback in this context. The streaming server runs
``pointmap(config, run_dir, i, j)`` for each pair of :func:`pointmap_pairs` as pairs arrive, then the rest.

Policy lives here, once: which views are held out (:func:`shared.pairs.held_out` on ``train.test_every``),
how frames are attached to keyframes (``align.views``), how a mission's onboard pairs are kept (less the held-out
views), and which route and backend "auto" means (:func:`server.align.api.resolve_route`).

The server never imports ``edge``: strategy ``bow`` on a dataset without the onboard selector's pairs.json needs
the Match Selector, passed in as ``select(..., selector=edge.select.select_pairs)`` by the caller (the CLI and
flows do); the fixed strategies (complete, swin-K) need none.
"""

from __future__ import annotations

import contextvars
import hashlib
import json
import os
import pickle
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from server.config import RunConfig
from shared.datasets import Dataset, open_dataset
from shared.errors import InputError
from shared.files import write_bytes, write_json
from shared.pairs import PairSet, held_out, held_out_note, pose_graph, strategy_pairs
from shared.selection import SelectorConfig

Selector = Callable[..., PairSet]
"""``selector(dataset, strategy, max_size, config: SelectorConfig, progress=True) -> PairSet`` (the signature of
:func:`edge.select.select_pairs`)."""


_LISTENER: contextvars.ContextVar[Callable[[str], None] | None] = contextvars.ContextVar("exploregs_stage_listener",
                                                                                       default=None)


def listen(callback: Callable[[str], None] | None) -> contextvars.Token:
    """Route this context's stage messages (:func:`log` lines and ``"<stage>: started"``) to ``callback`` too
    (the streaming server publishes them as progress); Prefect task threads inherit the context. Undo with
    :func:`unlisten`."""
    return _LISTENER.set(callback)


def unlisten(token: contextvars.Token) -> None:
    """Stop what :func:`listen` started."""
    _LISTENER.reset(token)


def _notify(msg: str) -> None:
    cb = _LISTENER.get()
    if cb is not None:
        cb(msg)


def log(msg: str) -> None:
    """One progress line on stderr (readable in a terminal and in a log file), also to a :func:`listen` callback."""
    print(f"[exploregs] {msg}", file=sys.stderr, flush=True)
    _notify(msg)


def started(stage: str) -> None:
    """Tell a :func:`listen` callback that ``stage`` began."""
    _notify(f"{stage}: started")


def cache_dir(run_dir: Path) -> Path:
    """Where a run keeps its intermediate files (pointmaps, the trained model, Prefect's results)."""
    return Path(run_dir) / ".cache"


_OPENED: dict[tuple, tuple[tuple, Dataset]] = {}


def _files_stamp(p: Path) -> tuple:
    """Every file and folder under the dataset's folder (``p``, or the folder of a transforms.json) with its size
    and modification time: what any change to the dataset changes."""
    root = p if p.is_dir() else p.parent
    out = []
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames.sort()
        for n in sorted(filenames) + [""]:
            st = os.stat(os.path.join(dirpath, n))
            out.append((dirpath, n, st.st_size, st.st_mtime_ns))
    return tuple(out)


def open_run_dataset(config: RunConfig) -> Dataset:
    """Open the dataset, failing at once with a message naming it when it is missing, empty or (``strict``)
    holds broken image files.

    Remembered per process while no file under the dataset's folder changes (its stamp: every file's size and
    modification time), since each stage and each pair's pointmap task opens it: reading and checking an 808-frame
    mission's transforms.json took longer than a pair's ICP. Each call gets its own copy of the frame list."""
    p = Path(config.dataset)
    if not config.dataset or not p.exists():
        raise InputError(f"dataset not found: {config.dataset or '(none given)'}")
    if p.is_dir() and not any(p.iterdir()):
        raise InputError(f"dataset folder is empty: {p}")
    key, stamp = (str(p.resolve()), config.intrinsics, config.strict), _files_stamp(p)
    hit = _OPENED.get(key)
    if hit is not None and hit[0] == stamp:
        return hit[1].subset(list(range(len(hit[1]))))
    ds = open_dataset(p, config.intrinsics, config.strict)
    if len(ds) < 2:
        raise InputError(f"dataset {p} has {len(ds)} image(s); a reconstruction needs at least 2")
    _OPENED.clear()  # one dataset at a time
    _OPENED[key] = (stamp, ds)
    return ds.subset(list(range(len(ds))))


def resolve(config: RunConfig, ds: Dataset) -> tuple[str, str]:
    """``(route, backend)`` the run uses (``auto`` resolved for this dataset)."""
    from server.align.api import resolve_route

    return resolve_route(config.align.route, config.align.backend, ds.has_depth)


def resolve_poses(config: RunConfig, ds: Dataset) -> tuple[str, str]:
    """``(poses, why)`` the run uses (``align.poses`` auto resolved for this dataset, see
    :func:`server.align.api.resolve_poses`)."""
    from server.align.api import resolve_poses as resolve_dataset_poses

    return resolve_dataset_poses(config.align.poses, ds)


def dataset_fingerprint(config: RunConfig) -> str:
    """Hash of the dataset's file list, sizes and mtimes and of the settings that change results (all but
    ``engine``)."""
    from shared.config import to_dict

    ds = open_run_dataset(config)
    h = hashlib.sha1()
    for f in ds.frames:
        st = f.path.stat()
        h.update(f"{f.name}:{st.st_size}:{int(st.st_mtime)};".encode())
    opts = to_dict(config)
    opts.pop("engine")
    h.update(json.dumps(opts, sort_keys=True).encode())
    return h.hexdigest()[:16]


# ------------------------------------------------------------------------------------------- select


def select(config: RunConfig, run_dir: Path, selector: Selector | None = None) -> dict:
    """Keyframes and pairs over the training frames, plus the frames ``views`` attaches; writes pairs.json."""
    started("select")
    ds = open_run_dataset(config)
    sc = config.select
    t0 = time.perf_counter()
    test = held_out(len(ds), config.train.test_every, config.train.test_views)
    test_names = [ds.frames[i].name for i in test]
    train = [i for i in range(len(ds)) if i not in set(test)]
    note = None
    given = Path(config.dataset) / "pairs.json"
    fixed = strategy_pairs([ds.frames[i].name for i in train], sc.strategy)
    pairs_source = sc.strategy  # what made the pairs (said in summary.json: no silent stand-in for the asked one)
    if fixed is not None:
        ps = fixed
    elif given.is_file():
        # A mission dataset carries the pairs its onboard selector emitted: keep them, less the test views.
        ps = PairSet.load(given).without(test_names + [s["name"] for s in ds.skipped])
        source = "onboard selector" if ps.strategy == "bow" else f"onboard {ps.strategy}"
        ps = PairSet(ps.keyframes, ps.pairs, ps.strategy, ps.params, ps.ms_per_frame,
                     {"source": f"{source} (dataset pairs.json)"})
        note = f"pairs from the dataset's pairs.json ({source}), not computed here"
        pairs_source = f"{source} (dataset pairs.json)"
    elif selector is None:
        raise InputError(f"dataset {config.dataset}: strategy {sc.strategy!r} needs the Match Selector (the edge's) "
                         "and the dataset has no pairs.json from an onboard selector")
    else:
        ps = selector(ds.subset(train), sc.strategy, sc.max_size, sc.selector or SelectorConfig(), progress=True)
    if len(ps.keyframes) < 2:
        raise InputError(f"dataset {config.dataset}: the {sc.strategy!r} pair selection kept {len(ps.keyframes)} "
                         f"keyframe(s) of {len(train)} training images, a reconstruction needs at least 2 (images "
                         "too small or without texture for FAST corners? try --select.strategy swin-2)")
    selected, n_selected_pairs = list(ps.keyframes), len(ps.pairs)
    order = [f.name for f in ds.frames]
    per_frame = config.align.attach_pairs
    if per_frame not in (1, 2):
        raise InputError(f"--align.attach-pairs {per_frame}: expected 1 or 2")
    if config.align.views == "all":
        # every frame gets a pose from the alignment: the training frames the selector skipped (for the splats)
        # and the test views (registered like the peer's SfM does), each paired with its neighbouring keyframes
        ps, bridged = pose_graph(ps, order, order, per_frame)
        note = (note or sc.strategy) + f"; all frames attached to their {per_frame} neighbouring view(s)"
    elif ds.has_poses or not test_names:
        ps, bridged = pose_graph(ps, order)
    else:  # no ground truth to place the test views: the alignment poses them (their pixels never train)
        ps, bridged = pose_graph(ps, order, test_names, per_frame)
    ps.extra["test_views"] = test_names
    ps.extra["skipped_files"] = list(ds.skipped)
    ps.extra["selector"] = {"keyframes": selected}  # before any frame was attached
    ps.save(Path(run_dir) / "pairs.json")
    log(f"select: {len(ds)} images -> {len(selected)} keyframes, {n_selected_pairs} pairs ({note or sc.strategy}); "
        f"{len(ps.keyframes)} views and {len(ps.pairs)} pairs go to the alignment, {len(test)} held out for "
        "evaluation" + (f"; {len(ds.skipped)} broken image file(s) skipped: "
                        f"{', '.join(s['name'] for s in ds.skipped)}" if ds.skipped else ""))
    no_test = held_out_note(len(ds), config.train.test_every)
    if no_test:
        log(f"select: {no_test}; the run has no PSNR")
    return {"n_images": len(ds), "skipped_files": list(ds.skipped), "n_keyframes": len(selected),
            **({"held_out_note": no_test} if no_test else {}),
            "n_views": len(ps.keyframes), "n_pairs": len(ps.pairs), "seconds": time.perf_counter() - t0,
            "ms_per_frame": ps.ms_per_frame, "bridged": bridged, "pairs_source": pairs_source}


# ---------------------------------------------------------------------------------------- pointmaps


def pointmap_path(config: RunConfig, run_dir: Path, ds: Dataset, a: str, b: str) -> Path:
    """Where the pointmaps of pair (a, b) are cached: keyed by both images' files (and depth files, which a depth
    pair's maps are rebuilt from on load), the backend and the size, so a file there was made from these very
    images (the streaming server computes them while the drone flies)."""
    key = [a, b, config.align.backend, str(config.align.max_size)]
    if odometry_seed(config, ds, a, b) is not None:  # a pair that failed before may pose from the seed now
        key.append("seeded")
    for n in (a, b):
        fr = ds.frames[ds.index_of(n)]
        for f in (fr.path, fr.depth_path):
            if f is not None:
                st = f.stat()
                key.append(f"{st.st_size}:{st.st_mtime_ns}")
    safe = hashlib.sha1("|".join(key).encode()).hexdigest()[:16]
    return cache_dir(run_dir) / "pointmaps" / f"{safe}.npz"


def odometry_seed(config: RunConfig, ds: Dataset, a: str, b: str) -> np.ndarray | None:
    """Pose of frame ``b``'s camera in frame ``a``'s from the dataset's odometry, for a pointmap backend that
    starts from it where image matching fails (``uses_seed``); None unless the run uses odometry priors."""
    from server.pointmaps.base import get_backend_class

    _, backend = resolve(config, ds)
    if not get_backend_class(backend).uses_seed or resolve_poses(config, ds)[0] != "prior":
        return None
    pa, pb = (ds.frames[ds.index_of(n)].c2w for n in (a, b))
    if pa is None or pb is None:
        return None
    return np.linalg.inv(pa) @ pb


def pointmap_pairs(config: RunConfig, run_dir: Path) -> list[tuple[int, int]]:
    """The pairs (indices into pairs.json's keyframes) the pointmaps stage infers: all of them on the pointmaps
    route, none on the sfm route (it matches features itself)."""
    route, _ = resolve(config, open_run_dataset(config))
    if route != "pointmaps":
        return []
    return list(PairSet.load(Path(run_dir) / "pairs.json").pairs)


def _cached(config: RunConfig, run_dir: Path, ds: Dataset, ps: PairSet, i: int, j: int) -> str | None:
    out = pointmap_path(config, run_dir, ds, ps.keyframes[i], ps.keyframes[j])
    if not out.is_file():
        return None
    from server.pointmaps.base import PairPointmap

    if PairPointmap.indices(out) != (i, j):  # the pair graph grew since: the same views sit at other indices now
        PairPointmap.reindex(out, i, j)
    return str(out)


def cached_pointmaps(config: RunConfig, run_dir: Path, pairs: list[tuple[int, int]]) -> list[str | None]:
    """For each pair (indices into pairs.json), its file when it was made earlier from the same two image files
    (e.g. while the drone flew) with the same backend and size; None where it must be computed."""
    ds = open_run_dataset(config)
    ps = PairSet.load(Path(run_dir) / "pairs.json")
    return [_cached(config, run_dir, ds, ps, i, j) for i, j in pairs]


_BACKENDS: dict[tuple, object] = {}
_BACKENDS_LOCK = threading.Lock()


def _backend(run_dir: Path, backend: str, max_size: int | None):  # noqa: ANN202 - a PointmapBackend
    """The pointmap backend of this run, one per process, so what it computes per view (features, depth clouds)
    serves every pair of that view; the previous run's is dropped."""
    from server.pointmaps.base import get_backend

    key = (str(Path(run_dir).resolve()), backend, max_size)
    with _BACKENDS_LOCK:
        if key not in _BACKENDS:
            _BACKENDS.clear()
            _BACKENDS[key] = get_backend(backend)
        return _BACKENDS[key]


_VIEWS = None  # a ViewCache of the pointmap tasks' loaded views, made on first use


def _pair_view(config: RunConfig, ds: Dataset, name: str):  # noqa: ANN202 - server.views.View
    """Frame ``name`` loaded as a pointmap view, remembered across pairs (each view of a mission is in ~3.4 of
    them) while its image and depth files are unchanged."""
    global _VIEWS
    from server.pointmaps.base import ViewCache
    from server.views import load_views

    fr = ds.frames[ds.index_of(name)]
    key = [str(ds.root), name, config.align.max_size]
    for f in (fr.path, fr.depth_path):
        st = None if f is None else f.stat()
        key.append(None if st is None else (str(f), st.st_size, st.st_mtime_ns))
    with _BACKENDS_LOCK:
        if _VIEWS is None:
            _VIEWS = ViewCache()
    return _VIEWS.get(tuple(key), lambda: load_views(ds, [name], config.align.max_size, progress=False)[0])


def pointmap(config: RunConfig, run_dir: Path, i: int, j: int) -> str:
    """Pointmaps of one pair (keyframe indices into pairs.json), saved to the cache; returns the file."""

    started("pointmaps")
    return _pointmap(config, run_dir, open_run_dataset(config), PairSet.load(Path(run_dir) / "pairs.json"), i, j)


def _pointmap(config: RunConfig, run_dir: Path, ds: Dataset, ps: PairSet, i: int, j: int) -> str:
    cached = _cached(config, run_dir, ds, ps, i, j)
    if cached is not None:
        return cached
    out = pointmap_path(config, run_dir, ds, ps.keyframes[i], ps.keyframes[j])
    _, backend = resolve(config, ds)
    vi, vj = (_pair_view(config, ds, ps.keyframes[k]) for k in (i, j))
    pm = _backend(run_dir, backend, config.align.max_size).infer(
        vi, vj, i, j, seed=odometry_seed(config, ds, ps.keyframes[i], ps.keyframes[j]))
    out.parent.mkdir(parents=True, exist_ok=True)
    pm.save(out)  # keeps the backend's relative pose and pair score, which the aligner needs
    return str(out)


def pointmaps(config: RunConfig, run_dir: Path) -> dict:
    """Every pair's pointmaps, in this process (the Prefect flow maps :func:`pointmap` over the pairs)."""
    t0 = time.perf_counter()
    todo = pointmap_pairs(config, run_dir)
    started("pointmaps")
    # the dataset and the pair set opened once, not per pair: checking that an 808-frame mission's files are
    # unchanged (open_run_dataset) and reading its pairs.json took ~30 ms a pair, a third of the ICP's time
    ds, ps = open_run_dataset(config), PairSet.load(Path(run_dir) / "pairs.json")
    # in flight order of the later view, so a view's pairs come close together and its features are reused
    for k, (i, j) in enumerate(sorted(todo, key=lambda p: (max(p), min(p))), 1):
        _pointmap(config, run_dir, ds, ps, i, j)
        if k % max(1, len(todo) // 10) == 0 or k == len(todo):
            log(f"pointmaps: {k}/{len(todo)} pairs, {(time.perf_counter() - t0) / k:.3f} s per pair")
    sec = time.perf_counter() - t0
    return {"n_pairs": len(todo), "seconds": sec, "seconds_per_pair": sec / max(len(todo), 1)}


# -------------------------------------------------------------------------------------------- align


def align(config: RunConfig, run_dir: Path) -> dict:
    """Global alignment and fusion; writes points.ply, sparse/0, transforms.json, align.json."""
    from server.align import api

    started("align")
    ds = open_run_dataset(config)
    ps = PairSet.load(Path(run_dir) / "pairs.json")
    route, backend = resolve(config, ds)
    t0 = time.perf_counter()
    if route == "pointmaps":
        from server.pointmaps.base import PairPointmap, backend_settings
        from server.views import load_views

        files = [pointmap_path(config, run_dir, ds, ps.keyframes[i], ps.keyframes[j]) for i, j in ps.pairs]
        missing = [f for f in files if not f.is_file()]
        if missing:
            raise InputError(f"{run_dir}: {len(missing)} of {len(files)} pairs have no pointmaps (run the pointmaps "
                             f"stage first), e.g. {missing[0]}")
        views = load_views(ds, ps.keyframes, config.align.max_size, progress=False)
        poses, poses_why = resolve_poses(config, ds)
        result = api.align_pointmaps(views, [PairPointmap.load(f, views) for f in files], poses=poses,
                                     config=config.align, progress=True)
        result.stats.update({"route": route, "backend": backend, "backend_settings": backend_settings(backend),
                             "skipped_files": list(ds.skipped),
                             "poses_source": poses_why})
    else:
        result = api.align_dataset(ds, ps, config.align, progress=True)
    if len(result.names) < 2 or len(result.points) == 0:
        raise InputError(f"dataset {config.dataset}: the alignment ({route}, {backend}) registered "
                         f"{len(result.names)} of {len(ps.keyframes)} views and {len(result.points)} points; a splat "
                         "needs at least 2 posed views and a cloud (images too small or too few overlapping pairs? "
                         "try a larger --align.max-size or --select.strategy swin-2)")
    api.write_alignment(result, run_dir)
    stats = dict(result.stats)
    stats["wall_seconds"] = time.perf_counter() - t0
    log(f"align (poses {stats.get('poses')}: {stats.get('poses_source')}): "
        f"{stats.get('n_registered')}/{stats.get('n_views')} views registered, "
        f"{stats.get('n_placed_by_prior', 0)} placed by their prior"
        + (f" ({stats['n_pairs_seeded']} pairs posed by ICP from the odometry)" if stats.get("n_pairs_seeded") else "")
        + f", {len(result.points)} points "
        f"({stats.get('points_source')}), ATE {_pct(stats.get('ate_estimated'))} over the estimated views, "
        f"{_pct(stats.get('ate_all'))} over all")
    return json.loads(json.dumps(stats, default=json_default))


# ---------------------------------------------------------------------------------------- train/eval


def trained_path(run_dir: Path) -> Path:
    """The trained model between the train and evaluate stages."""
    return cache_dir(run_dir) / "trained.pkl"


def in_flight_path(run_dir: Path) -> Path:
    """The model the streaming server trains on the views so far while the drone flies (a
    :class:`server.splat.api.WarmStart`), which the train stage starts from (``train.warm_start``)."""
    return cache_dir(run_dir) / "in_flight.pkl"


WARM_START_MAX_DRIFT = 0.05
"""Largest median camera move (a fraction of the scene's extent) between the in-flight model's alignment and the
final one at which the train stage still starts from that model (beyond it the frames differ)."""


def _read_in_flight(run_dir: Path):  # noqa: ANN202 - server.splat.api.WarmStart | None
    path = in_flight_path(run_dir)
    if not path.is_file():
        return None
    with open(path, "rb") as f:
        return pickle.load(f)


def _warm_start(config: RunConfig, run_dir: Path, scene):  # noqa: ANN001, ANN202 - api.WarmStart | None
    from server.splat.api import warm_start_drift

    warm = _read_in_flight(run_dir) if config.train.warm_start else None
    if warm is None:
        return None
    drift = warm_start_drift(warm, scene)
    if drift is None or drift > WARM_START_MAX_DRIFT:
        log(f"train: the in-flight model is not used: the final alignment moved its cameras by "
            f"{'an unknown amount' if drift is None else f'{100 * drift:.1f}% of the scene'} (more than "
            f"{100 * WARM_START_MAX_DRIFT:.0f}%); training from the cloud")
        return None
    return warm


def train(config: RunConfig, run_dir: Path) -> dict:
    """Train the splats from the fused cloud (or from the in-flight model, see :func:`in_flight_path`); saves the
    trained model to :func:`trained_path`."""
    from server.splat import api

    started("train")
    ds = open_run_dataset(config)
    t0 = time.perf_counter()
    scene = api.prepare_scene(ds, run_dir, config.train)
    warm = _warm_start(config, run_dir, scene)
    outcome = api.train(scene, config.train, progress=True, warm=warm)
    if outcome.warm_start:
        w = outcome.warm_start
        log(f"train: warm start from the in-flight model ({w['from_iterations']} steps on {w['from_views']} views, "
            f"{w['kept']} Gaussians, {w['added']} added from the final cloud), {outcome.iterations} steps on "
            f"{len(scene.train_views)} views from step {w['schedule_step']} of {config.train.iterations}")
    path = trained_path(run_dir)
    write_bytes(path, pickle.dumps(outcome))
    return {"trained": str(path), "iterations": outcome.iterations, "gaussians": len(outcome.gaussians),
            "seconds": time.perf_counter() - t0, "warm_start": outcome.warm_start}


def anchored(config: RunConfig, ds: Dataset) -> bool:
    """Whether the alignment's frame is fixed by the views' own poses (priors or given), so that provisional
    alignments and the final one share it and a model trained in flight carries over."""
    poses = config.align.poses
    return poses in ("prior", "given") or (poses == "auto" and ds.has_poses)


def train_in_flight(config: RunConfig, run_dir: Path, iterations: int, scene=None) -> tuple[dict, object]:  # noqa: ANN001
    """``iterations`` training steps on the views aligned so far, continuing the in-flight model (the streaming
    server runs this between keyframes, after a provisional alignment); saves it to :func:`in_flight_path`.
    ``scene``: the :class:`server.splat.api.SplatScene` of the current alignment when the caller kept it (pass
    ``None`` after a new alignment). Returns what it did and the scene."""
    from server.splat import api

    t0 = time.perf_counter()
    new_scene = scene is None
    if new_scene:
        scene = api.prepare_scene(open_run_dataset(config), run_dir, config.train)
    warm = _read_in_flight(run_dir)
    if warm is not None and (new_scene and api.warm_start_drift(warm, scene) or 0.0) > WARM_START_MAX_DRIFT:
        warm = None  # the provisional alignment moved: start again from its cloud
    # on the views so far; the schedule holds where the after-landing run takes over. No camera refinement here:
    # its corrections would not carry over to the next call, and the warm model stays in the alignment's frame
    cfg = replace(config.train, refine_cameras="off")
    g = api.train(scene, cfg, progress=False, warm=warm, iterations=iterations, extend=new_scene).gaussians
    done = (warm.iterations if warm else 0) + iterations
    model = api.WarmStart(g, done, len(scene.train_views), api.view_centres(scene))
    write_bytes(in_flight_path(run_dir), pickle.dumps(model))
    return {"iterations": done, "views": len(scene.train_views), "gaussians": len(g),
            "seconds": time.perf_counter() - t0}, scene


def evaluate(config: RunConfig, run_dir: Path) -> dict:
    """Held-out evaluation and export: renders/{test,gt}, splat.ply, splat.splat, train.json (returned)."""
    from server.splat import api

    started("evaluate")
    ds = open_run_dataset(config)
    scene = api.prepare_scene(ds, run_dir, config.train)
    path = trained_path(run_dir)
    if not path.is_file():
        raise InputError(f"{run_dir}: no trained model at {path} (run the train stage first)")
    with open(path, "rb") as f:
        outcome = pickle.load(f)
    t0 = time.perf_counter()
    metrics = api.evaluate(scene, outcome, run_dir, config.train)
    api.export(outcome, run_dir)
    metrics["eval_seconds"] = time.perf_counter() - t0
    metrics.update({"iterations": outcome.iterations, "seconds": outcome.seconds, "gaussians": len(outcome.gaussians),
                    "it_per_s": outcome.it_per_s, "rasterizer": outcome.backend, "history": outcome.history(),
                    "warm_start": getattr(outcome, "warm_start", None), "fill": getattr(outcome, "fill", None),
                    "coarse_steps": outcome.curves.get("coarse_steps", 0), "pruning": outcome.curves.get("pruning"),
                    "camera_refinement": api.camera_refinement_note(config.train, outcome),
                    "skipped_files": list(ds.skipped)})
    write_json(Path(run_dir) / "train.json", metrics, default=json_default)
    log(f"eval: PSNR {metrics.get('psnr')} dB, SSIM {metrics.get('ssim')} on {len(metrics.get('test_images', []))} "
        "held-out views")
    return json.loads(json.dumps(metrics, default=json_default))


# -------------------------------------------------------------------------------------------- the list


@dataclass(frozen=True)
class Stage:
    """One stage of the chain: ``run(config, run_dir, **hooks) -> dict``."""

    name: str
    run: Callable[..., dict]
    writes: str


STAGES: tuple[Stage, ...] = (
    Stage("select", select, "pairs.json"),
    Stage("pointmaps", pointmaps, ".cache/pointmaps/*.npz"),
    Stage("align", align, "points.ply, sparse/0/, transforms.json, align.json"),
    Stage("train", train, ".cache/trained.pkl"),
    Stage("evaluate", evaluate, "renders/, splat.ply, splat.splat, train.json"),
)
"""The chain, in order (see the module docs)."""

CONTRACT_NAMES = {"evaluate": "eval"}
"""A stage's name in the output contract where it differs from :data:`STAGES`' (``summary.json`` ``seconds``, the
server's ``result/progress``)."""


def write_summary(config: RunConfig, run_dir: Path, results: dict[str, dict], seconds: dict[str, float]) -> dict:
    """``summary.json`` from the stages' results (keyed by stage name) and their wall times (``seconds``: by stage,
    ``evaluate`` written as ``eval``, plus ``total``); returns it."""
    ds = open_run_dataset(config)
    route, backend = resolve(config, ds)
    sel, al, ev = results["select"], results["align"], results["evaluate"]
    summary = {
        "dataset": str(config.dataset),
        "n_images": sel["n_images"],
        "skipped_files": sel.get("skipped_files", []),  # broken image files left out of the run (name, reason)
        "n_keyframes": sel["n_keyframes"],  # the selector's
        "n_views": sel.get("n_views", sel["n_keyframes"]),  # views in the pair graph (all frames with views all)
        "n_pairs": sel["n_pairs"],
        "pairs_source": sel.get("pairs_source"),  # the strategy asked, or the dataset's pairs.json that stood in
        "bridged_pairs": sel.get("bridged", 0),  # pairs added to join the graph's components along the flight
        "route": route,
        "backend": backend,
        "poses": al.get("poses", config.align.poses),  # what the alignment used (auto resolved)
        "poses_source": al.get("poses_source"),  # why: asked for, or what auto found in the dataset
        "psnr": ev.get("psnr"),
        "ssim": ev.get("ssim"),
        "ate": al.get("ate"),  # over every posed view (= ate_all)
        "ate_estimated": al.get("ate_estimated"),  # over the views the geometry estimated
        "ate_all": al.get("ate_all"),
        "n_registered": al.get("n_registered"),  # posed by the geometry
        "n_placed_by_prior": al.get("n_placed_by_prior", 0),  # kept their prior pose
        "n_unposed": len(al.get("views_unposed", [])),  # in the pair graph but given no pose (left out)
        "points_source": al.get("points_source"),
        "gaussians": ev.get("gaussians"),
        "warm_start": (results.get("train") or {}).get("warm_start"),  # trained on in flight first (streaming)
        "test_images": len(ev.get("test_images", [])),
        "seconds": {CONTRACT_NAMES.get(k, k): round(float(v), 3) for k, v in seconds.items()},
    }
    if sel.get("held_out_note"):
        summary["held_out_note"] = sel["held_out_note"]  # why psnr and ssim are null
    if isinstance(ev.get("per_view"), dict):
        summary["per_view"] = ev["per_view"]
    write_json(Path(run_dir) / "summary.json", summary, default=json_default)
    return summary


def run_stages(config: RunConfig, run_dir: Path, selector: Selector | None = None) -> tuple[dict, dict]:
    """Every stage in order in this process; returns ``(results by stage, seconds by stage)``."""
    results, seconds = {}, {}
    for stage in STAGES:
        t = time.perf_counter()
        results[stage.name] = stage.run(config, run_dir, selector=selector) if stage.name == "select" else \
            stage.run(config, run_dir)
        seconds[stage.name] = time.perf_counter() - t
    return results, seconds


def _pct(x: float | None) -> str:
    return "n/a" if x is None else f"{100 * x:.3f}%"


def json_default(o: object) -> object:
    """``json.dumps(default=...)`` for numpy values and paths."""
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)
