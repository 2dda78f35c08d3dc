"""Exploration benchmark: frontier explorer against a lawn-mower sweep of the same space, in one run.

Prints coverage against flight time for both, planning time per replan (with its stages), and coverage per
flight minute, (a) over the sweep's own flight time (the same time budget for both) and (b) over each whole
flight. Targets (issue 6): >= 90 % coverage, 0 collisions, replan p95 <= 100 ms, more coverage per flight
minute than the sweep.

    .venv/bin/python benchmarks/explore.py [--max-time 600] [--seed 0] [--sweep-spacing 3]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from edge.mission import MissionConfig, run_mission  # noqa: E402


def at(curve: np.ndarray, t: float) -> float:
    return float(np.interp(t, curve[:, 0], curve[:, 1])) if len(curve) else 0.0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--world", default="warehouse")
    ap.add_argument("--max-time", type=float, default=600.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--sweep-spacing", type=float, nargs="+", default=[3.0])
    ap.add_argument("--json", type=Path, help="also write the numbers here")
    args = ap.parse_args(argv)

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
    print("\ncoverage against flight time")
    times = [30, 60, 90, 120, 180, 240, 300, 400, 500, 600]
    print("  t [s]  " + "".join(f"{k:>14}" for k in runs))
    for t in times:
        if t > args.max_time:
            break
        print(f"  {t:5d}  " + "".join(f"{at(curves[k], t):14.3f}" for k in runs))

    print("\nper flight")
    print(f"  {'':14}{'coverage':>9}{'flight s':>9}{'path m':>8}{'frames':>7}{'coll.':>6}{'cov/min':>8}"
          f"{'t90 s':>7}")
    out = {}
    for k, r in runs.items():
        s = r.summary
        c = curves[k]
        t90 = next((t for t, v in c if v >= 0.9), None)
        print(f"  {k:14}{s['coverage']:9.3f}{s['flight_time_s']:9.1f}{s['path_length_m']:8.1f}{s['n_frames']:7d}"
              f"{s['collisions']:6d}{s['coverage_per_min']:8.3f}{t90 if t90 is not None else float('nan'):7.1f}")
        out[k] = {key: s[key] for key in ("coverage", "flight_time_s", "path_length_m", "n_frames", "collisions",
                                          "coverage_per_min", "replan_ms_p95", "ended")}
        out[k]["t90_s"] = t90
        if s.get("collision_reports"):
            print(f"  {'':14}collisions: {s['collision_reports']}")

    print("\nsame time budget (each sweep's flight time)")
    sweeps = [k for k in runs if k != "explore"]
    wins = []
    for k in sweeps:
        T = runs[k].summary["flight_time_s"]
        e, s = at(curves["explore"], T), at(curves[k], T)
        ratio = e / max(s, 1e-9)
        wins.append(ratio > 1.0)
        print(f"  {k}: {T:.0f} s -> explorer {e:.3f} ({e / (T / 60):.3f}/min) vs sweep {s:.3f} ({s / (T / 60):.3f}/min)"
              f": ratio {ratio:.2f}")
        out[k]["explorer_at_same_time"] = e

    pl = ex.summary
    ms = np.array(runs["explore"].summary.get("replan_ms_all", [])) if "replan_ms_all" in pl else None
    print("\nexplorer replanning")
    print(f"  replans {pl['n_replans']}, mean {pl['replan_ms_mean']:.1f} ms, p95 {pl['replan_ms_p95']:.1f} ms")
    if "replan_stage_ms" in pl:
        print("  stage means [ms]: " + ", ".join(f"{k} {v:.1f}" for k, v in pl["replan_stage_ms"].items()))
    if ms is not None and len(ms):
        print(f"  p50 {np.percentile(ms, 50):.1f} ms, max {ms.max():.1f} ms")

    print("\ntargets")
    print(f"  coverage >= 0.90:             {pl['coverage']:.3f}  {'met' if pl['coverage'] >= 0.9 else 'MISSED'}")
    print(f"  collisions == 0:              {pl['collisions']}  {'met' if pl['collisions'] == 0 else 'MISSED'}")
    print(f"  replan p95 <= 100 ms:         {pl['replan_ms_p95']:.1f}  "
          f"{'met' if pl['replan_ms_p95'] <= 100 else 'MISSED'} (contended 2-core machine)")
    print(f"  more coverage/min than sweep: {'met' if all(wins) else 'MISSED'} (same time budget)")
    if args.json:
        args.json.write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
