"""summary.json and the report at the end of a run (both engines)."""

from __future__ import annotations

import time

from flows import stages
from flows.config import RunConfig
from flows.report import write_report
from shared.datasets import Dataset
from shared.files import write_json


def finish_run(cfg: RunConfig, ds: Dataset, sel: dict, al: dict, ev: dict, seconds: dict, t0: float, route: str,
               backend: str) -> dict:
    """Write summary.json and report.html; returns the summary."""
    seconds = dict(seconds)
    seconds["total"] = time.perf_counter() - t0
    summary = {
        "dataset": str(cfg.dataset),
        "n_images": sel["n_images"],
        "skipped_files": sel.get("skipped_files", []),  # broken image files left out of the run (name, reason)
        "n_keyframes": sel["n_keyframes"],  # the selector's
        "n_views": sel.get("n_views", sel["n_keyframes"]),  # views in the pair graph (all frames with --views all)
        "n_pairs": sel["n_pairs"],
        "route": route,
        "backend": backend,
        "poses": cfg.poses,
        "psnr": ev.get("psnr"),
        "ssim": ev.get("ssim"),
        "ate": al.get("ate"),  # over every posed view (= ate_all)
        "ate_estimated": al.get("ate_estimated"),  # over the views the geometry estimated
        "ate_all": al.get("ate_all"),
        "n_registered": al.get("n_registered"),  # posed by the geometry
        "n_placed_by_prior": al.get("n_placed_by_prior", 0),  # kept their prior pose
        "points_source": al.get("points_source"),
        "gaussians": ev.get("gaussians"),
        "test_images": len(ev.get("test_images", [])),
        "seconds": {k: round(float(v), 3) for k, v in seconds.items()},
    }
    if isinstance(ev.get("per_view"), dict):
        summary["per_view"] = ev["per_view"]
    write_json(cfg.out_dir / "summary.json", summary, default=stages._json_default)
    t = time.perf_counter()
    path = write_report(cfg.out_dir, summary, ds.root, ev.get("history"))
    stages.log(f"report: {path} ({time.perf_counter() - t:.1f} s); total {seconds['total']:.1f} s")
    return summary
