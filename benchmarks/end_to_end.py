"""End-to-end benchmark (issue 5): the whole chain on fox against the classic peer, in one run.

    .venv/bin/python benchmarks/end_to_end.py [--dataset ../shared/data/fox] [--max-size 512] [--iterations N]
                                              [--out out/bench_e2e] [--only a,kf,b,c] [--json FILE]

Three rows, each trained and evaluated by the same trainer on the same held-out views (every 8th frame,
never trained on; views whose pose the geometry did not estimate are placed by a Sim(3) fit to the ground
truth, the evaluation then refines each test pose with the splats frozen, as InstantSplat does):

(a) ours, ``exploregs run``'s defaults (local engine): the Match Selector's keyframes and pairs, every other frame
    posed by pairing it with its neighbouring keyframes (``--views all``), so the trainer sees the peer's views;
(kf) the same on the keyframes alone (``--views keyframes``: the edge's minimal set; fewer training views);
(b) the complete pair graph over the training frames + the same route (the test views attached as in (a));
(c) the peer: pycolmap run the classic way (COLMAP's SIFT, exhaustive matching over every frame, incremental
    mapping), its sparse points initialising the same trainer (as 3DGS initialises from COLMAP).

It prints total time, time per stage, the geometry stages' time (select + pointmaps + align; for the peer
features + matching + mapping), ATE, registered views and held-out PSNR/SSIM, then the ratios against (c).
The rows run one after another in this process, so machine load is shared alike; the local engine is used
so Prefect's start-up (5-15 s) does not blur the stage times.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from shared.runtime import passive_openmp  # noqa: E402

passive_openmp()  # before torch loads (see shared/runtime.py)

import numpy as np  # noqa: E402

from flows.env import configure_prefect  # noqa: E402
from flows.local import run_local  # noqa: E402
from server.config import RunConfig  # noqa: E402
from shared.config import override  # noqa: E402

FOX = REPO.parent / "shared" / "data" / "fox"


def ours(dataset: Path, out: Path, strategy: str, max_size: int, iterations: int | None,
         views: str = "all") -> dict:
    changes = {"select.strategy": strategy, "align.max_size": max_size, "train.max_size": max_size,
               "align.views": views}
    if iterations is not None:
        changes["train.iterations"] = iterations
    cfg = override(RunConfig(dataset=str(dataset), engine="local"), changes)
    t0 = time.perf_counter()
    s = run_local(cfg, out)
    sec = s["seconds"]
    return {"n_keyframes": s["n_keyframes"], "n_views": s["n_views"], "n_pairs": s["n_pairs"],
            "registered": s.get("n_registered"),
            "ate": s.get("ate"), "psnr": s.get("psnr"), "ssim": s.get("ssim"),
            "geometry": sec["select"] + sec["pointmaps"] + sec["align"], "train": sec["train"], "eval": sec["eval"],
            "total": time.perf_counter() - t0, "stages": sec}


def peer(dataset: Path, out: Path, max_size: int, iterations: int | None) -> dict:
    """pycolmap exhaustive + incremental over every frame; the same trainer from its sparse points."""
    from server.align.api import AlignResult, write_alignment
    from server.align.sfm import run_sfm
    from server.splat.api import TrainConfig, evaluate, export, prepare_scene, train
    from server.views import load_views
    from shared.datasets import open_dataset
    from shared.metrics import ate

    t_all = time.perf_counter()
    ds = open_dataset(dataset)
    names = [f.name for f in ds.frames]
    views = load_views(ds, names, max_size, progress=False)
    t0 = time.perf_counter()
    r = run_sfm(views, None, "incremental", progress=True, max_features=8192, first_octave=-1)
    t_sfm = time.perf_counter() - t0
    reg = r.registered
    gt = np.stack([v.c2w_gt for v in views])
    a = ate(r.c2w[reg], gt[reg])["ate"] if reg.sum() >= 3 else float("nan")
    keep = np.nonzero(reg)[0]
    res = AlignResult([names[k] for k in keep], r.c2w[keep], [views[k].camera for k in keep], r.points, r.colors,
                      None, {"route": "peer", "poses": "none", "n_views": len(views), "n_registered": int(reg.sum()),
                             "ate": a, "max_size": max_size, "dataset": str(ds.root)})
    out.mkdir(parents=True, exist_ok=True)
    write_alignment(res, out)
    kw = {"max_size": max_size} if iterations is None else {"max_size": max_size, "iterations": iterations}
    tcfg = TrainConfig(**kw)
    t0 = time.perf_counter()
    scene = prepare_scene(ds, out, tcfg)
    outcome = train(scene, tcfg, progress=True)
    t_train = time.perf_counter() - t0
    t0 = time.perf_counter()
    m = evaluate(scene, outcome, out, tcfg)
    export(outcome, out)
    t_eval = time.perf_counter() - t0
    n = len(names)
    return {"n_keyframes": n, "n_views": n, "n_pairs": n * (n - 1) // 2, "registered": int(reg.sum()), "ate": a,
            "psnr": m.get("psnr"), "ssim": m.get("ssim"), "geometry": t_sfm, "train": t_train, "eval": t_eval,
            "total": time.perf_counter() - t_all,
            "stages": {"features": r.seconds.get("features"), "matching": r.seconds.get("matching"),
                       "mapping": r.seconds.get("mapping"), "train": t_train, "eval": t_eval}}


def _f(x: object, fmt: str) -> str:
    return "-" if x is None or (isinstance(x, float) and not np.isfinite(x)) else format(x, fmt)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--dataset", type=Path, default=FOX)
    ap.add_argument("--max-size", type=int, default=512)
    ap.add_argument("--iterations", type=int, default=None, help="trainer iterations (default: the trainer's)")
    ap.add_argument("--out", type=Path, default=REPO / "out" / "bench_e2e")
    ap.add_argument("--only", default="a,kf,b,c")
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args(argv)
    if not a.dataset.is_dir():
        print(f"dataset not found: {a.dataset}", file=sys.stderr)
        return 2
    configure_prefect(a.out / ".cache")
    rows: dict[str, dict] = {}
    todo = set(a.only.split(","))
    if "a" in todo:
        rows["(a) selector + default route"] = ours(a.dataset, a.out / "a_bow", "bow", a.max_size, a.iterations)
    if "kf" in todo:
        rows["(kf) selector, keyframes alone"] = ours(a.dataset, a.out / "kf_bow", "bow", a.max_size, a.iterations,
                                                     views="keyframes")
    if "b" in todo:
        rows["(b) complete graph + route"] = ours(a.dataset, a.out / "b_complete", "complete", a.max_size,
                                                  a.iterations)
    if "c" in todo:
        rows["(c) pycolmap exhaustive + trainer"] = peer(a.dataset, a.out / "c_peer", a.max_size, a.iterations)
    print(f"\nend to end on {a.dataset.name}, max side {a.max_size} px, 2-core CPU, local engine")
    print(f"{'method':<36} {'kf':>4} {'views':>5} {'pairs':>6} {'reg':>4} {'ATE %':>6} {'geom s':>7} {'train s':>7} "
          f"{'eval s':>7} {'total s':>7} {'PSNR':>6} {'SSIM':>6}")
    for k, r in rows.items():
        ate_pct = None if r["ate"] is None else 100 * r["ate"]
        print(f"{k:<36} {r['n_keyframes']:>4} {r['n_views']:>5} {r['n_pairs']:>6} {_f(r['registered'], 'd'):>4} "
              f"{_f(ate_pct, '.2f'):>6} "
              f"{r['geometry']:>7.1f} {r['train']:>7.1f} {r['eval']:>7.1f} {r['total']:>7.1f} "
              f"{_f(r['psnr'], '.2f'):>6} {_f(r['ssim'], '.3f'):>6}")
    ref = rows.get("(c) pycolmap exhaustive + trainer")
    if ref:
        for k, r in rows.items():
            if r is ref:
                continue
            dp = None if r["psnr"] is None or ref["psnr"] is None else r["psnr"] - ref["psnr"]
            print(f"{k}: geometry {ref['geometry'] / max(r['geometry'], 1e-9):.2f}x faster than (c), "
                  f"total {ref['total'] / max(r['total'], 1e-9):.2f}x, PSNR {_f(dp, '+.2f')} dB vs (c)")
    for k, r in rows.items():
        print(f"{k} stages: " + ", ".join(f"{s} {v:.1f}s" for s, v in r["stages"].items() if v is not None))
    if a.json:
        a.json.write_text(json.dumps(rows, indent=2, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
