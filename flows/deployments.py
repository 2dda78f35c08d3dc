"""Scheduled reprocessing of stored missions: a flow over a mission store, and its deployment.

A mission store is a folder of mission datasets (one folder each, as ``exploregs simulate`` or the ground
station writes them). :func:`reprocess_missions` runs the reconstruction for every mission whose results are
missing or older than its inputs; ``serve_reprocessing`` serves it on a cron schedule (needs a Prefect server,
``PREFECT_API_URL``), the way fleet operators run it on the ground station.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from prefect import flow

from flows.pipeline import run_flow
from server.config import RunConfig
from server.pipeline import log
from shared.errors import InputError


def stale_missions(store: Path, results: Path) -> list[Path]:
    """Missions under ``store`` without a ``summary.json`` in ``results/<name>`` newer than their inputs."""
    store, results = Path(store), Path(results)
    if not store.is_dir():
        raise InputError(f"mission store not found: {store}")
    out = []
    for m in sorted(p for p in store.iterdir() if p.is_dir()):
        if not ((m / "transforms.json").is_file() or any(m.glob("images/*"))):
            continue
        summary = results / m.name / "summary.json"
        newest = max((f.stat().st_mtime for f in m.rglob("*") if f.is_file()), default=0.0)
        if not summary.is_file() or summary.stat().st_mtime < newest:
            out.append(m)
    return out


@flow(name="exploregs-reprocess")
def reprocess_missions(store: str, results: str, template: RunConfig | None = None) -> dict:
    """Reconstruct every stale mission of ``store`` into ``results/<mission>``; returns PSNR per mission."""
    done = {}
    for m in stale_missions(Path(store), Path(results)):
        cfg = replace(template or RunConfig(), dataset=str(m))
        log(f"reprocess: {m.name}")
        done[m.name] = run_flow(cfg, Path(results) / m.name).get("psnr")
    return done


def serve_reprocessing(store: str, results: str, cron: str = "0 3 * * *", template: RunConfig | None = None):
    """Serve :func:`reprocess_missions` on ``cron`` (blocks; needs ``PREFECT_API_URL``)."""
    return reprocess_missions.serve(name="reprocess-missions", cron=cron,
                                    parameters={"store": store, "results": results, "template": template})
