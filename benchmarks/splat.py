"""Splat rasterizer and training benchmark.

    .venv/bin/python benchmarks/splat.py                      # speed + memory table, then fox PSNR default vs 5x
    .venv/bin/python benchmarks/splat.py --no-fox             # speed + memory only
    .venv/bin/python benchmarks/splat.py --counts 50000 --reps 5
    flock /tmp/exploregs-bench.lock .venv/bin/python benchmarks/splat.py --train      # the trainer, old vs new
    flock /tmp/exploregs-bench.lock .venv/bin/python benchmarks/splat.py --train --phases   # + ms/it per kernel

Speed: 320x240, a synthetic "room" (points on the inside of a box seen from within, isotropic scales from the
3-nearest-neighbour distance as the trainer initialises them, opacity 0.5), for 10k, 50k and 200k Gaussians.
Each (backend, count) runs in its own subprocess so its peak resident memory is its own; the table gives the
forward (projection + compositing) and backward (loss gradient to every parameter) times apart (best of the
repetitions, since other jobs only add time; the median it/s is printed beside), it/s of the pair, and the peak
resident memory of one forward + backward above the state before it (Linux ``clear_refs`` resets the high-water
mark after a tiny warm-up that loads the kernels), with a straight-line fit over the counts. Backends side by
side in the same run: ``cpu`` (numba tiles, the default) and ``torch`` (plain vectorised torch + autograd).
Machine load changes absolute numbers a lot: compare the ratio column, measured in the same run.

Train (``--train``): ``exploregs train``'s defaults (400 iterations, 512 px, 50k Gaussians from the dense fused
cloud) on a real photo set, ``strecha_castle_p19`` (19 DSLR photos; ALIGN_DIR made once by ``exploregs align``
and kept in ``--work``), by this checkout and by the trainer before the speed-up (``--baseline REV``, a
``git archive`` of that commit in a temporary folder), one after the other in the same run, each in its own
process after its kernels are compiled (numba's cache); it prints the training's seconds (wall, and CPU of the
process, all threads, evaluation apart), CPU ms per iteration, held-out PSNR/SSIM of both, and the ratio;
``--phases`` adds the kernels' wall ms per iteration (rasterizer forward and backward, binning, gradient sums,
L1 + D-SSIM, projection, Adam; the rest is torch's autograd and glue).

Fox: ALIGN_DIR from the ground-truth poses (SIFT matches triangulated, :mod:`server.splat.scenes`), then
``exploregs train`` defaults and the same with 5x the iterations; held-out PSNR/SSIM of both.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from shared.runtime import passive_openmp  # noqa: E402

passive_openmp()  # before torch loads, here and in every child process (they inherit the environment)


def room(n: int, seed: int = 0):
    """Points on the inner walls of a box in front of a camera at the origin, with init-style scales."""
    import numpy as np
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(seed)
    lo, hi = np.array([-2.0, -1.5, 0.5]), np.array([2.0, 1.5, 6.0])
    face = rng.integers(0, 5, n)  # back wall, left, right, floor, ceiling
    p = lo + rng.random((n, 3)) * (hi - lo)
    p[face == 0, 2] = hi[2]
    p[face == 1, 0] = lo[0]
    p[face == 2, 0] = hi[0]
    p[face == 3, 1] = hi[1]
    p[face == 4, 1] = lo[1]
    d, _ = cKDTree(p).query(p, k=4)
    s = np.sqrt((d[:, 1:] ** 2).mean(1))
    return p, s, rng.random((n, 3))


def _vm(key: str) -> int:
    """A ``/proc/self/status`` memory figure in KiB (VmRSS, VmHWM)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(key + ":"):
            return int(line.split()[1])
    raise KeyError(key)


def _reset_peak() -> int:
    """Reset the peak resident size (Linux ``clear_refs`` 5) and return the current one (KiB)."""
    try:
        Path("/proc/self/clear_refs").write_text("5")
    except OSError:
        pass
    return _vm("VmRSS")


def speed_case(backend: str, n: int, reps: int, threads: int = 2, width: int = 320, height: int = 240) -> dict:
    import numpy as np
    import torch

    from server.splat.cpu import set_threads
    from server.splat.rasterize import rasterize

    torch.set_num_threads(threads)
    set_threads(threads)
    pts, s, cols = room(n)
    means = torch.tensor(pts, dtype=torch.float32)
    scales = torch.tensor(np.repeat(s[:, None], 3, 1), dtype=torch.float32)
    quats = torch.tensor(np.tile([1.0, 0, 0, 0], (n, 1)), dtype=torch.float32)
    opac = torch.full((n,), 0.5)
    colors = torch.tensor(cols, dtype=torch.float32)
    K = torch.tensor([[0.9 * width, 0, width / 2], [0, 0.9 * width, height / 2], [0, 0, 1]])
    view = torch.eye(4)
    params = [t.requires_grad_() for t in (means, quats, scales, opac, colors)]
    target = torch.rand(height, width, 3, generator=torch.Generator().manual_seed(0))
    # warm-up on a tiny subset, so numba loads (or compiles) its kernels before memory is measured
    m = 200
    r = rasterize(*[p[:m] for p in params], view, K, width, height, backend=backend)
    (r.image - target).abs().mean().backward()
    for p in params:
        p.grad = None
    gc.collect()
    base = _reset_peak()
    # one full iteration: its peak resident memory above the state before it
    r = rasterize(*params, view, K, width, height, backend=backend)
    (r.image - target).abs().mean().backward()
    peak = _vm("VmHWM")
    del r
    fwd, bwd = [], []
    for _ in range(reps):
        for p in params:
            p.grad = None
        t0 = time.perf_counter()
        r = rasterize(*params, view, K, width, height, backend=backend)
        loss = (r.image - target).abs().mean()
        t1 = time.perf_counter()
        loss.backward()
        t2 = time.perf_counter()
        fwd.append(t1 - t0)
        bwd.append(t2 - t1)
    # best of the repetitions: other jobs on a shared machine only ever add time (the median is kept too)
    f, b = float(np.min(fwd)), float(np.min(bwd))
    med = float(np.median(np.add(fwd, bwd)))
    return {"backend": backend, "gaussians": n, "fwd_ms": 1e3 * f, "bwd_ms": 1e3 * b, "it_per_s": 1 / (f + b),
            "median_it_per_s": 1 / med, "reps": reps,
            "peak_extra_mib": (peak - base) / 1024, "coverage": float(r.alpha.mean())}


def run_speed(counts: list[int], reps: int, backends: list[str], threads: int = 2) -> list[dict]:
    rows = []
    for n in counts:
        for be in backends:
            if be == "torch" and n > 50_000 and "--all" not in sys.argv:
                rows.append({"backend": be, "gaussians": n, "skipped": "plain torch at this size takes minutes "
                             "(pass --all to run it)"})
                continue
            r = reps if be == "torch" else max(reps, 10)  # the fast backend gets more repetitions (cheap)
            cmd = [sys.executable, __file__, "--case", be, str(n), str(r), str(threads)]
            out = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO)
            if out.returncode != 0:
                rows.append({"backend": be, "gaussians": n, "error": out.stderr.strip().splitlines()[-1:]})
                continue
            rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
            print(json.dumps(rows[-1]), file=sys.stderr)
    return rows


def print_speed(rows: list[dict], threads: int = 2) -> None:
    print(f"\nrasterizer at 320x240, {threads} threads (best of reps, median it/s beside; load avg "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; peak MiB: resident memory of one forward+backward "
          "above the state before it)")
    print(f"{'gaussians':>9} {'backend':>7} {'fwd ms':>8} {'bwd ms':>8} {'it/s':>6} {'peak MiB':>9} {'KiB/Gauss':>9} "
          f"{'speed-up':>9} {'median it/s':>11}")
    by = {(r["backend"], r["gaussians"]): r for r in rows}
    for r in rows:
        if "fwd_ms" not in r:
            print(f"{r['gaussians']:>9} {r['backend']:>7}   {r.get('skipped') or r.get('error')}")
            continue
        ref = by.get(("torch", r["gaussians"]))
        ratio = f"{r['it_per_s'] / ref['it_per_s']:.1f}x" if ref and "it_per_s" in ref and r["backend"] != "torch" \
            else ""
        print(f"{r['gaussians']:>9} {r['backend']:>7} {r['fwd_ms']:>8.1f} {r['bwd_ms']:>8.1f} {r['it_per_s']:>6.2f} "
              f"{r['peak_extra_mib']:>9.1f} {1024 * r['peak_extra_mib'] / r['gaussians']:>9.2f} {ratio:>9} "
              f"{r['median_it_per_s']:>11.2f}")
    for be in sorted({r["backend"] for r in rows}):
        pts = sorted((r["gaussians"], r["peak_extra_mib"]) for r in rows if r["backend"] == be and "fwd_ms" in r)
        if len(pts) < 3:
            continue
        import numpy as np

        n, m = np.array(pts, float).T
        slope, icpt = np.polyfit(n, m, 1)
        worst = float(np.max(np.abs(slope * n + icpt - m)) / m.max())
        print(f"memory {be}: {1024 * slope:.2f} KiB per Gaussian + {icpt:.1f} MiB; largest deviation from the line "
              f"{100 * worst:.1f}% of the peak ({'linear' if worst < 0.1 else 'not linear'} within 10%)")


def run_fox(iterations: int | None, work: Path, lr_scale: float | None = None) -> None:
    from server.splat.api import TrainConfig, train_dataset
    from server.splat.scenes import make_align_dir
    from shared.datasets import open_dataset

    fox = REPO.parent / "shared" / "data" / "fox"
    if not fox.is_dir():
        print("fox data not present: skipped")
        return
    ds = open_dataset(fox)
    align = work / "fox_align"
    if not (align / "align.json").is_file():
        make_align_dir(ds, align)
    base = TrainConfig()
    n = iterations or base.iterations
    res = {}
    for mult in (1, 5):
        # 320 px: the size the README's trainer defaults were measured at (the pipeline trains at 512)
        cfg = TrainConfig(iterations=n * mult, max_size=320, **({} if lr_scale is None else {"lr_scale": lr_scale}))
        out = train_dataset(ds, align, work / f"fox_{mult}x", cfg, progress=True)
        res[mult] = out
        print(f"fox {n * mult} iterations: PSNR {out['psnr']:.2f} dB, SSIM {out['ssim']:.3f}, "
              f"{out['gaussians']} Gaussians, {out['it_per_s']:.2f} it/s, {out['seconds']:.0f} s "
              f"({out['resolution']})", flush=True)
    d = res[5]["psnr"] - res[1]["psnr"]
    print(f"fox held-out PSNR: default ({n}) {res[1]['psnr']:.2f} dB vs 5x ({5 * n}) {res[5]['psnr']:.2f} dB: "
          f"gap {d:.2f} dB ({'within' if d <= 0.5 else 'over'} the 0.5 dB target)")


BASELINE = "85dfb8e"  # main before the fused preparation (4d38aa1: before the flat 8x8-tile loops)
CASTLE = REPO.parent / "shared" / "data" / "strecha_castle_p19"
# the kernels timed apart (module, function, label); a name that a tree lacks is not timed there (85dfb8e gathers
# the visible Gaussians and evaluates their SH colours in torch ops: its "rest")
PHASES = (("server.splat.cpu", "_forward", "raster forward"), ("server.splat.cpu", "_backward", "raster backward"),
          ("server.splat.cpu", "_bin", "binning"), ("server.splat.cpu", "_scatter", "gradient sums"),
          ("server.splat.loss", "loss_and_grad", "L1 + D-SSIM"),
          ("server.splat.projection", "_project_fwd", "projection forward"),
          ("server.splat.projection", "_gather_fwd", "projection forward"),
          ("server.splat.projection", "_colors_fwd", "projection forward"),
          ("server.splat.projection", "_project_bwd", "projection backward"),
          ("server.splat.projection", "_colors_bwd", "projection backward"))


def _time_phases(acc: dict[str, float]) -> None:
    """Wrap the kernels of :data:`PHASES` (and Adam's step) so their wall seconds add up in ``acc``."""
    import importlib

    import torch

    def wrap(owner, name: str, label: str) -> None:
        f = getattr(owner, name, None)
        if f is None:
            return

        def timed(*a, **k):
            t0 = time.perf_counter()
            try:
                return f(*a, **k)
            finally:
                acc[label] = acc.get(label, 0.0) + time.perf_counter() - t0

        setattr(owner, name, timed)

    for mod, name, label in PHASES:
        wrap(importlib.import_module(mod), name, label)
    wrap(torch.optim.Adam, "step", "Adam")


def train_case(dataset: str, align: str, out: str, iterations: int, threads: int, phases: bool = False,
               changes: dict | None = None) -> dict:
    """One run of the checkout this process imports (``sys.path[0]``), kernels warmed first: ``prepare_scene``,
    ``train`` (timed: wall and CPU seconds of this process, i.e. the loop and the initialisation), ``evaluate``.
    ``phases``: the kernels' wall seconds per iteration too (their wrappers add a little time); ``changes``:
    ``TrainConfig`` settings changed from the defaults (``{"fill_cell": 0}``)."""
    import torch

    from server.splat.api import TrainConfig, evaluate, prepare_scene, train
    from server.splat.cpu import set_threads, warm_up
    from shared.datasets import open_dataset

    torch.set_num_threads(threads)
    set_threads(threads)
    warm = warm_up()
    cfg = TrainConfig(iterations=iterations, threads=threads)
    if changes:
        from shared.config import override

        cfg = override(cfg, changes)
    scene = prepare_scene(open_dataset(Path(dataset)), Path(align), cfg)
    acc: dict[str, float] = {}
    if phases:
        _time_phases(acc)
    c0 = time.process_time()
    outcome = train(scene, cfg, progress=False)
    cpu = time.process_time() - c0
    spent = dict(acc)  # the training's (evaluation renders too, not counted)
    ev = evaluate(scene, outcome, Path(out), cfg, progress=False)
    return {"seconds": outcome.seconds, "cpu_seconds": cpu, "psnr": ev["psnr"], "ssim": ev["ssim"],
            "gaussians": outcome.initial_gaussians, "resolution": scene.notes["resolution"],
            "iterations": iterations, "warm_up_s": warm, "train_views": len(scene.train_views),
            "phase_ms": {k: 1e3 * v / iterations for k, v in spent.items()}}


def run_train(work: Path, baseline: str, iterations: int, threads: int, dataset: Path = CASTLE,
              phases: bool = False, variants: tuple[str, ...] = ()) -> None:
    import shutil
    import tempfile

    if not dataset.is_dir():
        print(f"{dataset} not present: trainer comparison skipped")
        return
    align = work / f"{dataset.name}_align"
    if not (align / "align.json").is_file():
        subprocess.run([sys.executable, "-m", "exploregs", "align", str(dataset), "--out", str(align), "--quiet"],
                       cwd=REPO, check=True)
    old = Path(tempfile.mkdtemp(prefix="exploregs-baseline-"))
    try:
        sys.path.insert(0, str(REPO / "benchmarks"))
        from geometry_stages import archive
        from train_variants import parse_variant  # one reading of KEY=VALUE;KEY=VALUE for the benchmarks

        archive(baseline, old)
        rows = {}
        cases = [(f"before ({baseline})", old, ""), ("this checkout", REPO, "")]
        cases += [(f"this, {v}", REPO, v) for v in variants]
        for i, (name, tree, variant) in enumerate(cases):
            def case(its: int, tag: str, tree: Path = tree, variant: str = variant, i: int = i) -> list[str]:
                return [sys.executable, str(Path(__file__).resolve()), "--train-case", str(tree), str(dataset),
                        str(align), str(work / f"train_{i}_{tree.name}{tag}"), str(its), str(threads),
                        str(int(phases)), json.dumps(parse_variant(variant))]

            # a short untimed run first, so the timed one loads every kernel from numba's cache as any run after a
            # checkout's first does: a run that compiles them itself pays the compile inside its training and
            # computes slightly differently (gradients ~1e-11 apart; castle ends 0.25 dB off), which put an archive
            # of the very commit under test at 1.20x the CPU time and another PSNR (README, "Numba's cache")
            subprocess.run(case(2, "_warm"), capture_output=True, text=True, cwd=tree)
            out = subprocess.run(case(iterations, ""), capture_output=True, text=True, cwd=tree)
            if out.returncode != 0:
                print(f"{name}: failed: {out.stderr.strip().splitlines()[-1:]}")
                return
            rows[name] = json.loads(out.stdout.strip().splitlines()[-1])
            print(json.dumps({name: rows[name]}), file=sys.stderr)
    finally:
        shutil.rmtree(old, ignore_errors=True)
    a, b = list(rows.values())[:2]
    print(f"\ntrainer on {dataset.name}: {iterations} iterations at {b['resolution']}, {b['gaussians']} Gaussians, "
          f"{b['train_views']} training views, {threads} threads (load avg {os.getloadavg()[0]:.1f} on "
          f"{os.cpu_count()} cores; CPU s: this process while training, all threads)")
    w = max(24, *(len(n) for n in rows))
    print(f"{'trainer':<{w}} {'train s':>8} {'CPU s':>8} {'it/s':>6} {'CPU ms/it':>9} {'PSNR':>6} {'SSIM':>6}")
    for name, r in rows.items():
        print(f"{name:<{w}} {r['seconds']:>8.1f} {r['cpu_seconds']:>8.1f} {iterations / r['seconds']:>6.2f} "
              f"{1e3 * r['cpu_seconds'] / iterations:>9.1f} {r['psnr']:>6.2f} {r['ssim']:>6.3f}")
    for name, r in list(rows.items())[1:]:
        print(f"{name}: speed-up {a['seconds'] / r['seconds']:.2f}x wall, {a['cpu_seconds'] / r['cpu_seconds']:.2f}x "
              f"CPU against the baseline; PSNR {r['psnr'] - a['psnr']:+.2f} dB")
    if phases:
        print("\nper iteration, wall ms (2 threads, the kernels' own time; 'rest': torch autograd and glue)")
        labels = list(dict.fromkeys(lab for _, _, lab in PHASES)) + ["Adam"]
        print(f"{'phase':<22} " + " ".join(f"{n[:20]:>20}" for n in rows))
        for lab in labels + ["rest", "total"]:
            vals = []
            for r in rows.values():
                tot = 1e3 * r["seconds"] / iterations
                v = {"total": tot, "rest": tot - sum(r["phase_ms"].values())}.get(lab, r["phase_ms"].get(lab, 0.0))
                vals.append(v)
            print(f"{lab:<22} " + " ".join(f"{v:>20.1f}" for v in vals))


def main() -> int:
    if len(sys.argv) >= 2 and sys.argv[1] == "--case":
        print(json.dumps(speed_case(sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5]))))
        return 0
    if len(sys.argv) >= 2 and sys.argv[1] == "--train-case":
        sys.path.insert(0, sys.argv[2])  # the checkout under test (this one or the baseline's archive)
        for m in [m for m in sys.modules if m.split(".")[0] in ("server", "shared")]:
            del sys.modules[m]
        changes = json.loads(sys.argv[9]) if len(sys.argv) > 9 else None  # a baseline's train_case takes no changes
        print(json.dumps(train_case(*sys.argv[3:6], int(sys.argv[6]), int(sys.argv[7]), sys.argv[8:9] == ["1"],
                                    **({"changes": changes} if changes else {}))))
        return 0
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--counts", type=int, nargs="+", default=[10_000, 50_000, 200_000])
    ap.add_argument("--reps", type=int, default=5, help="repetitions (the cpu backend runs at least 10)")
    ap.add_argument("--backends", nargs="+", default=["cpu", "torch"])
    ap.add_argument("--threads", type=int, default=2, help="torch and numba threads (default 2)")
    ap.add_argument("--all", action="store_true", help="also run plain torch above 50k Gaussians")
    ap.add_argument("--no-fox", action="store_true")
    ap.add_argument("--no-speed", action="store_true")
    ap.add_argument("--fox-iterations", type=int, help="default: TrainConfig().iterations")
    ap.add_argument("--lr-scale", type=float, default=None, help="fox runs: TrainConfig.lr_scale (default: the "
                    "trainer's own)")
    ap.add_argument("--work", type=Path, default=Path("/tmp/exploregs_splat_bench"))
    ap.add_argument("--train", action="store_true", help="only the trainer comparison, before vs this checkout")
    ap.add_argument("--baseline", default=BASELINE, help="the commit the trainer is compared with")
    ap.add_argument("--train-iterations", type=int, default=400)
    ap.add_argument("--train-dataset", type=Path, default=CASTLE)
    ap.add_argument("--phases", action="store_true", help="--train: the kernels' ms per iteration too")
    ap.add_argument("--variant", action="append", default=[], metavar="KEY=VALUE[;KEY=VALUE...]",
                    help="--train: one more row, this checkout with these TrainConfig settings (repeatable)")
    args = ap.parse_args()
    if args.train:
        run_train(args.work, args.baseline, args.train_iterations, args.threads, args.train_dataset, args.phases,
                  tuple(args.variant))
        return 0
    if not args.no_speed:
        print_speed(run_speed(args.counts, args.reps, args.backends, args.threads), args.threads)
    if not args.no_fox:
        run_fox(args.fox_iterations, args.work, args.lr_scale)
    return 0


if __name__ == "__main__":
    sys.exit(main())
