"""Odometry-seeded ICP on the pairs image matching lost: for every pair of a finished run whose pointmap file says
the depth backend failed on it (score 0, no seed used), the ICP started from the odometry's relative pose, and its
error and the odometry's against the simulator's true poses (the dataset's ``ground_truth.json``).

    .venv/bin/python benchmarks/seeded_pairs.py RUN_DIR [--limit N]

RUN_DIR is an ``exploregs run`` output folder of a dataset with depth, odometry and ground truth, made before the
seeding existed (or with ``DepthBackend(seed_max_baseline=0)``), so its failed pairs are still on file. Prints one
line per pair (fitness, baseline, odometry and ICP errors) and the medians by baseline.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from server import pipeline
from server.config import RunConfig
from server.pointmaps.base import PairPointmap
from server.pointmaps.depth import DepthBackend
from shared.camera import invert_pose
from shared.config import read_config
from shared.pairs import PairSet


def _error(t: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    """Translation (m) and rotation (deg) error of relative pose ``t``."""
    r = t[:3, :3].T @ truth[:3, :3]
    return float(np.linalg.norm(t[:3, 3] - truth[:3, 3])), \
        float(np.degrees(np.arccos(np.clip((np.trace(r) - 1) / 2, -1, 1))))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--limit", type=int, default=0, help="at most this many failed pairs (0: all)")
    a = ap.parse_args(argv)
    cfg = read_config(a.run_dir / "config.json", RunConfig)
    ds = pipeline.open_run_dataset(cfg)
    ps = PairSet.load(a.run_dir / "pairs.json")
    backend = DepthBackend()
    rows = []
    for i, j in ps.pairs:
        f = unseeded_path(cfg, a.run_dir, ds, ps.keyframes[i], ps.keyframes[j])
        if not f.is_file():
            continue
        vi, vj = (pipeline._pair_view(cfg, ds, ps.keyframes[k]) for k in (i, j))
        if PairPointmap.load(f, {i: vi, j: vj}).weight > 0:
            continue
        ia, ib = ds.index_of(ps.keyframes[i]), ds.index_of(ps.keyframes[j])
        truth = invert_pose(ds.true_pose(ia)) @ ds.true_pose(ib)
        odo = invert_pose(ds.frames[ia].c2w) @ ds.frames[ib].c2w
        t0 = time.perf_counter()
        t, fitness = backend.refine(vi, vj, i, j, odo, seeded=True)
        dt = time.perf_counter() - t0
        e0, a0 = _error(odo, truth)
        e1, a1 = _error(t, truth)
        base = float(np.linalg.norm(truth[:3, 3]))
        rows.append((fitness, base, e0, e1, a0, a1, dt))
        print(f"({i},{j}) fitness {fitness:.2f} baseline {base:.2f} m: odometry {100 * e0:.1f} cm {a0:.2f} deg -> "
              f"ICP {100 * e1:.1f} cm {a1:.2f} deg ({1e3 * dt:.0f} ms)", flush=True)
        if a.limit and len(rows) >= a.limit:
            break
    if not rows:
        print("no failed pairs on file")
        return 0
    r = np.array(rows)
    ok = r[:, 0] >= backend.min_fitness
    for bound in (1.0, backend.seed_max_baseline, np.inf):
        k = ok & (r[:, 1] <= bound)
        if k.any():
            print(f"baseline <= {bound} m: {k.sum()} of {len(r)} pairs at fitness >= {backend.min_fitness}; median "
                  f"error odometry {100 * np.median(r[k, 2]):.1f} cm -> ICP {100 * np.median(r[k, 3]):.1f} cm, worst "
                  f"ICP {100 * r[k, 3].max():.1f} cm / {r[k, 5].max():.2f} deg; {1e3 * np.mean(r[k, 6]):.0f} ms a pair")
    return 0


def unseeded_path(cfg: RunConfig, run_dir: Path, ds, a: str, b: str) -> Path:  # noqa: ANN001
    """The pair's cache file without seeding (the key a run before the seeding, or without priors, gave it)."""
    from dataclasses import replace

    return pipeline.pointmap_path(replace(cfg, align=replace(cfg.align, poses="none")), run_dir, ds, a, b)


if __name__ == "__main__":
    raise SystemExit(main())
