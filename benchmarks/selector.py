"""Match Selector benchmark: bow (the chosen normalised reading, with and without the geometric check, and
the paper's literal reading) vs complete vs swin-5 on fox (posed: precision, neighbour recall, connectivity
against SIFT ground truth) and TUM fr3 office (counts and timing only), plus the per-frame cost split.

    .venv/bin/python benchmarks/selector.py            # ~2 min the first time (fox ground truth is cached)
    .venv/bin/python benchmarks/selector.py --sim MISSION --only-sim --eta-in 0.5,0.4   # a whole mission, variants

With ``--sim`` (a simulated flight: depth truth) the ground truth is computed over the union of the variants'
keyframes only, every ``--sim-stride``-th pixel (a 700-frame mission's full matrix would take an hour); the row
``frames`` is the keyframe share of the flight. ``--eta-in`` and ``--keep-inliers`` add variants of the default with
other admission settings (fewer keyframes the lower eta_in, the higher keep_inliers); ``--hold-share`` variants hold a
frame back while its depth and the last keyframe's (placed by the dataset's poses) still overlap that much.

Timings are CPU time of one thread (OpenCV pinned to one thread, ``time.thread_time``) on frames already in
memory, so a shared machine inflates them less than wall time; the script also prints speed ratios measured
side by side in this run.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from edge.database import Database  # noqa: E402
from edge.selector import FrameGeometry, MatchSelector, SelectorConfig  # noqa: E402
from edge.vocabulary import default_vocabulary  # noqa: E402
from shared.covisibility import evaluate_pairs, sift_covisibility  # noqa: E402
from shared.datasets import open_dataset  # noqa: E402
from shared.pairs import PairSet, strategy_pairs  # noqa: E402

CLOCK = time.thread_time  # CPU time of this thread: what one core spends, whatever else runs on the machine
VARIANTS = {
    "bow": SelectorConfig(),
    "bow-noverify": SelectorConfig(verify=False),
    "bow-literal": SelectorConfig(reading="literal"),
}


def run_selector(images: list[np.ndarray], names: list[str], cfg: SelectorConfig,
                 geometry: list[FrameGeometry] | None = None) -> MatchSelector:
    s = MatchSelector(cfg, clock=CLOCK)
    for k, (img, n) in enumerate(zip(images, names, strict=True)):
        s.add_frame(img, n, geometry[k] if geometry is not None else None)
    return s


def row(label: str, names: list[str], kf: list[str], pairs: list[tuple[int, int]], cov, ms: dict | None) -> str:
    n_kf, n_p = len(kf), len(pairs)
    out = f"  {label:<13} kf {n_kf:>3}/{len(names):<3} pairs {n_p:>4} (ordered {2 * n_p:>4})  per-kf {n_p / n_kf:5.2f}"
    if cov is not None:
        m = evaluate_pairs(kf, pairs, cov)
        out += (f"  precision {m['precision']:.3f}  nbr-recall {m['neighbour_recall']:.3f}  "
                f"connected {'yes' if m['connected'] else 'NO '}")
    else:
        out += f"  connected {'yes' if PairSet(kf, pairs).is_connected() else 'NO '}"
    if ms:
        out += "  ms/frame " + " ".join(f"{k} {ms[k]:.2f}" for k in ("fast", "brief", "bow", "verify", "total"))
    return out


def bench(label: str, ds, cov, max_size: int, repeats: int, truth=None, full: bool = True) -> None:  # noqa: ANN001
    """``truth(names) -> Covisibility`` (when given) makes the ground truth once the variants ran, over their
    keyframes; ``full``: also the complete and swin-5 graphs over every frame."""
    images = [ds.image(i, max_size) for i in range(len(ds))]
    geometry = None  # depth and the dataset's poses (a mission's: odometry), for hold_share
    if ds.has_depth and ds.has_poses:
        poses = ds.poses()
        geometry = [FrameGeometry(ds.camera(i, max_size), poses[i], ds.depth(i, max_size)) for i in range(len(ds))]
    h, w = images[0].shape[:2]
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"\n{label}: {len(ds)} frames at {w}x{h} (load average {load:.1f} on {os.cpu_count()} CPUs)")
    names = ds.names
    runs = []
    for v, cfg in VARIANTS.items():
        best = None
        for _ in range(repeats):  # the fastest of a few runs: contention only ever adds time
            s = run_selector(images, names, cfg, geometry)
            t = s.mean_timings_ms()
            best = t if best is None or t["total"] < best["total"] else best
        runs.append((v, s, best))
    if truth is not None:
        cov = truth(names if full else sorted({k for _, s, _ in runs for k in s.keyframes}, key=names.index))
    for v, s, best in runs:
        print(row(v, names, s.keyframes, s.pairs, cov, best) + f"  frames {100 * len(s.keyframes) / len(names):.0f}%")
    if full:
        for strategy in ("complete", "swin-5"):
            print(row(strategy, names, names, strategy_pairs(names, strategy).pairs, cov, None))


def ratios(ds, max_size: int) -> None:
    """Fast paths against their slow twins, timed side by side now."""
    from edge.features import FeatureExtractor

    voc = default_vocabulary()
    fe = FeatureExtractor()
    d = fe.extract(ds.image(0, max_size))[0].descriptors[:200]
    t0 = time.perf_counter()
    for _ in range(20):
        voc.words(d)
    t1 = time.perf_counter()
    voc.words_reference(d)
    t2 = time.perf_counter()
    fast, ref = (t1 - t0) / 20, t2 - t1
    print(f"\nBoW transform, 200 descriptors: vectorised {fast * 1e3:.2f} ms vs reference {ref * 1e3:.1f} ms "
          f"-> {ref / fast:.0f}x")
    vecs = [voc.transform(fe.extract(ds.image(i, max_size))[0].descriptors) for i in range(len(ds))]
    for copies in (1, 30):  # a long flight's keyframe database: the real vectors, repeated
        db = Database()
        for _ in range(copies):
            for v in vecs:
                db.add(v)
        t0 = time.perf_counter()
        for v in vecs:
            db.scores(v)
        t1 = time.perf_counter()
        for v in vecs:
            db.scores_reference(v)
        t2 = time.perf_counter()
        print(f"database query over {len(db)} entries: inverted index {(t1 - t0) / len(vecs) * 1e3:.2f} ms vs "
              f"brute force {(t2 - t1) / len(vecs) * 1e3:.2f} ms -> {(t2 - t1) / (t1 - t0):.1f}x")


def sim_bench(args: argparse.Namespace) -> int:
    """The selector variants on a simulated flight, against depth truth over their keyframes."""
    from shared.covisibility import depth_covisibility

    sim = open_dataset(args.sim)

    def truth(names: list[str]):  # noqa: ANN202
        sub = sim.subset([sim.index_of(n) for n in names])
        return depth_covisibility(sub, max_size=160, stride=args.sim_stride, cache_dir=args.cache)

    if args.sim_no_truth:
        bench(f"simulated flight {args.sim} (counts and connectivity only)", sim, None, args.max_size, 1, full=False)
        return 0
    bench(f"simulated flight {args.sim} (depth truth over the variants' keyframes, stride {args.sim_stride}: share "
          ">= 0.3)", sim, None, args.max_size, 1, truth, full=len(sim) <= 120)
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(REPO.parent / "shared" / "data"))
    ap.add_argument("--max-size", type=int, default=640)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--cache", default=str(REPO / "out" / "cache"), help="ground-truth cache folder")
    ap.add_argument("--sim", default=None, help="also a simulated flight (exploregs simulate --out DIR): depth truth")
    ap.add_argument("--sim-stride", type=int, default=4, help="pixel stride of the simulated flight's depth truth")
    ap.add_argument("--sim-no-truth", action="store_true", help="the simulated flight's counts and connectivity only")
    ap.add_argument("--only-sim", action="store_true", help="the simulated flight alone (no fox, TUM, ratios)")
    ap.add_argument("--fox-only", action="store_true", help="fox alone (no 20-frame subset, TUM, ratios)")
    ap.add_argument("--keep-inliers", default="", help="comma-separated keep_inliers values: variants of the default")
    ap.add_argument("--eta-in", default="", help="comma-separated eta_in values: variants of the default")
    ap.add_argument("--hold-share", default="", help="comma-separated hold_share values: variants of the default "
                    "(frames with depth and poses only)")
    args = ap.parse_args()
    for x in filter(None, args.eta_in.split(",")):
        VARIANTS[f"bow eta_in {x}"] = SelectorConfig(eta_in=float(x))
    for x in filter(None, args.hold_share.split(",")):
        VARIANTS[f"bow hold {x}"] = SelectorConfig(hold_share=float(x))
    for x in filter(None, args.keep_inliers.split(",")):
        VARIANTS[f"bow keep {x}"] = SelectorConfig(keep_inliers=int(x))
    cv2.setNumThreads(1)
    if args.only_sim:
        return sim_bench(args)
    data = Path(args.data)
    fox = open_dataset(data / "fox")
    cov = sift_covisibility(fox, cache_dir=args.cache)
    print(f"fox ground truth: SIFT at 512 px, Sampson <= 2 px, covisible >= 30 matches: "
          f"{int(np.triu(cov.covisible, 1).sum())} of {len(fox) * (len(fox) - 1) // 2} pairs")
    bench("fox", fox, cov, args.max_size, args.repeats)
    if args.fox_only:
        return 0
    bench("fox, first 20 frames (the paper's 20-image case)", fox.subset(list(range(20))), cov, args.max_size,
          1)
    tum = open_dataset(data / "tum_fr3_office_seq", "535.4,539.2,320.1,247.6")
    bench("tum_fr3_office_seq (no poses: counts and timing)", tum, None, args.max_size, args.repeats)
    if args.sim:
        sim_bench(args)
    ratios(tum, args.max_size)
    print("\npaper (20 images): complete 380 ordered pairs, swin 100, selector < 60")
    cfg = replace(SelectorConfig())
    print(f"defaults: tau {cfg.tau}, thr_in {cfg.thr_in}, eta_in {cfg.eta_in}, eta_pair {cfg.eta_pair}, "
          f"max_pairs {cfg.max_pairs}, verify {cfg.verify} (min_inliers {cfg.min_inliers})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
