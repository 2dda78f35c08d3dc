"""What both engines do around :data:`server.pipeline.STAGES`: record the config, wire in the Match Selector,
write summary.json and the report."""

from __future__ import annotations

import time
from pathlib import Path

from flows.report import write_report
from server import pipeline
from server.config import RunConfig
from shared.config import write_config
from shared.files import out_dir


def start_run(cfg: RunConfig, run_dir: Path) -> None:
    """Check the dataset (fail at once on a missing or empty one) and write ``run_dir/config.json``."""
    pipeline.open_run_dataset(cfg)
    out_dir(run_dir)
    write_config(cfg, run_dir)


def selector(*args, **kwargs):  # noqa: ANN002, ANN003, ANN201 - edge.select.select_pairs's signature
    """The edge's Match Selector for the select stage (flows may import edge: the onboard fallback and the
    offline run compute pairs here; the streaming server receives them from the drone)."""
    from edge.select import select_pairs

    return select_pairs(*args, **kwargs)


def finish_run(cfg: RunConfig, run_dir: Path, results: dict[str, dict], seconds: dict[str, float],
               t0: float) -> dict:
    """Write summary.json and report.html; returns the summary."""
    seconds = dict(seconds)
    seconds["total"] = time.perf_counter() - t0
    summary = pipeline.write_summary(cfg, run_dir, results, seconds)
    t = time.perf_counter()
    ds = pipeline.open_run_dataset(cfg)
    path = write_report(Path(run_dir), summary, ds.root, results["evaluate"].get("history"))
    pipeline.log(f"report: {path} ({time.perf_counter() - t:.1f} s); total {seconds['total']:.1f} s")
    return summary
