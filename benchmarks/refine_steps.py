"""Test-time pose refinement's length against its worth: each scene's splat trained once, then its held-out views
scored with several ``refine_steps`` (and the early stop, ``refine_patience``) on the same model, so the PSNR and
the evaluation seconds of the settings compare without training noise.

    .venv/bin/python benchmarks/refine_steps.py --runs RUNS [--scenes entry,entry_peer,castle,castle_peer,tum,tum_peer]
        [--steps 40,20,10] [--patience 0,5]

``--runs DIR`` as in ``benchmarks/train_variants.py`` (``DIR/<scene>`` a run folder, ``<scene>_peer`` the peer's
alignment of that scene). Printed per scene and setting: held-out PSNR / SSIM, evaluation seconds (refinement and
scoring; renders written), and the steps refinement took on average.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))

from shared.runtime import passive_openmp  # noqa: E402

passive_openmp()  # before torch loads (see shared/runtime.py)

from train_variants import run_config, scene_of  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=Path, required=True)
    ap.add_argument("--scenes", default="entry,entry_peer,castle,castle_peer,tum,tum_peer")
    ap.add_argument("--steps", default="40,20,10")
    ap.add_argument("--patience", default="0")
    a = ap.parse_args(argv)
    from server.splat.api import evaluate, prepare_scene, train
    from server.splat.cpu import warm_up
    from shared.datasets import open_dataset

    warm_up()
    settings = [(int(s), int(p)) for s in a.steps.split(",") for p in a.patience.split(",")]
    print(f"{'scene':<14} {'steps':>5} {'patience':>8} {'PSNR':>6} {'SSIM':>6} {'eval s':>6} {'steps run':>9}")
    for label in a.scenes.split(","):
        run_dir = a.runs / label
        base = label.split("_")[0]
        sc = scene_of(base, run_dir)
        cfg = replace(run_config(run_dir), refine_patience=0)
        ds = open_dataset(sc.path, sc.intrinsics)
        scene = prepare_scene(ds, run_dir, cfg)
        if not any(scene.test_refine):
            print(f"{label:<14} no test-time refinement here (poses from priors or given)")
            continue
        outcome = train(scene, cfg, progress=False)
        for steps, patience in settings:
            c = replace(cfg, refine_steps=steps, refine_patience=patience)
            with tempfile.TemporaryDirectory() as tmp:
                t0 = time.perf_counter()
                ev = evaluate(scene, outcome, Path(tmp), c, progress=False)
                dt = time.perf_counter() - t0
            ran = [v.get("pose_refinement", {}).get("steps_run", 0) for v in ev["per_view"]]
            print(f"{label:<14} {steps:>5} {patience:>8} {ev['psnr']:>6.2f} {ev['ssim']:>6.3f} {dt:>6.1f} "
                  f"{sum(ran) / max(1, len(ran)):>9.1f}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
