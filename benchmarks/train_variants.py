"""The train stage alone, several settings variants over several scenes' alignments made once (issue 12's
"defaults chosen on several scenes"): one table of held-out PSNR per variant and scene.

    .venv/bin/python benchmarks/train_variants.py --runs /work/cache/fill [--scenes entry,castle,tum,demo,fox]
        [--variant '' --variant 'fill_cell=32;fill_levels=3' ...] [--true-poses] [--out out/bench_variants]
        [--json FILE]

``--runs DIR``: ``DIR/<scene>`` is the run folder of ``exploregs run DATASET --out DIR/<scene>`` (defaults) for
each short scene name of ``benchmarks/end_to_end.py`` (``entry``, ``castle``, ``tum``, ``demo``, ``fox``; a name
with a suffix, ``entry_peer``, is another alignment of that scene: the peer's folder of ``end_to_end.py``). A variant
is ``;``-separated ``KEY=VALUE`` TrainConfig settings on top of the run's own train config (``''``: the run's
settings as they are). ``--true-poses``: the demo flight is also trained on the simulator's true poses with the
cloud fused again from its depth maps (``benchmarks/mission.py``'s ``true_pose_alignment``), the ceiling that pose
error leaves. Every training runs in this process one after another, so machine load is shared alike; printed per
variant and scene: held-out PSNR / SSIM, training seconds, Gaussians at the start and how many the fill added, and
per variant the PSNR difference to the first variant on each scene and its worst case.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))

from shared.runtime import passive_openmp  # noqa: E402

passive_openmp()  # before torch loads (see shared/runtime.py)

from end_to_end import _setting, resolve_scene  # noqa: E402

from server.splat.config import TrainConfig  # noqa: E402
from shared.config import override, read_config  # noqa: E402


def parse_variant(text: str) -> dict:
    """``'a=1;b=x'`` -> ``{"a": 1, "b": "x"}`` (values read as JSON where they parse)."""
    return dict(_setting(part.strip()) for part in text.split(";") if part.strip())


def run_config(run_dir: Path) -> TrainConfig:
    """The train settings ``exploregs run`` wrote to ``run_dir/config.json`` (defaults where it has none)."""
    from server.config import RunConfig

    cfg = run_dir / "config.json"
    return read_config(cfg, RunConfig).train if cfg.is_file() else TrainConfig()


def scene_of(name: str, run_dir: Path):  # noqa: ANN201 - end_to_end.Scene
    """The scene of short name ``name``, else the dataset that ``run_dir``'s config.json names (a mission's
    run folder, ``DIR/w0``)."""
    from end_to_end import SCENES, Scene

    if name in SCENES or not (run_dir / "config.json").is_file():
        return resolve_scene(name)
    from server.config import RunConfig

    rc = read_config(run_dir / "config.json", RunConfig)
    return Scene(run_dir.name, Path(rc.dataset), rc.intrinsics)


def train_one(scene: str, align_dir: Path, run_dir: Path, changes: dict, out: Path) -> dict:
    """``exploregs train`` on ``align_dir`` with ``changes`` over ``run_dir``'s train settings; train.json's
    numbers."""
    from server.splat.api import train_dataset
    from shared.datasets import open_dataset

    sc = scene_of(scene, run_dir)
    cfg = override(run_config(run_dir), changes)
    t0 = time.perf_counter()
    res = train_dataset(open_dataset(sc.path, sc.intrinsics), align_dir, out, cfg, progress=False)
    return {"psnr": res["psnr"], "ssim": res["ssim"], "train_s": res["seconds"], "total_s": time.perf_counter() - t0,
            "initial": res["initial_gaussians"], "fill": (res["fill"] or {}).get("gaussians", 0),
            "iterations": res["iterations"], "eval_s": res["eval_seconds"],
            "train_psnr": res["train_psnr_end"],
            "pruned": None if res["pruning"] is None else
            {k: round(v, 2) if isinstance(v, float) else v for k, v in res["pruning"].items() if k != "skipped"},
            "per_view": [round(v["psnr"], 2) for v in res["per_view"]]}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=Path, required=True, help="folder of run folders, one per scene")
    ap.add_argument("--scenes", default="entry,castle,tum,demo,fox")
    ap.add_argument("--variant", action="append", default=None, help="';'-separated KEY=VALUE (repeatable)")
    ap.add_argument("--true-poses", action="store_true", help="the demo on true poses as well")
    ap.add_argument("--out", type=Path, default=REPO / "out" / "bench_variants")
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args(argv)
    variants = a.variant or [""]
    scenes = [s for s in a.scenes.split(",") if s]
    targets: list[tuple[str, str, Path, Path]] = []  # scene, label, alignment, run folder
    for label in scenes:
        s, run_dir = label.split("_")[0], a.runs / label
        if not (run_dir / "transforms.json").is_file():
            raise SystemExit(f"{run_dir}: no run folder (make it with `exploregs run DATASET --out {run_dir}`)")
        targets.append((s, label, run_dir, run_dir))
        if a.true_poses and s == "demo":
            from mission import true_pose_alignment

            truth = true_pose_alignment(resolve_scene(s).path, run_dir, a.out / "true_poses" / s)
            targets.append((s, f"{s} true", truth, run_dir))
    from server.splat.cpu import warm_up

    warm_up()
    results: dict[str, dict[str, dict]] = {}
    for k, spec in enumerate(variants):
        changes = {**parse_variant(spec)}
        for s, label, align_dir, run_dir in targets:
            r = train_one(s, align_dir, run_dir, changes, a.out / f"v{k}" / label.replace(" ", "_"))
            results.setdefault(spec or "(run's settings)", {})[label] = r
            print(f"{spec or '(run settings)':40s} {label:10s} PSNR {r['psnr']:6.2f} SSIM {r['ssim']:.3f} "
                  f"fit {r['train_psnr']:5.2f} train {r['train_s']:6.1f} s eval {r['eval_s']:5.1f} s "
                  f"it {r['iterations']} init {r['initial']:6d} "
                  f"fill {r['fill']:5d} "
                  f"pruned {r['pruned'] or '-'} "
                  f"per view {r['per_view']}", flush=True)
    names = list(results)
    labels = list(results[names[0]])
    print("\nvariant".ljust(42) + "".join(f"{lab:>12s}" for lab in labels) + "   worst vs first")
    for n in names:
        row = results[n]
        deltas = [row[lab]["psnr"] - results[names[0]][lab]["psnr"] for lab in labels]
        print(f"{n:41s}" + "".join(f"{row[lab]['psnr']:12.2f}" for lab in labels) + f"   {min(deltas):+.2f}")
    if a.json:
        a.json.write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
