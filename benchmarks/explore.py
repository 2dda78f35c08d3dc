"""Exploration benchmark: frontier explorer against a lawn-mower sweep of the same space, in one run.

Prints the camera's render rate (320x240, with and without D455-like noise), coverage against flight time for
the explorer and each sweep, planning time per replan (with its stages), and coverage per flight minute read
three ways: (a) at the same time budget (each sweep's flight time), (b) the time the explorer needs to reach
each sweep's final coverage, (c) literally, each whole flight's coverage / its minutes (this one rewards a
flight that stops early, so it is printed but not the target's reading). Targets (issue 6): >= 90 %
coverage, 0 collisions, replan p95 <= 100 ms, more coverage per flight minute than the sweep.

``--pairs P [P ...]`` instead flies ``--pairs-time`` seconds with the onboard Match Selector at each frame
period P and scores its pair graph against depth-reprojection covisibility (keyframes, pairs per keyframe,
precision, neighbour recall, connectivity, overlap of consecutive frames and keyframes).

    .venv/bin/python benchmarks/explore.py [--max-time 600] [--seed 0] [--sweep-spacing 2 3]
    .venv/bin/python benchmarks/explore.py --pairs 0.25 0.5 [--pairs-time 60]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from edge.sim.config import MissionConfig  # noqa: E402
from edge.sim.flight import run_mission  # noqa: E402


def at(curve: np.ndarray, t: float) -> float:
    """Coverage reached by time ``t`` (the curve is a step function: coverage only grows at frames)."""
    if len(curve) == 0 or t < curve[0, 0]:
        return 0.0
    return float(curve[np.searchsorted(curve[:, 0], t, side="right") - 1, 1])


def time_to(curve: np.ndarray, cov: float) -> float | None:
    """First flight time at which ``curve`` reaches ``cov`` (None if never)."""
    hit = np.nonzero(curve[:, 1] >= cov - 1e-12)[0] if len(curve) else []
    return float(curve[hit[0], 0]) if len(hit) else None


def render_rate(world: str, n: int = 30) -> dict[str, float]:
    """Frames per second of the ray-cast RGB-D camera at its default 320x240, without and with depth noise."""
    from edge.sim.camera import CameraConfig, RGBDCamera, vehicle_camera_pose
    from edge.sim.world import load_world

    w = load_world(world)
    out = {}
    for noise in (False, True):
        cam = RGBDCamera(w, CameraConfig(noise=noise))
        cam.render(vehicle_camera_pose([0.0, 0.0, 1.5], 0.0))  # warm-up
        t = time.perf_counter()
        for k in range(n):
            cam.render(vehicle_camera_pose([0.3 * (k % 5), -2.0, 1.5], 0.4 * k))
        out["noise" if noise else "clean"] = n / (time.perf_counter() - t)
    return out


def _overlap(frames: tuple[list, list, list], a: int, b: int) -> float:
    """Depth-reprojection overlap of frames ``a`` and ``b`` (the stricter direction)."""
    from shared.covisibility import depth_share

    deps, cams, poses = frames
    return min(depth_share(deps[a], cams[a], poses[a], deps[b], cams[b], poses[b]),
               depth_share(deps[b], cams[b], poses[b], deps[a], cams[a], poses[a]))


def pairs_check(args: argparse.Namespace) -> int:
    """Selector flights at several frame periods, scored against depth covisibility."""
    from shared.covisibility import depth_covisibility, evaluate_pairs
    from shared.datasets import read_transforms
    from shared.pairs import PairSet

    print(f"world {args.world}, seed {args.seed}, {args.pairs_time:g} s flights with the online Match Selector")
    print(f"  {'period s':>8}{'frames':>7}{'keyfr.':>7}{'kf %':>6}{'pairs':>6}{'p/kf':>6}{'prec.':>7}{'recall':>7}"
          f"{'conn.':>6}{'ov. frames':>11}{'ov. keyfr.':>11}{'wall s':>7}")
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for period in args.pairs:
            d = Path(tmp) / f"p{period:g}"
            t0 = time.perf_counter()
            res = run_mission(MissionConfig(world=args.world, max_time=args.pairs_time, seed=args.seed,
                                            frame_period=period), d, progress=False)
            wall = time.perf_counter() - t0
            ds, ps = read_transforms(d), PairSet.load(d)
            n = len(ds)
            cams = [ds.camera(i, 160) for i in range(n)]
            deps = [ds.depth(i, 160) for i in range(n)]
            poses = ds.poses()

            kidx = [ds.names.index(k) for k in ps.keyframes]
            frames = (deps, cams, poses)
            ov_f = float(np.median([_overlap(frames, i, i + 1) for i in range(n - 1)]))
            ov_k = float(np.median([_overlap(frames, a, b) for a, b in zip(kidx, kidx[1:], strict=False)])) \
                if len(kidx) > 1 else float("nan")
            ev = evaluate_pairs(ps.keyframes, ps.pairs, depth_covisibility(ds, progress=False))
            print(f"  {period:8.2f}{n:7d}{len(kidx):7d}{len(kidx) / n:6.0%}{ev['pairs']:6d}"
                  f"{ev['pairs_per_keyframe']:6.2f}{ev['precision']:7.3f}{ev['neighbour_recall']:7.3f}"
                  f"{'yes' if ev['connected'] else 'NO':>6}{ov_f:11.2f}{ov_k:11.2f}{wall:7.0f}")
            out[f"{period:g}"] = {**ev, "frames": n, "overlap_frames": ov_f, "overlap_keyframes": ov_k,
                                  "coverage": res.summary["coverage"], "wall_s": wall}
    print("  (overlap: median depth-reprojection share, the stricter direction, of neighbouring frames/keyframes)")
    if args.json:
        args.json.write_text(json.dumps(out, indent=2))
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--world", default="warehouse")
    ap.add_argument("--max-time", type=float, default=600.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--sweep-spacing", type=float, nargs="+", default=[2.0, 3.0])
    ap.add_argument("--pairs", type=float, nargs="+", help="frame periods for the selector check (see above)")
    ap.add_argument("--pairs-time", type=float, default=60.0)
    ap.add_argument("--json", type=Path, help="also write the numbers here")
    args = ap.parse_args(argv)
    if args.pairs:
        return pairs_check(args)

    rate = render_rate(args.world)
    print(f"render 320x240: {rate['clean']:.1f} frames/s, {rate['noise']:.1f} frames/s with D455-like depth noise "
          f"(target >= 20)")

    runs = {}
    t0 = time.perf_counter()
    ex = run_mission(MissionConfig(world=args.world, max_time=args.max_time, seed=args.seed, selector=False),
                     None, progress=True)
    runs["explore"] = ex
    wall_ex = time.perf_counter() - t0
    for sp in args.sweep_spacing:
        runs[f"sweep {sp:g} m"] = run_mission(
            MissionConfig(world=args.world, max_time=args.max_time, seed=args.seed, selector=False, mode="sweep",
                          sweep_spacing=sp), None, progress=True)
    wall_all = time.perf_counter() - t0

    curves = {k: np.array(r.coverage_curve) for k, r in runs.items()}
    print(f"\nworld {args.world}, seed {args.seed}, max {args.max_time:g} s; simulated flights, wall {wall_all:.0f} s "
          f"(explorer {wall_ex:.0f} s)")
    print("\ncoverage against flight time (from take-off)")
    times = [15, 30, 60, 90, 120, 180, 240, 300, 400, 500, 600]
    print("  t [s]  " + "".join(f"{k:>14}" for k in runs))
    for t in times:
        if t > args.max_time:
            break
        print(f"  {t:5d}  " + "".join(f"{at(curves[k], t):14.3f}" for k in runs))

    print("\nper flight")
    print(f"  {'':14}{'coverage':>9}{'flight s':>9}{'path m':>8}{'frames':>7}{'coll.':>6}{'cov/min':>8}"
          f"{'t90 s':>7}  ended")
    out: dict = {"render_fps": rate}
    for k, r in runs.items():
        s = r.summary
        t90 = time_to(curves[k], 0.9)
        print(f"  {k:14}{s['coverage']:9.3f}{s['flight_time_s']:9.1f}{s['path_length_m']:8.1f}{s['n_frames']:7d}"
              f"{s['collisions']:6d}{s['coverage_per_min']:8.3f}{t90 if t90 is not None else float('nan'):7.1f}"
              f"  {s['ended']}")
        out[k] = {key: s[key] for key in ("coverage", "flight_time_s", "path_length_m", "n_frames", "collisions",
                                          "coverage_per_min", "replan_ms_p95", "ended")}
        out[k]["t90_s"] = t90
        if s.get("collision_reports"):
            print(f"  {'':14}collisions: {s['collision_reports']}")

    print("\ncoverage per flight minute against each sweep")
    wins = []
    e_curve = curves["explore"]
    for k in [k for k in runs if k != "explore"]:
        T = runs[k].summary["flight_time_s"]
        c_sw = runs[k].summary["coverage"]
        e = at(e_curve, T)
        ratio = e / max(c_sw, 1e-9)
        t_e = time_to(e_curve, c_sw)
        grid = np.arange(5.0, T + 1e-9, 5.0)
        ahead = float(np.mean([at(e_curve, t) >= at(curves[k], t) for t in grid])) if len(grid) else 1.0
        wins.append(ratio > 1.0)
        print(f"  {k}: (a) same budget {T:.0f} s: explorer {e:.3f} ({e / (T / 60):.3f}/min) vs sweep {c_sw:.3f} "
              f"({c_sw / (T / 60):.3f}/min), ratio {ratio:.2f}")
        if t_e is not None:
            print(f"  {'':{len(k) + 2}}(b) explorer reaches the sweep's {c_sw:.3f} at {t_e:.0f} s: "
                  f"{T / max(t_e, 1e-9):.2f}x faster")
        print(f"  {'':{len(k) + 2}}explorer at or ahead of the sweep at {ahead:.0%} of 5 s marks up to {T:.0f} s")
        print(f"  {'':{len(k) + 2}}(c) whole flights: explorer {ex.summary['coverage_per_min']:.3f}/min "
              f"({ex.summary['flight_time_s']:.0f} s) vs sweep {runs[k].summary['coverage_per_min']:.3f}/min")
        out[k].update(explorer_at_same_time=e, explorer_time_to_sweep_coverage=t_e, explorer_ahead_share=ahead)

    pl = ex.summary
    ms = np.array(pl.get("replan_ms_all", []))
    print("\nexplorer replanning")
    print(f"  replans {pl['n_replans']}, mean {pl['replan_ms_mean']:.1f} ms, p95 {pl['replan_ms_p95']:.1f} ms")
    if "replan_stage_ms" in pl:
        print("  stage means [ms]: " + ", ".join(f"{k} {v:.1f}" for k, v in pl["replan_stage_ms"].items()))
    if len(ms):
        print(f"  p50 {np.percentile(ms, 50):.1f} ms, max {ms.max():.1f} ms")

    print("\ntargets")
    print(f"  coverage >= 0.90:             {pl['coverage']:.3f}  {'met' if pl['coverage'] >= 0.9 else 'MISSED'}")
    print(f"  collisions == 0:              {pl['collisions']}  {'met' if pl['collisions'] == 0 else 'MISSED'}")
    print(f"  replan p95 <= 100 ms:         {pl['replan_ms_p95']:.1f}  "
          f"{'met' if pl['replan_ms_p95'] <= 100 else 'MISSED'} (shared 2-core machine)")
    print(f"  more coverage/min than sweep: {'met' if wins and all(wins) else 'MISSED'} (reading (a), every sweep)")
    print(f"  render >= 20 frames/s:        {rate['clean']:.1f}  {'met' if rate['clean'] >= 20 else 'MISSED'}")
    if args.json:
        args.json.write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
