"""The Eq. 10 solver alone on a finished run's pointmaps: what the align stage spends where, and (``--against
REV``) the same solve with ``server/align/global_align.py`` as it was at git revision REV, back to back in one
process, with the poses' difference (a speed-up must leave them as they were).

    .venv/bin/python benchmarks/align_solver.py RUN_DIR [--against REV]

RUN_DIR is an ``exploregs run`` output folder on the pointmaps route with its ``.cache/pointmaps`` kept (e.g.
``benchmarks/mission.py``'s runs). Prints the seconds of opening the dataset, loading the views, loading the
pointmaps, and of each solve (validation, subsampling, gates, spanning tree and sweeps), its sweeps and Eq. 10
cost, and the largest camera-centre difference between the two solves.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from server import pipeline  # noqa: E402
from server.align import api  # noqa: E402
from server.align import global_align as current  # noqa: E402
from server.config import RunConfig  # noqa: E402
from server.pointmaps.base import PairPointmap  # noqa: E402
from server.views import load_views  # noqa: E402
from shared.config import read_config  # noqa: E402
from shared.pairs import PairSet  # noqa: E402


def solver_at(rev: str):  # noqa: ANN201 - a module
    """``server.align.global_align`` as it was at git revision ``rev``."""
    src = subprocess.run(["git", "show", f"{rev}:server/align/global_align.py"], cwd=REPO, check=True,
                         capture_output=True, text=True).stdout
    path = Path(tempfile.mkdtemp()) / "global_align_at.py"
    path.write_text(src)
    spec = importlib.util.spec_from_file_location("global_align_at", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--against", default=None, metavar="REV", help="also solve with the solver at this revision")
    a = ap.parse_args(argv)
    from shared.runtime import passive_openmp

    passive_openmp()
    cfg = read_config(a.run_dir / "config.json", RunConfig)
    t0 = time.perf_counter()
    ds = pipeline.open_run_dataset(cfg)
    ps = PairSet.load(a.run_dir / "pairs.json")
    t1 = time.perf_counter()
    views = load_views(ds, ps.keyframes, cfg.align.max_size, progress=False)
    t2 = time.perf_counter()
    files = [pipeline.pointmap_path(cfg, a.run_dir, ds, ps.keyframes[i], ps.keyframes[j]) for i, j in ps.pairs]
    pms = [PairPointmap.load(f, views) for f in files]
    t3 = time.perf_counter()
    print(f"{a.run_dir}: {len(views)} views, {len(pms)} pairs; open {t1 - t0:.1f} s, load views {t2 - t1:.1f} s, "
          f"load pointmaps {t3 - t2:.1f} s; load average {os.getloadavg()[0]:.1f}", flush=True)
    poses, _ = pipeline.resolve_poses(cfg, ds)
    priors, pw = api._priors_for(views, poses, cfg.align)
    solves = {}
    for name, mod in [("now", current)] + ([(a.against, solver_at(a.against))] if a.against else []):
        t = time.perf_counter()
        al = mod.global_align(len(views), pms, [v.camera for v in views], priors, pw, cfg.align, False)
        solves[name] = al
        print(f"solver {name}: {time.perf_counter() - t:.1f} s, {len(al.cost) - 1} sweeps, Eq. 10 cost "
              f"{al.cost[-1]:.12g}, {int(al.registered.sum())} views registered; load average "
              f"{os.getloadavg()[0]:.1f}", flush=True)
    if a.against:
        x, y = solves["now"], solves[a.against]
        d = np.linalg.norm(x.c2w[:, :3, 3] - y.c2w[:, :3, 3], axis=1)
        print(f"camera centres: largest difference {d.max():.3g} (median {np.median(d):.3g}); the same views "
              f"registered: {bool((x.registered == y.registered).all())}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
