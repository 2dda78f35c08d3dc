"""The chain as Prefect 3 flows: :data:`server.pipeline.STAGES` as tasks, select -> pointmaps (one task per pair,
concurrent) -> align -> train -> evaluate, then summary and report.

Every task persists its (small) result under the run's cache folder with a key made of the stage, the project's
version (``exploregs.__version__``: new code never reuses old results) and the dataset fingerprint with the full
config (:func:`server.pipeline.dataset_fingerprint`), so a run that failed resumes without recomputing finished
tasks; pointmap tasks retry on transient failure. Import this module only after :func:`flows.env.configure_prefect`.
"""

from __future__ import annotations

import functools
import time
from pathlib import Path

from prefect import flow, task
from prefect.settings import PREFECT_LOCAL_STORAGE_PATH, temporary_settings
from prefect.task_runners import ThreadPoolTaskRunner

from exploregs import __version__
from flows.env import quiet_input_errors
from flows.summary import finish_run, selector, start_run
from server import pipeline
from server.config import RunConfig

quiet_input_errors()


def cache_key(stage: str, cfg: RunConfig, *extra: object) -> str:
    """The cache key of one task: stage, project version, dataset fingerprint with the full config, pair."""
    tail = "".join(f"-{x}" for x in extra)
    return f"exploregs-{stage}-{__version__}-{pipeline.dataset_fingerprint(cfg)}{tail}"


def _key(stage: str):  # noqa: ANN202
    def fn(ctx, params: dict) -> str:  # noqa: ANN001
        return cache_key(stage, params["cfg"], *(params[k] for k in ("i", "j") if k in params))
    return fn


def _timed(fn):  # noqa: ANN001, ANN202
    """Wrap a stage so its task result carries the stage's own wall time."""
    @functools.wraps(fn)
    def wrapper(*a, **kw):  # noqa: ANN002, ANN003, ANN202
        t0 = time.perf_counter()
        out = fn(*a, **kw)
        return {"result": out, "seconds": time.perf_counter() - t0}
    return wrapper


def _stage_task(stage: pipeline.Stage):  # noqa: ANN202
    def run(cfg: RunConfig, run_dir: str) -> dict:
        hooks = {"selector": selector} if stage.name == "select" else {}
        return stage.run(cfg, Path(run_dir), **hooks)
    run.__name__ = run.__qualname__ = stage.name
    return task(_timed(run), name=stage.name, cache_key_fn=_key(stage.name), persist_result=True)


TASKS = {s.name: _stage_task(s) for s in pipeline.STAGES if s.name != "pointmaps"}


@task(name="pointmap", cache_key_fn=_key("pointmap"), persist_result=True, retries=2, retry_delay_seconds=1)
def pointmap_task(cfg: RunConfig, run_dir: str, i: int, j: int) -> str:
    """:func:`server.pipeline.pointmap` of one pair (the pointmaps stage, one task per pair)."""
    return pipeline.pointmap(cfg, Path(run_dir), i, j)


@flow(name="exploregs-reconstruct", log_prints=False)
def reconstruct(cfg: RunConfig, run_dir: str, workers: int = 2) -> dict:
    """Photos (or a mission) to a splat, with a report; returns summary.json's content."""
    t0 = time.perf_counter()
    results, seconds = {}, {}
    for stage in pipeline.STAGES:
        if stage.name == "pointmaps":
            t = time.perf_counter()
            todo = pipeline.pointmap_pairs(cfg, Path(run_dir))
            slots = pipeline.cached_pointmaps(cfg, Path(run_dir), todo)
            futures = {k: pointmap_task.submit(cfg, run_dir, i=i, j=j) for k, (i, j) in enumerate(todo)
                       if slots[k] is None}
            if len(futures) < len(slots):
                pipeline.log(f"pointmaps: {len(slots) - len(futures)} of {len(slots)} pairs made earlier from the "
                             "same images (in flight, or a run before), reused without a task")
            for n, (k, fut) in enumerate(futures.items(), 1):
                slots[k] = fut.result()
                if n % max(1, len(futures) // 10) == 0 or n == len(futures):
                    pipeline.log(f"pointmaps: {n}/{len(futures)} pairs")
            results["pointmaps"], seconds["pointmaps"] = {"n_pairs": len(todo)}, time.perf_counter() - t
            continue
        out = TASKS[stage.name](cfg, run_dir)
        results[stage.name], seconds[stage.name] = out["result"], out["seconds"]
    return finish_run(cfg, Path(run_dir), results, seconds, t0)


def run_flow(cfg: RunConfig, run_dir: str | Path, workers: int = 2, result_storage: str | None = None) -> dict:
    """Run :func:`reconstruct` into ``run_dir`` with results persisted under ``run_dir/.cache``, or in
    ``result_storage`` (a path or an fsspec URL, e.g. one that several workers share)."""
    start_run(cfg, Path(run_dir))
    opts: dict = {"task_runner": ThreadPoolTaskRunner(max_workers=workers)}
    storage = pipeline.cache_dir(Path(run_dir)) / "results"
    if result_storage and "://" in result_storage:
        from prefect.filesystems import RemoteFileSystem

        opts["result_storage"] = RemoteFileSystem(basepath=result_storage)
    elif result_storage:
        storage = Path(result_storage)
    storage.mkdir(parents=True, exist_ok=True)
    with temporary_settings(updates={PREFECT_LOCAL_STORAGE_PATH: str(storage)}):
        return reconstruct.with_options(**opts)(cfg, str(run_dir), workers)
