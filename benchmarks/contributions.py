"""The pruning pass alone: each Gaussian's blending weight over a run's training views (at the coarse steps'
resolution), by the CPU backend's forward-only kernel and by the gradient route every other backend takes, one
after the other in one process; prints both times, their ratio and the largest relative difference.

    .venv/bin/python benchmarks/contributions.py [--scene fox] [--run RUN_DIR] [--factor 2]

RUN_DIR is an ``exploregs run`` output folder of that scene (its alignment gives the views, its ``splat.ply`` the
Gaussians); default: ``out/bench_e2e/<scene>/a_bow`` as ``benchmarks/end_to_end.py`` leaves it.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))

from shared.runtime import passive_openmp  # noqa: E402

passive_openmp()  # before torch loads (see shared/runtime.py)

from end_to_end import resolve_scene  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scene", default="fox")
    ap.add_argument("--run", type=Path, default=None)
    ap.add_argument("--factor", type=int, default=2, help="box filter of the views (the coarse steps')")
    a = ap.parse_args(argv)
    from server.splat.api import TrainConfig, prepare_scene
    from server.splat.cpu import warm_up
    from server.splat.export import load_ply
    from server.splat.train import contributions, downscaled
    from shared.datasets import open_dataset

    sc = resolve_scene(a.scene)
    run = a.run or REPO / "out" / "bench_e2e" / sc.name / "a_bow"
    if not (run / "splat.ply").is_file():
        raise SystemExit(f"{run}: no splat.ply (make it with benchmarks/end_to_end.py --dataset {a.scene} --only a)")
    scene = prepare_scene(open_dataset(sc.path, sc.intrinsics), run, TrainConfig())
    g = load_ply(run / "splat.ply")
    views = [downscaled(v, a.factor) for v in scene.train_views]
    warm_up()
    contributions(g, views[:1], backend="cpu")
    contributions(g, views[:1], backend="cpu", gradient=True)
    t0 = time.perf_counter()
    fast = contributions(g, views, backend="cpu")
    t1 = time.perf_counter()
    slow = contributions(g, views, backend="cpu", gradient=True)
    t2 = time.perf_counter()
    diff = float(((fast - slow).abs() / (slow.abs() + 1e-3)).max())
    print(f"{sc.name}: {len(views)} views at {views[0].width}x{views[0].height}, {len(g)} Gaussians: forward-only "
          f"{t1 - t0:.2f} s, gradient route {t2 - t1:.2f} s ({(t2 - t1) / max(t1 - t0, 1e-9):.2f}x), largest "
          f"relative difference {diff:.1e}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
