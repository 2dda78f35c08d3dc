"""End-to-end benchmark (issues 5, 12): the whole chain against the classic peer on one or several scenes, in one run.

    .venv/bin/python benchmarks/end_to_end.py [--dataset fox | --datasets fox,castle,entry,tum,demo]
                                              [--max-size 512] [--iterations N] [--out out/bench_e2e]
                                              [--only a,kf,b,c] [--json FILE] [--set KEY=VALUE ...]

A scene is a short name (``fox``, ``castle`` = strecha_castle_p19, ``entry`` = strecha_entry_p10, ``tum`` =
tum_fr3_office_seq with its fr3 intrinsics, all in ../shared/data; ``demo`` = the built-in warehouse flight) or a
dataset path. Per scene, rows trained and evaluated by the same trainer on the same held-out views (every 8th
frame, never trained on; views whose pose the geometry did not estimate are placed by a Sim(3) fit to the ground
truth where the dataset has it, the evaluation then refines each test pose with the splats frozen where poses were
estimated from the images, as InstantSplat does):

(a) ours, ``exploregs run``'s defaults (local engine): the Match Selector's keyframes and pairs, every other frame
    posed by pairing it with its neighbouring keyframes (``--views all``), so the trainer sees the peer's views;
(kf) the same on the keyframes alone (``--views keyframes``: the edge's minimal set; fewer training views);
(b) the complete pair graph over the training frames + the same route (the test views attached as in (a));
(c) the peer: pycolmap run the classic way (COLMAP's SIFT, exhaustive matching over every frame, incremental
    mapping), its sparse points initialising the same trainer (as 3DGS initialises from COLMAP).

It prints one table over every scene: total time, the geometry stages' time (select + pointmaps + align; for the
peer features + matching + mapping), ATE against the dataset's true poses (none on TUM), registered views (posed
from the images; ``prior``: kept their odometry prior), held-out PSNR/SSIM; then the ratios against (c) and, per
scene, which of issue 12's targets each row misses (:func:`misses`), and the time per stage. The rows run one after
another in this process, so machine load is shared alike; the local engine is used so Prefect's start-up (5-15 s)
does not blur the stage times, and the trainer's kernels are loaded before the first row. A row that raises is
reported as failed and the run goes on.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import traceback
from dataclasses import dataclass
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

DATA = REPO.parent / "shared" / "data"


@dataclass(frozen=True)
class Scene:
    name: str
    path: Path
    intrinsics: str | None = None
    """fx,fy,cx,cy for a plain image folder (``RunConfig.intrinsics``)"""


SCENES = {
    "fox": Scene("fox", DATA / "fox"),
    "castle": Scene("strecha_castle_p19", DATA / "strecha_castle_p19"),
    "entry": Scene("strecha_entry_p10", DATA / "strecha_entry_p10"),
    # TUM's fr3 colour camera (its README): 17 frames ~1 s apart, no poses
    "tum": Scene("tum_fr3_office_seq", DATA / "tum_fr3_office_seq", "535.4,539.2,320.1,247.6"),
    "demo": Scene("warehouse_flight", REPO / "exploregs" / "data" / "warehouse_flight"),
}


def resolve_scene(name: str) -> Scene:
    """A short name of :data:`SCENES` or a dataset path (raises FileNotFoundError when it is neither)."""
    sc = SCENES.get(name)
    if sc is None:
        p = Path(name)
        sc = next((s for s in SCENES.values() if s.path.resolve() == p.resolve()), Scene(p.name, p))
    if not sc.path.is_dir():
        raise FileNotFoundError(f"dataset not found: {sc.path} (short names: {', '.join(SCENES)})")
    return sc


def ours(scene: Scene, out: Path, strategy: str, max_size: int, iterations: int | None,
         views: str = "all", settings: dict | None = None) -> dict:
    from server.align.api import read_alignment

    changes = {**(settings or {}), "select.strategy": strategy, "align.max_size": max_size, "train.max_size": max_size,
               "align.views": views}
    if iterations is not None:
        changes["train.iterations"] = iterations
    cfg = override(RunConfig(dataset=str(scene.path), intrinsics=scene.intrinsics, engine="local"), changes)
    t0 = time.perf_counter()
    s = run_local(cfg, out)
    sec = s["seconds"]
    al = read_alignment(out)
    by_prior = set(al.stats.get("views_placed_by_prior", []))
    return {"n_keyframes": s["n_keyframes"], "n_views": s["n_views"], "n_pairs": s["n_pairs"],
            "registered": s.get("n_registered"), "placed_by_prior": s.get("n_placed_by_prior", 0),
            "registered_names": [n for n in al.names if n not in by_prior], "poses_every_view": views == "all",
            "ate": s.get("ate"), "psnr": s.get("psnr"), "ssim": s.get("ssim"),
            "geometry": sec["select"] + sec["pointmaps"] + sec["align"], "train": sec["train"], "eval": sec["eval"],
            "total": time.perf_counter() - t0, "stages": sec}


def peer(scene: Scene, out: Path, max_size: int, iterations: int | None, settings: dict | None = None) -> dict:
    """pycolmap exhaustive + incremental over every frame; the same trainer (``settings``' train.* too) from its
    sparse points."""
    from server.align.api import AlignResult, write_alignment
    from server.align.sfm import run_sfm
    from server.splat.api import TrainConfig, evaluate, export, prepare_scene, train
    from server.views import load_views
    from shared.datasets import open_dataset
    from shared.metrics import ate

    t_all = time.perf_counter()
    ds = open_dataset(scene.path, scene.intrinsics)
    names = [f.name for f in ds.frames]
    views = load_views(ds, names, max_size, progress=False)
    t0 = time.perf_counter()
    r = run_sfm(views, None, "incremental", progress=True, max_features=8192, first_octave=-1,
                repeatable=False)  # COLMAP as it comes: threaded mapping
    t_sfm = time.perf_counter() - t0
    reg = r.registered
    has_gt = all(v.c2w_gt is not None for v in views)
    a = ate(r.c2w[reg], np.stack([v.c2w_gt for v in views])[reg])["ate"] if has_gt and reg.sum() >= 3 else None
    keep = np.nonzero(reg)[0]
    res = AlignResult([names[k] for k in keep], r.c2w[keep], [views[k].camera for k in keep], r.points, r.colors,
                      None, {"route": "peer", "poses": "none", "n_views": len(views), "n_registered": int(reg.sum()),
                             "ate": a, "max_size": max_size, "dataset": str(ds.root)})
    out.mkdir(parents=True, exist_ok=True)
    write_alignment(res, out)
    kw = {"max_size": max_size} if iterations is None else {"max_size": max_size, "iterations": iterations}
    tcfg = override(TrainConfig(**kw), {k.partition(".")[2]: v for k, v in (settings or {}).items()
                                         if k.startswith("train.")})
    t0 = time.perf_counter()
    scene = prepare_scene(ds, out, tcfg)
    outcome = train(scene, tcfg, progress=True)
    t_train = time.perf_counter() - t0
    t0 = time.perf_counter()
    m = evaluate(scene, outcome, out, tcfg)
    export(outcome, out)
    t_eval = time.perf_counter() - t0
    n = len(names)
    return {"n_keyframes": n, "n_views": n, "n_pairs": n * (n - 1) // 2, "registered": int(reg.sum()),
            "placed_by_prior": 0, "registered_names": [names[k] for k in keep], "ate": a,
            "psnr": m.get("psnr"), "ssim": m.get("ssim"), "geometry": t_sfm, "train": t_train, "eval": t_eval,
            "total": time.perf_counter() - t_all,
            "stages": {"features": r.seconds.get("features"), "matching": r.seconds.get("matching"),
                       "mapping": r.seconds.get("mapping"), "train": t_train, "eval": t_eval}}


def _f(x: object, fmt: str) -> str:
    return "-" if x is None or (isinstance(x, float) and not np.isfinite(x)) else format(x, fmt)


ROWS = {"a": "(a) selector + default route", "kf": "(kf) selector, keyframes alone",
        "b": "(b) complete graph + route", "c": "(c) pycolmap exhaustive + trainer"}
PEER = ROWS["c"]


def misses(rows: dict[str, dict]) -> dict[str, list[str]]:
    """Per row (not the peer), issue 12's targets it misses against (c): PSNR no more than 0.5 dB below, total
    time no more than (c)'s, geometry >= 3x faster where there are more than 50 views, every view registered
    where (c) registers it (rows that pose every view only: the keyframes row poses the keyframes alone)."""
    ref = rows.get(PEER)
    out: dict[str, list[str]] = {}
    if ref is None or "error" in ref:
        return out
    for k, r in rows.items():
        if k == PEER:
            continue
        if "error" in r:
            out[k] = [f"failed: {r['error']}"]
            continue
        m = []
        if r["psnr"] is None or ref["psnr"] is None or r["psnr"] < ref["psnr"] - 0.5:
            m.append(f"PSNR {_f(r['psnr'], '.2f')} < (c) {_f(ref['psnr'], '.2f')} - 0.5")
        if r["total"] > ref["total"]:
            m.append(f"total {r['total']:.1f} s > (c) {ref['total']:.1f} s")
        if r["n_views"] > 50 and ref["geometry"] < 3 * r["geometry"]:
            m.append(f"geometry only {ref['geometry'] / max(r['geometry'], 1e-9):.2f}x faster than (c) (< 3x)")
        if r.get("poses_every_view") and ref.get("registered_names") is not None:
            lost = sorted(set(ref["registered_names"]) - set(r.get("registered_names") or []))
            if lost:
                m.append(f"{len(lost)} view(s) (c) registers not registered: {', '.join(lost[:5])}"
                         + (" ..." if len(lost) > 5 else ""))
        out[k] = m
    return out


def run_scene(scene: Scene, out: Path, todo: set[str], max_size: int, iterations: int | None,
              settings: dict | None = None) -> dict[str, dict]:
    """The rows of ``todo`` on one scene, one after another; a row that raises is kept as its error."""
    jobs = {"a": lambda: ours(scene, out / "a_bow", "bow", max_size, iterations, settings=settings),
            "kf": lambda: ours(scene, out / "kf_bow", "bow", max_size, iterations, views="keyframes",
                               settings=settings),
            "b": lambda: ours(scene, out / "b_complete", "complete", max_size, iterations, settings=settings),
            "c": lambda: peer(scene, out / "c_peer", max_size, iterations, settings)}
    rows: dict[str, dict] = {}
    for key in ("a", "kf", "b", "c"):
        if key not in todo:
            continue
        print(f"\n=== {scene.name}: {ROWS[key]}", flush=True)
        t0 = time.perf_counter()
        try:
            rows[ROWS[key]] = jobs[key]()
        except Exception as e:  # a failing scene is a finding: report it, go on with the others
            traceback.print_exc()
            rows[ROWS[key]] = {"error": f"{type(e).__name__}: {e}", "total": time.perf_counter() - t0}
    return rows


def print_table(results: dict[str, dict[str, dict]], max_size: int, settings: dict | None = None) -> None:
    print(f"\nend to end, max side {max_size} px, 2-core CPU, local engine"
          + (f", settings {settings}" if settings else ""))
    print(f"{'scene':<20} {'method':<34} {'kf':>4} {'views':>5} {'pairs':>6} {'reg':>4} {'prior':>5} {'ATE %':>6} "
          f"{'geom s':>7} {'train s':>7} {'eval s':>7} {'total s':>7} {'PSNR':>6} {'SSIM':>6}")
    for scene, rows in results.items():
        for k, r in rows.items():
            if "error" in r:
                print(f"{scene:<20} {k:<34} FAILED after {r['total']:.1f} s: {r['error']}")
                continue
            ate_pct = None if r["ate"] is None else 100 * r["ate"]
            print(f"{scene:<20} {k:<34} {r['n_keyframes']:>4} {r['n_views']:>5} {r['n_pairs']:>6} "
                  f"{_f(r['registered'], 'd'):>4} {_f(r.get('placed_by_prior'), 'd'):>5} {_f(ate_pct, '.2f'):>6} "
                  f"{r['geometry']:>7.1f} {r['train']:>7.1f} {r['eval']:>7.1f} {r['total']:>7.1f} "
                  f"{_f(r['psnr'], '.2f'):>6} {_f(r['ssim'], '.3f'):>6}")
    for scene, rows in results.items():
        ref = rows.get(PEER)
        if ref and "error" not in ref:
            for k, r in rows.items():
                if r is ref or "error" in r:
                    continue
                dp = None if r["psnr"] is None or ref["psnr"] is None else r["psnr"] - ref["psnr"]
                print(f"{scene} {k}: geometry {ref['geometry'] / max(r['geometry'], 1e-9):.2f}x faster than (c), "
                      f"total {ref['total'] / max(r['total'], 1e-9):.2f}x, PSNR {_f(dp, '+.2f')} dB vs (c)")
        for k, m in misses(rows).items():
            print(f"{scene} {k} targets: " + ("all met" if not m else "MISSED: " + "; ".join(m)))
    for scene, rows in results.items():
        for k, r in rows.items():
            if "stages" in r:
                print(f"{scene} {k} stages: " + ", ".join(f"{s} {v:.1f}s" for s, v in r["stages"].items()
                                                          if v is not None))


def _setting(text: str) -> tuple[str, object]:
    key, eq, value = text.partition("=")
    if not eq or not key:
        raise ValueError(f"--set {text!r}: expected KEY=VALUE")
    try:
        return key, json.loads(value)
    except ValueError:
        return key, value


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--dataset", default=None, help="one scene (a short name or a dataset path; default fox)")
    ap.add_argument("--datasets", default=None,
                    help=f"scenes, comma-separated: short names ({', '.join(SCENES)}) or dataset paths")
    ap.add_argument("--max-size", type=int, default=512)
    ap.add_argument("--iterations", type=int, default=None, help="trainer iterations (default: the trainer's)")
    ap.add_argument("--out", type=Path, default=REPO / "out" / "bench_e2e")
    ap.add_argument("--only", default="a,kf,b,c")
    ap.add_argument("--json", type=Path, default=None, help="the rows by scene, rewritten after every scene")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a RunConfig setting for our rows, e.g. train.max_gaussians=20000 (train.* ones for the "
                         "peer's trainer too); repeatable")
    a = ap.parse_args(argv)
    try:
        settings = dict(_setting(x) for x in a.set)
    except ValueError as e:
        print(str(e), file=sys.stderr)
        return 2
    names = a.datasets.split(",") if a.datasets else [a.dataset or "fox"]
    try:
        scenes = [resolve_scene(n) for n in names]
    except FileNotFoundError as e:
        print(str(e), file=sys.stderr)
        return 2
    todo = set(a.only.split(","))
    if todo - set(ROWS):
        print(f"--only {a.only}: rows are {','.join(ROWS)}", file=sys.stderr)
        return 2
    configure_prefect(a.out / ".cache")
    from server.splat.cpu import warm_up

    # numba's kernels loaded (or compiled) before the first row, so the first scene's first row does not pay it
    print(f"trainer kernels ready in {warm_up():.1f} s (outside every row's time)", flush=True)
    results: dict[str, dict[str, dict]] = {}
    for sc in scenes:
        out = a.out if len(scenes) == 1 else a.out / sc.name
        results[sc.name] = run_scene(sc, out, todo, a.max_size, a.iterations, settings)
        print_table({sc.name: results[sc.name]}, a.max_size, settings)
        if a.json:
            a.json.write_text(json.dumps(results, indent=2, default=float))
    if len(scenes) > 1:
        print_table(results, a.max_size, settings)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
