"""Whole missions (issue 15): full exploration flights simulated once, then the batch pipeline on each, as a user
would run it (``exploregs run MISSION``'s defaults, local engine so Prefect's start-up does not blur the stages).

    .venv/bin/python benchmarks/mission.py [--cache /work/cache/missions] [--out out/bench_mission]
        [--missions warehouse:0,warehouse:1,mirrored:0] [--set train.max_gaussians=200000 ...] [--json FILE]
        [--budgets 50000,200000,500000] [--variant 'train.iterations=800;train.lr_scale=2.5' ...]
        [--reuse DIR] [--true-poses]

Missions are ``WORLD:SEED``: ``warehouse`` (the vendored AWS small warehouse, with its roof) and ``mirrored``
(``mirrored_small_warehouse.world``: the same building with its shelves and clutter mirrored across the x axis, a
different layout to explore; the package's no-roof world flies the same path as ``warehouse``), each explored
to the end (``exploregs simulate --world W --seed S``, at most 600 s of flight). A simulated mission is cached under
``--cache`` (outside git) and simulated only when missing. Its pairs.json is the onboard Match Selector's; when the
selector's defaults have changed since it was recorded, the same selector is re-run over the recorded frames (what
the drone would now send) and the onboard file kept as ``pairs.onboard.json`` (said in the output).

Each run is a child process (so its peak memory is its own, ``ru_maxrss``); printed per mission: flight time,
frames, keyframes (share of frames), pairs, views registered + placed by their prior of all frames, seconds per
stage, total (and its ratio to the flight time), pointmaps' s per pair and pairs per flight-second, peak memory,
held-out PSNR / SSIM. Targets on 2 cores: every view posed, total <= 2x flight, PSNR >= 24 dB, peak <= 8 GB.

``--budgets`` / ``--variant``: then the train stage alone on each mission's run folder (or, with ``--reuse DIR``,
on ``DIR/NAME`` without running the pipeline), one child per Gaussian budget or settings variant: iterations,
learning-rate factor, Gaussians, train s, peak memory, held-out PSNR / SSIM and the PSNR of 24 training views
(under- or over-fitting); ``--true-poses`` adds each variant on the simulator's true poses. A variant that refines
the training cameras (``refine_cameras=true``) also prints both PSNRs at the alignment's poses, how far the cameras
moved and their centres' error against the simulator's truth before and after.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

WORLDS = {"warehouse": "warehouse",
          "mirrored": str(REPO / "edge" / "data" / "warehouse" / "worlds" / "mirrored_small_warehouse.world")}


def mission_dir(cache: Path, spec: str) -> Path:
    world, seed = spec.split(":")
    return cache / f"{world}_s{seed}"


def simulate(cache: Path, spec: str) -> Path:
    """The cached mission of ``spec`` (``WORLD:SEED``), simulated first when missing."""
    world, seed = spec.split(":")
    if world not in WORLDS:
        raise SystemExit(f"unknown world {world!r} (one of {', '.join(WORLDS)})")
    out = mission_dir(cache, spec)
    if (out / "mission.json").is_file():
        return out
    print(f"simulating {spec} -> {out} (minutes on 2 cores)", file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "exploregs", "simulate", "--world", WORLDS[world], "--seed", seed, "--out",
                    str(out), "--quiet"], check=True, cwd=REPO)
    print(f"simulated {spec} in {time.perf_counter() - t0:.0f} s wall", file=sys.stderr, flush=True)
    return out


def current_selection(mission: Path) -> str:
    """Make sure the mission's pairs.json is what today's Match Selector defaults send; returns where it came from."""
    from edge.select import select_pairs
    from shared.datasets import open_dataset
    from shared.pairs import bridge_components
    from shared.selection import SelectorConfig

    cfg = asdict(SelectorConfig())
    pj = json.loads((mission / "pairs.json").read_text())
    # a setting the record lacks was added since: it ran with the value that was the behaviour before
    before = {"keep_inliers": 0, "hold_share": 0.0}
    if all(pj.get("params", {}).get(k, before.get(k, v)) == v for k, v in cfg.items()):
        return "onboard selector"
    onboard = mission / "pairs.onboard.json"
    if not onboard.is_file():
        onboard.write_text(json.dumps(pj))
    ds = open_dataset(mission)
    ps = select_pairs(ds, "bow", 640, SelectorConfig(), progress=False)
    bridge_components(ps).save(mission / "pairs.json")
    return "selector re-run on the recorded frames (today's defaults)"


def one(dataset: str, out: str, sets: list[str]) -> int:
    """Child: one run with ``exploregs run``'s defaults (plus ``sets``); prints a JSON line."""
    from shared.runtime import passive_openmp

    passive_openmp()
    from flows.env import configure_prefect
    from flows.local import run_local
    from server.config import RunConfig
    from shared.config import override

    configure_prefect(Path(out) / ".cache")
    cfg = override(RunConfig(dataset=dataset, engine="local"), _changes(sets))
    s = run_local(cfg, out)
    pm = json.loads((Path(out) / "align.json").read_text()) if (Path(out) / "align.json").is_file() else {}
    s["peak_gb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
    s["n_views_aligned"] = pm.get("n_views")
    print("RESULT " + json.dumps(s, default=str))
    return 0


def _changes(sets: list[str]) -> dict:
    changes = {}
    for s in sets:
        k, v = s.split("=", 1)
        changes[k] = json.loads(v) if v[:1].isdigit() or v in ("true", "false", "null") else v
    return changes


def train_one(dataset: str, run_dir: str, out: str, sets: list[str]) -> int:
    """Child: the train stage alone on a finished run's alignment (``run_dir``), with ``exploregs run``'s train
    defaults plus ``sets`` (``train.PATH=VALUE``); scores the held-out views and, to tell under-fitting from
    over-fitting, 24 training views spread over the flight; prints a JSON line."""
    from shared.runtime import passive_openmp

    passive_openmp()
    import torch

    from server.splat.api import evaluate, prepare_scene, refined_train_views, schedule, train
    from server.splat.config import TrainConfig
    from server.splat.evaluate import evaluate_views
    from shared.config import override
    from shared.datasets import open_dataset

    changes = {k.removeprefix("train."): v for k, v in _changes(sets).items()}
    cfg = override(TrainConfig(), changes)
    scene = prepare_scene(open_dataset(dataset), Path(run_dir), cfg)
    n_it, budget, rate = schedule(cfg, len(scene.train_views), sum(v.width * v.height for v in scene.train_views))
    outcome = train(scene, cfg, progress=False)
    t0 = time.perf_counter()
    ev = evaluate(scene, outcome, Path(out), cfg, progress=False)
    t_eval = time.perf_counter() - t0
    step = max(1, len(scene.train_views) // 24)
    refined = refined_train_views(scene, outcome)
    bg = torch.tensor(cfg.background, dtype=torch.float32)

    def score(views: list, name: str) -> dict:
        return evaluate_views(outcome.gaussians, views, Path(out) / name, [False] * len(views), 0, bg, outcome.backend)

    tr = score(refined[step // 2::step][:24], "train_views")
    cams = {}
    if outcome.curves.get("camera_deltas") is not None:  # the views at the alignment's poses; how far cameras moved
        cams = {"psnr_aligned_poses": score(scene.test_views, "test_aligned_poses")["psnr"],
                "train_psnr_aligned_poses": score(scene.train_views[step // 2::step][:24], "train_aligned")["psnr"],
                **camera_motion(open_dataset(dataset), scene.train_views, refined)}
    s = {"psnr": ev["psnr"], "ssim": ev["ssim"], "train_psnr": tr["psnr"], **cams, "iterations": n_it, "budget": budget,
         "rate": rate, "gaussians": len(outcome.gaussians), "initial_gaussians": outcome.initial_gaussians,
         "train_views": len(scene.train_views), "train_s": outcome.seconds, "it_per_s": outcome.it_per_s,
         "eval_s": t_eval, "peak_gb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20,
         "per_view": ev["per_view"]}
    print("RESULT " + json.dumps(s, default=str))
    return 0


def camera_motion(dataset, before: list, after: list) -> dict:
    """How far training moved the training cameras (median centre shift, median rotation, the mean shift: a drift of
    the whole frame) and their centres' error against the simulator's truth before and after (median, after a
    Sim(3) fit of the truth to each)."""
    from server.splat.evaluate import sim3_gt_to_est

    b = np.stack([v.c2w.numpy() for v in before])
    a = np.stack([v.c2w.numpy() for v in after])
    shift = a[:, :3, 3] - b[:, :3, 3]
    rel = np.einsum("nji,njk->nik", b[:, :3, :3], a[:, :3, :3])
    ang = np.degrees(np.arccos(np.clip((np.trace(rel, axis1=1, axis2=2) - 1) / 2, -1, 1)))
    out = {"cam_shift_median": float(np.median(np.linalg.norm(shift, axis=1))),
           "cam_rot_median_deg": float(np.median(ang)), "cam_drift": float(np.linalg.norm(shift.mean(0)))}
    if dataset.has_poses:
        gt = dataset.true_poses()[[v.index for v in before]]
        for k, est in (("before", b), ("after", a)):
            sc, r, t = sim3_gt_to_est(est, gt)
            err = np.linalg.norm(sc * gt[:, :3, 3] @ r.T + t - est[:, :3, 3], axis=1) / sc
            out[f"cam_error_median_{k}"] = float(np.median(err))
    return out


def true_pose_alignment(mission: Path, run_dir: Path, out: Path) -> Path:
    """``run_dir``'s alignment with the simulator's true poses in place of the estimated ones and the cloud fused
    again from the depth maps with them (the run's fusion settings): what training gets with no pose error."""
    from server.align.fusion import clean_cloud
    from server.config import RunConfig
    from shared.config import read_config
    from shared.datasets import open_dataset, write_points_ply

    if (out / "points.ply").is_file():
        return out
    out.mkdir(parents=True, exist_ok=True)
    fusion = read_config(run_dir / "config.json", RunConfig).align.fusion
    ds = open_dataset(mission)
    truth = {f["file_path"]: f["transform_matrix"] for f in
             json.loads((mission / "ground_truth.json").read_text())["frames"]}
    tj = json.loads((run_dir / "transforms.json").read_text())
    for f in tj["frames"]:
        f["transform_matrix"] = truth[f["file_path"]]
    (out / "transforms.json").write_text(json.dumps(tj))
    if (run_dir / "align.json").is_file():
        (out / "align.json").write_text((run_dir / "align.json").read_text())
    pts, cols = [], []
    for i in range(len(ds)):
        d = ds.depth(i)[::fusion.stride, ::fusion.stride]
        img = ds.image(i, undistort=True)[::fusion.stride, ::fusion.stride]
        cam = ds.camera(i)
        v, u = np.nonzero(d > 0)
        z = d[v, u]
        x = ((u * fusion.stride + 0.5 * fusion.stride - cam.cx) / cam.fx) * z
        y = ((v * fusion.stride + 0.5 * fusion.stride - cam.cy) / cam.fy) * z
        c2w = ds.true_pose(i)
        pts.append(np.c_[x, y, z] @ c2w[:3, :3].T + c2w[:3, 3])
        cols.append(img[v, u])
    p, c, conf = clean_cloud(np.vstack(pts), np.vstack(cols), np.ones(sum(map(len, pts))), fusion.voxel,
                             fusion.outlier_neighbors, fusion.outlier_std, fusion.max_points)
    write_points_ply(out / "points.ply", p, c, confidence=conf)
    return out


def retrain(dataset: Path, run_dir: Path, out: Path, sets: list[str]) -> dict:
    """:func:`train_one` in a child process (its peak memory its own)."""
    cmd = [sys.executable, __file__, "--train-one", str(dataset), "--run-dir", str(run_dir), "--out", str(out)] + \
        [a for s in sets for a in ("--set", s)]
    p = subprocess.run(cmd, cwd=REPO, stdout=subprocess.PIPE, text=True)
    line = [x for x in p.stdout.splitlines() if x.startswith("RESULT ")]
    if p.returncode or not line:
        raise SystemExit(f"training on {run_dir} failed (exit {p.returncode})")
    return json.loads(line[-1][7:])


def run(dataset: Path, out: Path, sets: list[str]) -> dict:
    cmd = [sys.executable, __file__, "--one", str(dataset), "--out", str(out)] + [a for s in sets for a in ("--set", s)]
    p = subprocess.run(cmd, cwd=REPO, stdout=subprocess.PIPE, text=True)
    line = [x for x in p.stdout.splitlines() if x.startswith("RESULT ")]
    if p.returncode or not line:
        raise SystemExit(f"run on {dataset} failed (exit {p.returncode})")
    return json.loads(line[-1][7:])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cache", type=Path, default=Path("/work/cache/missions"), help="simulated missions (outside git)")
    ap.add_argument("--out", type=Path, default=REPO / "out" / "bench_mission")
    ap.add_argument("--missions", default="warehouse:0,warehouse:1,mirrored:0")
    ap.add_argument("--set", action="append", default=[], metavar="PATH=VALUE",
                    help="a RunConfig setting for every run, e.g. train.max_gaussians=200000")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--budgets", default=None, metavar="N,N,...",
                    help="after each mission's run, the train stage alone on its alignment once per Gaussian budget "
                         "(train.max_gaussians; e.g. 50000,200000,500000): held-out and training-view PSNR, train "
                         "s, peak memory")
    ap.add_argument("--variant", action="append", default=[], metavar="PATH=VALUE[;PATH=VALUE...]",
                    help="like --budgets, one train-stage run per variant (train settings, ';'-separated)")
    ap.add_argument("--reuse", type=Path, default=None, metavar="DIR",
                    help="with --budgets / --variant: take each mission's finished run from DIR/NAME instead of "
                         "running the pipeline")
    ap.add_argument("--true-poses", action="store_true",
                    help="with --budgets / --variant: each variant also on the run's alignment with the simulator's "
                         "true poses (and the cloud fused again with them): how much the pose error costs")
    ap.add_argument("--one", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--train-one", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--run-dir", default=None, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.one:
        return one(a.one, str(a.out), a.set)
    if a.train_one:
        return train_one(a.train_one, a.run_dir, str(a.out), a.set)
    variants = [[f"train.max_gaussians={b}"] for b in a.budgets.split(",")] if a.budgets else []
    variants += [[x for x in v.split(";") if x] for v in a.variant]  # "": the defaults
    if a.reuse:
        if not variants:
            raise SystemExit("--reuse needs --budgets or --variant")
        return train_table(a, variants)
    rows = []
    for spec in a.missions.split(","):
        m = simulate(a.cache, spec)
        source = current_selection(m)
        info = json.loads((m / "mission.json").read_text())
        t0 = time.perf_counter()
        s = run(m, a.out / m.name, a.set)
        s["wall"] = time.perf_counter() - t0
        rows.append((spec, info, source, s))
        print(f"{spec}: {json.dumps({k: s.get(k) for k in ('psnr', 'n_registered', 'n_placed_by_prior')})} "
              f"({source})", file=sys.stderr, flush=True)
    load = os.getloadavg()[0]
    print(f"\nwhole missions, batch pipeline (exploregs run defaults{', ' + ', '.join(a.set) if a.set else ''}), "
          f"local engine, {os.cpu_count()} CPUs, load average {load:.1f} at the end")
    print(f"{'mission':<12} {'flight s':>8} {'frames':>6} {'kf':>9} {'pairs':>5} {'posed':>11} {'select':>6} "
          f"{'pmaps':>6} {'align':>6} {'train':>6} {'eval':>6} {'total':>6} {'x flight':>8} {'s/pair':>6} "
          f"{'pair/fs':>7} {'peak GB':>7} {'PSNR':>6} {'SSIM':>6}")
    for spec, info, _, s in rows:
        sec, fl, n = s["seconds"], float(info["flight_time_s"]), s["n_images"]
        posed = (s.get("n_registered") or 0) + (s.get("n_placed_by_prior") or 0)
        kf = f"{s['n_keyframes']} {100 * s['n_keyframes'] / n:.0f}%"
        posed_s = f"{s.get('n_registered')}+{s.get('n_placed_by_prior')}/{n}"
        print(f"{spec:<12} {fl:>8.1f} {n:>6} {kf:>9} {s['n_pairs']:>5} "
              f"{posed_s:>11} "
              f"{sec['select']:>6.1f} {sec['pointmaps']:>6.1f} {sec['align']:>6.1f} {sec['train']:>6.1f} "
              f"{sec['eval']:>6.1f} {sec['total']:>6.1f} {sec['total'] / fl:>8.2f} "
              f"{sec['pointmaps'] / max(s['n_pairs'], 1):>6.3f} {s['n_pairs'] / fl:>7.2f} {s['peak_gb']:>7.2f} "
              f"{s['psnr'] or float('nan'):>6.2f} {s['ssim'] or float('nan'):>6.3f}")
        miss = [t for t, ok in (("every view posed", posed == n), ("total <= 2x flight", sec["total"] <= 2 * fl),
                                ("PSNR >= 24 dB", (s["psnr"] or 0) >= 24), ("peak <= 8 GB", s["peak_gb"] <= 8))
                if not ok]
        print(f"{'':<12} poses {s.get('poses')} ({s.get('poses_source')}); {s.get('test_images')} held-out views; "
              f"{s.get('gaussians')} Gaussians; targets missed: {', '.join(miss) or 'none'}")
    for spec, _, source, _ in rows:
        print(f"{spec}: pairs.json from the {source}")
    if a.json:
        a.json.write_text(json.dumps([{"mission": r[0], "source": r[2], "summary": r[3]} for r in rows], indent=2,
                                     default=str))
    if variants:
        a.reuse = a.out
        return train_table(a, variants)
    return 0


def train_table(a: argparse.Namespace, variants: list[list[str]]) -> int:
    """The train stage alone on each mission's finished run, once per variant (plus ``--set``), and its table."""
    rows = []
    for spec in a.missions.split(","):
        m = mission_dir(a.cache, spec)
        run_dir = a.reuse / m.name
        if not (run_dir / "transforms.json").is_file():
            raise SystemExit(f"{run_dir}: no finished run (transforms.json) to train on")
        runs = [(spec, run_dir)]
        if a.true_poses:
            runs.append((spec + " true", true_pose_alignment(m, run_dir, a.out / "true_poses" / m.name)))
        for (name, rd), (k, v) in [(r, kv) for kv in enumerate(variants) for r in runs]:
            sets = a.set + v
            s = retrain(m, rd, a.out / "train" / m.name / f"v{k}{'_true' if rd != run_dir else ''}", sets)
            rows.append((name, ";".join(v) or "defaults", s))
            print(f"{name} {';'.join(v) or 'defaults'}: PSNR {s['psnr']:.2f} (training views {s['train_psnr']:.2f}), "
                  f"{s['train_s']:.1f} s, {s['peak_gb']:.2f} GB", file=sys.stderr, flush=True)
    print(f"\ntrain stage alone on each mission's run ({a.reuse}; exploregs run's train defaults"
          f"{', ' + ', '.join(a.set) if a.set else ''}), {os.cpu_count()} CPUs, load average "
          f"{os.getloadavg()[0]:.1f} at the end")
    print(f"{'mission':<16} {'variant':<48} {'views':>5} {'iters':>6} {'rate':>5} {'Gaussians':>15} "
          f"{'train s':>7} {'it/s':>5} {'peak GB':>7} {'PSNR':>6} {'SSIM':>6} {'train-view PSNR':>15}")
    for spec, v, s in rows:
        g = f"{s['initial_gaussians']}->{s['gaussians']}"
        print(f"{spec:<16} {v:<48} {s['train_views']:>5} {s['iterations']:>6} {s.get('rate', 1.0):>5.2f} {g:>15} "
              f"{s['train_s']:>7.1f} {s['it_per_s']:>5.1f} {s['peak_gb']:>7.2f} {s['psnr']:>6.2f} {s['ssim']:>6.3f}"
              f" {s['train_psnr']:>15.2f}")
        if "psnr_aligned_poses" in s:
            print(f"{'':<16} cameras refined: held-out PSNR at the alignment's poses {s['psnr_aligned_poses']:.2f} "
                  f"(above: moved with their nearest training view), training views at the alignment's poses "
                  f"{s['train_psnr_aligned_poses']:.2f}; training cameras moved {1000 * s['cam_shift_median']:.1f} "
                  f"mm / {s['cam_rot_median_deg']:.3f} deg (median), the frame drifted "
                  f"{1000 * s['cam_drift']:.1f} mm; their centres' error against the truth "
                  f"{1000 * s.get('cam_error_median_before', float('nan')):.1f} -> "
                  f"{1000 * s.get('cam_error_median_after', float('nan')):.1f} mm (median)")
    if a.json:
        a.json.write_text(json.dumps([{"mission": r[0], "variant": r[1], "summary": r[2]} for r in rows], indent=2,
                                     default=str))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
