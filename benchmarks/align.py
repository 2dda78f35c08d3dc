"""Scene-geometry benchmark on fox: our two routes against pycolmap run the classic way (exhaustive matching +
incremental mapping, COLMAP's default SIFT), all in one run so the times compare (this machine is shared).

    .venv/bin/python benchmarks/align.py [--sizes 20,40,67] [--pointmaps-max 40] [--json out.json]

For N = 20, 40, 67 (the first N frames) and every 10th frame (7 frames, low overlap) it prints time split into
features / matching / geometry (mapping, or pointmaps + Eq. 10) / dense (stereo + fusion), registered views,
ATE (share of the GT camera-centre bbox diagonal) and the number of pairs. Ours uses the selector's pairs when
the edge selector is importable (keyframes only: fewer views), and a sliding window of 5 over all N frames.
Every total includes loading the images (undistorted, at --max-size). "cpu s" is the process's CPU time (all its
threads): on a shared machine it moves far less than wall time. The end states each target, met or not.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.priors import with_noisy_odometry  # noqa: E402
from server.align.api import AlignConfig, align_dataset  # noqa: E402
from server.align.sfm import run_sfm  # noqa: E402
from server.views import load_views  # noqa: E402
from shared.datasets import open_dataset  # noqa: E402
from shared.errors import InputError  # noqa: E402
from shared.metrics import ate  # noqa: E402
from shared.pairs import PairSet, strategy_pairs  # noqa: E402

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "fox"


def peer(ds, names: list[str], max_size: int) -> dict:  # noqa: ANN001
    t0, c0 = time.perf_counter(), time.process_time()  # the image load counts for the peer as for ours
    views = load_views(ds, names, max_size, progress=False)
    r = run_sfm(views, None, "incremental", progress=False, max_features=8192, first_octave=-1, repeatable=False)
    total, cpu = time.perf_counter() - t0, time.process_time() - c0
    gt = np.stack([v.c2w_gt for v in views])
    reg = r.registered
    a = ate(r.c2w[reg], gt[reg])["ate"] if reg.sum() >= 3 else float("nan")
    n = len(names)
    return {"method": "peer exhaustive+incremental", "n": n, "features": r.seconds["features"],
            "matching": r.seconds["matching"], "geometry": r.seconds["mapping"], "dense": 0.0, "total": total,
            "cpu": cpu, "registered": int(reg.sum()), "views": n, "ate": a, "pairs": n * (n - 1) // 2}


def ours(ds, pairs: PairSet, route: str, poses: str, max_size: int, label: str) -> dict | None:  # noqa: ANN001
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        if poses == "prior" and not ds.has_ground_truth:  # a posed photo set: its noisy poses stand in for odometry
            ds = with_noisy_odometry(ds, AlignConfig())
        r = align_dataset(ds, pairs, AlignConfig(route=route, backend="stereo", poses=poses, max_size=max_size),
                          progress=False)
    except InputError as e:
        print(f"{label:<34} {len(pairs.keyframes):>3} failed: {e}", flush=True)
        return None
    total, cpu = time.perf_counter() - t0, time.process_time() - c0
    s, d = r.stats, r.stats["seconds_detail"]
    if route == "sfm":
        feat, match, geom, dense = d["features"], d["matching"], d["mapping"], d["dense"] + d["fusion"]
    else:  # pointmaps: SIFT + two-view geometry + SGBM are all inside the per-pair inference
        feat, match, geom, dense = 0.0, 0.0, d["pointmaps"] + d["align"], d["fusion"]
    row = {"method": label, "n": len(pairs.keyframes), "features": feat, "matching": match, "geometry": geom,
           "dense": dense, "total": total, "cpu": cpu, "registered": s["n_registered"], "views": s["n_views"],
           "ate": s["ate"] if s["ate"] is not None else float("nan"), "pairs": s["n_pairs"]}
    if "prior_metrics" in s and s["prior_metrics"]["ate"] is not None:
        row["prior_ate"] = s["prior_metrics"]["ate"]
    return row


def selector_pairs(ds, max_size: int) -> PairSet | None:  # noqa: ANN001
    try:
        from edge.select import select_pairs
    except ImportError:
        return None
    return select_pairs(ds, "bow", max_size, progress=False)


def fmt(r: dict) -> str:
    a = r["ate"]
    ate_s = "   n/a" if a is None or (isinstance(a, float) and math.isnan(a)) else f"{100 * a:6.3f}%"
    extra = f"  (priors alone {100 * r['prior_ate']:.3f}%)" if "prior_ate" in r else ""
    return (f"{r['method']:<34} {r['n']:>3} {r['features']:7.2f} {r['matching']:7.2f} {r['geometry']:7.2f} "
            f"{r['dense']:6.2f} {r['total']:7.2f} {r['total'] - r['matching']:8.2f} {r['cpu']:7.2f} "
            f"{r['registered']:>3}/{r['views']:<3} {ate_s} {r['pairs']:>5}{extra}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(DATA))
    ap.add_argument("--sizes", default="20,40,67")
    ap.add_argument("--max-size", type=int, default=512)
    ap.add_argument("--pointmaps-max", type=int, default=40, help="run the pointmaps route up to this N")
    ap.add_argument("--json", help="also write the rows here")
    args = ap.parse_args()
    ds_all = open_dataset(args.data)
    head = (f"{'method':<34} {'N':>3} {'feat s':>7} {'match s':>7} {'geom s':>7} {'dense':>6} {'total':>7} "
            f"{'no-match':>8} {'cpu s':>7} {'reg':>7} {'ATE':>7} {'pairs':>5}")
    print(head)
    rows = []

    def emit(r: dict | None, frames: int) -> None:
        if r is None:
            return
        r["frames"] = frames
        rows.append(r)
        print(fmt(r), flush=True)

    for n in [int(x) for x in args.sizes.split(",")]:
        ds = ds_all.subset(list(range(min(n, len(ds_all)))))
        names = ds.names
        emit(peer(ds, names, args.max_size), n)
        emit(ours(ds, strategy_pairs(names, "swin-5"), "sfm", "none", args.max_size,
                  "ours sfm, swin-5"), n)
        sel = selector_pairs(ds, args.max_size)
        if sel is not None:
            emit(ours(ds, sel, "sfm", "none", args.max_size, "ours sfm, selector pairs"), n)
        if n <= args.pointmaps_max:
            emit(ours(ds, strategy_pairs(names, "swin-5"), "pointmaps", "none",
                      args.max_size, "ours pointmaps (stereo), swin-5"), n)
        if sel is not None:
            emit(ours(ds, sel, "pointmaps", "none", args.max_size, "ours pointmaps (stereo), selector"), n)
    ds = ds_all.subset(list(range(0, len(ds_all), 10)))
    names = ds.names
    ps = strategy_pairs(names, "swin-5")
    print(f"-- every 10th frame ({len(names)} frames, low overlap)")
    emit(peer(ds, names, args.max_size), 0)
    for route in ("sfm", "pointmaps"):
        for poses in ("none", "prior"):
            emit(ours(ds, ps, route, poses, args.max_size, f"ours {route}, poses {poses}"), 0)
    print("-- ratios (same run)")
    by = {}
    for r in rows:
        if r["frames"]:
            by.setdefault(r["method"], {})[r["frames"]] = r
    pe = by.get("peer exhaustive+incremental", {})
    for m, rs in by.items():
        ns = sorted(k for k in rs if k in pe and k >= 20)
        for k in ns:
            if m.startswith("ours"):
                nm = (rs[k]["total"] - rs[k]["matching"]) / (pe[k]["total"] - pe[k]["matching"])
                print(f"{m:<34} N={k:>2}: total/peer total {rs[k]['total'] / pe[k]['total']:.2f}, "
                      f"no-match/peer no-match {nm:.2f}, cpu/peer cpu {rs[k]['cpu'] / pe[k]['cpu']:.2f}")
        big = [k for k in sorted(rs) if k >= 20]
        if len(big) >= 2:
            a, b = big[0], big[-1]
            ga = math.log(rs[b]["total"] / rs[a]["total"]) / math.log(b / a)
            mt = [rs[k]["matching"] for k in (a, b)]
            gm = math.log(mt[1] / mt[0]) / math.log(b / a) if min(mt) > 0 else float("nan")
            print(f"{m:<34} growth exponent frames {a}->{b}: total {ga:.2f}, matching {gm:.2f}")
    print("-- targets")
    big = max((k for k in pe), default=0)
    for m in ("ours sfm, selector pairs", "ours sfm, swin-5"):
        r = by.get(m, {}).get(big)
        if r and big in pe:
            ratio, rc = r["total"] / pe[big]["total"], r["cpu"] / pe[big]["cpu"]
            ok = max(ratio, rc) <= 1 / 3 and r["ate"] <= 0.003 and r["registered"] == r["views"]
            print(f"{m}, N={big}: time {ratio:.2f} x peer wall, {rc:.2f} x peer cpu (<= 0.33), ATE "
                  f"{100 * r['ate']:.3f}% (<= 0.3%), {r['registered']}/{r['views']} registered: "
                  f"{'met' if ok else 'NOT met'}")
    for m in ("ours sfm, swin-5", "peer exhaustive+incremental"):
        rs = by.get(m, {})
        ks = [k for k in sorted(rs) if k >= 20]
        if len(ks) >= 2:
            a, b = ks[0], ks[-1]
            gp = math.log(rs[b]["pairs"] / rs[a]["pairs"]) / math.log(b / a)
            gt = math.log(rs[b]["total"] / rs[a]["total"]) / math.log(b / a)
            gc = math.log(rs[b]["cpu"] / rs[a]["cpu"]) / math.log(b / a)
            gm = (math.log(rs[b]["matching"] / rs[a]["matching"]) / math.log(b / a)
                  if min(rs[a]["matching"], rs[b]["matching"]) > 0 else float("nan"))
            print(f"{m}: growth exponent {a}->{b} frames: pairs {gp:.2f}, wall {gt:.2f}, cpu {gc:.2f}, matching "
                  f"{gm:.2f} (1 linear, 2 quadratic)")
    for r in rows:
        if r["frames"] == 0 and "prior_ate" in r:
            ok = r["registered"] == r["views"] == 7 and r["ate"] <= 0.01
            print(f"{r['method']}, every 10th frame: {r['registered']}/{r['views']} registered, ATE "
                  f"{100 * r['ate']:.3f}% (<= 1%; priors alone {100 * r['prior_ate']:.3f}%): "
                  f"{'met' if ok else 'NOT met'}")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
