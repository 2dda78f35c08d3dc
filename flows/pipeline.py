"""The chain as Prefect 3 flows: select -> pointmaps (one task per pair, concurrent) -> align -> train ->
evaluate/export -> report.

Every task persists its (small) result under the run's cache folder with a key made of the stage, the dataset
fingerprint and the options, so a run that failed resumes without recomputing finished tasks; pointmap tasks
retry on transient failure. Import this module only after :func:`flows.env.configure_prefect`.
"""

from __future__ import annotations

import functools
import time
from pathlib import Path

from prefect import flow, task
from prefect.settings import PREFECT_LOCAL_STORAGE_PATH, temporary_settings
from prefect.task_runners import ThreadPoolTaskRunner

from flows import stages
from flows.config import RunConfig
from flows.env import quiet_input_errors
from flows.summary import finish_run

quiet_input_errors()


def _key(stage: str):
    def fn(ctx, params: dict) -> str:
        cfg: RunConfig = params["cfg"]
        extra = "-".join(str(params[k]) for k in ("i", "j") if k in params)
        return f"exploregs-{stage}-{stages.dataset_fingerprint(cfg)}{'-' + extra if extra else ''}"
    return fn


def _timed(fn):
    """Wrap a stage so its task result carries the stage's own wall time (signature kept for Prefect)."""
    @functools.wraps(fn)
    def wrapper(*a, **kw):
        t0 = time.perf_counter()
        out = fn(*a, **kw)
        return {"result": out, "seconds": time.perf_counter() - t0}
    return wrapper


select_task = task(_timed(stages.select), name="select", cache_key_fn=_key("select"), persist_result=True)
pointmap_task = task(stages.pointmap, name="pointmap", cache_key_fn=_key("pointmap"), persist_result=True,
                     retries=2, retry_delay_seconds=1)
align_task = task(_timed(stages.align), name="align", cache_key_fn=_key("align"), persist_result=True)
train_task = task(_timed(stages.train), name="train", cache_key_fn=_key("train"), persist_result=True)
eval_task = task(_timed(stages.evaluate), name="evaluate", cache_key_fn=_key("eval"), persist_result=True)


@flow(name="exploregs-reconstruct", log_prints=False)
def reconstruct(cfg: RunConfig, workers: int = 2) -> dict:
    """Photos (or a mission) to a splat, with a report; returns summary.json's content."""
    t0 = time.perf_counter()
    ds = stages.open_run_dataset(cfg)
    route, backend = stages.resolve_backend(cfg, ds)
    sel = select_task(cfg)
    pm_files: list[str] = []
    t_pm = time.perf_counter()
    if route == "pointmaps":
        from shared.pairs import PairSet

        ps = PairSet.load(cfg.out_dir / "pairs.json")
        slots = [stages.cached_pointmap(cfg, ds, ps, i, j) for i, j in ps.pairs]
        futures = {k: pointmap_task.submit(cfg, i=i, j=j) for k, (i, j) in enumerate(ps.pairs) if slots[k] is None}
        if len(futures) < len(slots):
            stages.log(f"pointmaps: {len(slots) - len(futures)} of {len(slots)} pairs made earlier from the same "
                       "images (in flight), reused without a task")
        for n, (k, fut) in enumerate(futures.items(), 1):
            slots[k] = fut.result()
            if n % max(1, len(futures) // 10) == 0 or n == len(futures):
                stages.log(f"pointmaps: {n}/{len(futures)} pairs")
        pm_files = [f for f in slots if f is not None]
    t_pm = time.perf_counter() - t_pm
    al = align_task(cfg, pm_files)
    tr = train_task(cfg)
    ev = eval_task(cfg, tr["result"])
    seconds = {"select": sel["seconds"], "pointmaps": t_pm, "align": al["seconds"], "train": tr["seconds"],
               "eval": ev["seconds"]}
    return finish_run(cfg, ds, sel["result"], al["result"], ev["result"], seconds, t0, route, backend)


def run_flow(cfg: RunConfig, workers: int = 2, result_storage: str | None = None) -> dict:
    """Run :func:`reconstruct` with results persisted under ``cfg.cache_dir``, or in ``result_storage`` (a path
    or an fsspec URL, e.g. one that several workers share)."""
    opts: dict = {"task_runner": ThreadPoolTaskRunner(max_workers=workers)}
    if result_storage and "://" in result_storage:
        from prefect.filesystems import RemoteFileSystem

        opts["result_storage"] = RemoteFileSystem(basepath=result_storage)
        storage = Path(cfg.cache_dir) / "results"
    else:
        storage = Path(result_storage) if result_storage else Path(cfg.cache_dir) / "results"
    storage.mkdir(parents=True, exist_ok=True)
    with temporary_settings(updates={PREFECT_LOCAL_STORAGE_PATH: str(storage)}):
        return reconstruct.with_options(**opts)(cfg, workers)
