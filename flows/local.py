"""The same chain in one process with no Prefect at all: the onboard fallback and the simplest offline run.
Finished stages are not skipped here (use the Prefect engine for resume)."""

from __future__ import annotations

import time

from flows import stages
from flows.config import RunConfig
from flows.summary import finish_run


def run_local(cfg: RunConfig) -> dict:
    """Run every stage in order in this process; returns summary.json's content."""
    t0 = time.perf_counter()
    ds = stages.open_run_dataset(cfg)
    route, backend = stages.resolve_backend(cfg, ds)
    seconds = {}
    t = time.perf_counter()
    sel = stages.select(cfg)
    seconds["select"] = time.perf_counter() - t
    t = time.perf_counter()
    files = []
    if route == "pointmaps":
        from shared.pairs import PairSet

        ps = PairSet.load(cfg.out_dir / "pairs.json")
        for k, (i, j) in enumerate(ps.pairs, 1):
            files.append(stages.pointmap(cfg, i, j))
            if k % max(1, len(ps.pairs) // 10) == 0 or k == len(ps.pairs):
                stages.log(f"pointmaps: {k}/{len(ps.pairs)} pairs")
    seconds["pointmaps"] = time.perf_counter() - t
    t = time.perf_counter()
    al = stages.align(cfg, files)
    seconds["align"] = time.perf_counter() - t
    t = time.perf_counter()
    trained = stages.train(cfg)
    seconds["train"] = time.perf_counter() - t
    t = time.perf_counter()
    ev = stages.evaluate(cfg, trained)
    seconds["eval"] = time.perf_counter() - t
    return finish_run(cfg, ds, sel, al, ev, seconds, t0, route, backend)
