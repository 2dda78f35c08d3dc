"""Per-pair pointmap cost and accuracy (issue 15): the depth backend over a mission's pairs in flight order, as the
pointmaps stage takes them, with settings side by side in one process, so the times compare on a shared machine.

    .venv/bin/python benchmarks/pairs.py MISSION [--pairs RUN/pairs.json] [--first 300] \
        [--variant default --variant icp_iterations=10 ...]

A variant is ``default`` (the backend's defaults), comma-separated ``DepthBackend`` keyword settings (``icp=false``,
``icp_voxel=0.03``, ...), or ``stage``: the pointmaps stage's own per-pair work with the defaults (dataset opened,
both views loaded and the pair's file written for each pair, as ``exploregs run`` does them). Each variant gets a
fresh backend (features and clouds computed again) over the same pairs, views loaded once beforehand (``--workers``:
that many threads share the backend, as Prefect's task runner runs the pointmap tasks; the phases then add up the
threads' time). Printed per variant: s per pair split into the backend's phases (features, match + PnP, ICP, maps),
pairs posed, and the relative pose error of each posed pair against the simulator's true poses
(``ground_truth.json``): median and 90th percentile of rotation (deg) and translation (mm), and how many posed pairs
are off by more than 1 deg or 50 mm. ``--from-odometry``: every pair whose cameras are at most the backend's
``seed_max_baseline`` apart is refined by the ICP from the odometry's relative pose instead (the seeded path,
:meth:`DepthBackend.refine` with ``seeded=True``, on every such pair rather than only where matching failed);
posed then counts the pairs at ``min_fitness`` or more. ``--seeds``: the backend's ``infer`` gets each pair's
odometry pose as its seed, as a run with odometry priors gives it (the seeded ICP where matching fails, or first
with ``seed_first=true``)."""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from server.pointmaps.base import PairPointmap  # noqa: E402
from server.pointmaps.depth import DepthBackend  # noqa: E402
from server.views import load_views  # noqa: E402
from shared.datasets import open_dataset  # noqa: E402
from shared.pairs import PairSet  # noqa: E402


def parse_variant(text: str) -> dict:
    """``"default"`` or ``"k=v,k=v"`` to DepthBackend keyword arguments."""
    if text == "default":
        return {}
    out = {}
    for kv in text.split(","):
        k, v = kv.split("=", 1)
        out[k] = json.loads(v)
    return out


def pose_error(t_ij: np.ndarray, c2w_i: np.ndarray, c2w_j: np.ndarray) -> tuple[float, float]:
    """(rotation deg, translation m) of ``t_ij`` (pose of j in i's frame) against the true relative pose."""
    true = np.linalg.inv(c2w_i) @ c2w_j
    d = np.linalg.inv(true) @ t_ij
    ang = np.degrees(np.arccos(np.clip((np.trace(d[:3, :3]) - 1) / 2, -1, 1)))
    return float(ang), float(np.linalg.norm(t_ij[:3, 3] - true[:3, 3]))


def stage(mission: Path, ps: PairSet, todo: list[tuple[int, int]]) -> tuple[DepthBackend, list[PairPointmap]]:
    """The pointmaps stage's own per-pair work (:func:`server.pipeline.pointmap`: the dataset opened, both views
    loaded, the backend, the pair's file written) over ``todo`` in a fresh run folder; (its backend, the pairs)."""
    from server import pipeline
    from server.config import RunConfig

    with tempfile.TemporaryDirectory() as d:
        ps.save(Path(d) / "pairs.json")
        cfg = RunConfig(dataset=str(mission), engine="local")
        files = [pipeline.pointmap(cfg, Path(d), i, j) for i, j in todo]
        ds = pipeline.open_run_dataset(cfg)
        views = {k: pipeline._pair_view(cfg, ds, ps.keyframes[k]) for k in sorted({k for p in todo for k in p})}
        pms = [PairPointmap.load(f, views) for f in files]
        be = pipeline._backend(Path(d), "depth", cfg.align.max_size)
    return be, pms


def odometry(views: dict, pair: tuple[int, int]) -> np.ndarray:
    """Pose of the pair's second camera in its first's from the odometry (views' ``c2w_prior``)."""
    return np.linalg.inv(views[pair[0]].c2w_prior) @ views[pair[1]].c2w_prior


def seeded(be: DepthBackend, views: dict, todo: list[tuple[int, int]]) -> list[PairPointmap]:
    """Each pair of ``todo`` within ``be.seed_max_baseline`` refined by ``be``'s ICP from the odometry's relative
    pose (views' ``c2w_prior``); a pair's ``T_ij`` is None below ``be.min_fitness``."""
    out = []
    for i, j in todo:
        vi, vj = views[i], views[j]
        odo = odometry(views, (i, j))
        if np.linalg.norm(odo[:3, 3]) > be.seed_max_baseline:
            continue
        t0 = time.perf_counter()
        t, fitness = be.refine(vi, vj, i, j, odo, seeded=True)
        be.seconds["icp"] += time.perf_counter() - t0
        z = np.zeros((1, 1, 3))
        out.append(PairPointmap(i, j, z, z, z[..., 0], z[..., 0], t if fitness >= be.min_fitness else None))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("mission", type=Path)
    ap.add_argument("--pairs", type=Path, default=None, help="a run's pairs.json (default: the mission's)")
    ap.add_argument("--first", type=int, default=300, help="pairs taken, in flight order (0: all)")
    ap.add_argument("--max-size", type=int, default=512)
    ap.add_argument("--variant", action="append", default=None)
    ap.add_argument("--from-odometry", action="store_true",
                    help="refine each pair from the odometry's relative pose (the seeded ICP), not from PnP")
    ap.add_argument("--seeds", action="store_true",
                    help="give each pair the odometry's relative pose as infer's seed, as a run with priors does")
    ap.add_argument("--workers", type=int, default=1,
                    help="threads sharing one backend (as Prefect's task runner runs the pointmap tasks)")
    a = ap.parse_args(argv)
    from shared.runtime import passive_openmp

    passive_openmp()
    ds = open_dataset(a.mission)
    ps = PairSet.load(a.pairs or a.mission / "pairs.json")
    todo = sorted(ps.pairs, key=lambda p: (max(p), min(p)))
    if a.first:
        todo = todo[:a.first]
    used = sorted({k for p in todo for k in p})
    t0 = time.perf_counter()
    views = dict(zip(used, load_views(ds, [ps.keyframes[k] for k in used], a.max_size, progress=False),
                     strict=True))
    print(f"{a.mission.name}: {len(todo)} pairs over {len(used)} views (loaded in {time.perf_counter() - t0:.1f} s)")
    print(f"{'variant':<40} {'s/pair':>6} {'feat':>6} {'match':>6} {'icp':>6} {'maps':>6} {'posed':>5} "
          f"{'rot med':>7} {'rot p90':>7} {'mm med':>6} {'mm p90':>7} {'>1deg|50mm':>10}")
    for text in a.variant or ["default"]:
        t0 = time.perf_counter()
        if a.from_odometry:
            be = DepthBackend(**parse_variant(text))
            pms = seeded(be, views, todo)
        elif text == "stage":
            be, pms = stage(a.mission, ps, todo)
        else:
            be = DepthBackend(**parse_variant(text))
            with ThreadPoolExecutor(a.workers) as pool:
                pms = list(pool.map(lambda p, be=be: be.infer(views[p[0]], views[p[1]], *p,
                                                              seed=odometry(views, p) if a.seeds else None), todo))
        per = (time.perf_counter() - t0) / len(todo)
        errs = [pose_error(pm.T_ij, views[pm.i].c2w_gt, views[pm.j].c2w_gt) for pm in pms if pm.T_ij is not None]
        e = np.array(errs).reshape(-1, 2)
        bad = int(((e[:, 0] > 1) | (e[:, 1] > 0.05)).sum())
        ph = {k: v / len(todo) for k, v in be.seconds.items()}
        print(f"{text:<40} {per:>6.3f} {ph['features']:>6.3f} {ph['match']:>6.3f} {ph['icp']:>6.3f} "
              f"{ph['maps']:>6.3f} {len(e):>5} {np.median(e[:, 0]):>7.3f} {np.percentile(e[:, 0], 90):>7.3f} "
              f"{1000 * np.median(e[:, 1]):>6.1f} {1000 * np.percentile(e[:, 1], 90):>7.1f} {bad:>10}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
