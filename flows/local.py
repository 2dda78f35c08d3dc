"""The same chain in one process with no Prefect at all: the onboard fallback and the simplest offline run.
Finished stages are not skipped here (use the Prefect engine for resume)."""

from __future__ import annotations

import time
from pathlib import Path

from flows.summary import finish_run, selector, start_run
from server.config import RunConfig
from server.pipeline import run_stages


def run_local(cfg: RunConfig, run_dir: str | Path) -> dict:
    """Run every stage of :data:`server.pipeline.STAGES` in order in this process; returns summary.json's
    content."""
    t0 = time.perf_counter()
    start_run(cfg, Path(run_dir))
    results, seconds = run_stages(cfg, Path(run_dir), selector=selector)
    return finish_run(cfg, Path(run_dir), results, seconds, t0)
