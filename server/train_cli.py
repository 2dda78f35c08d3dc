"""``exploregs train``: a thin layer over :func:`server.splat.api.train_dataset` (torch imported lazily)."""

from __future__ import annotations

import argparse
import json
import sys


def _train(args: argparse.Namespace) -> int:
    from server.splat.api import TrainConfig, train_dataset
    from shared.datasets import open_dataset

    cfg = TrainConfig()
    for key in ("iterations", "test_every", "sh_degree", "seed", "backend", "max_gaussians", "max_size",
                "threads", "refine_steps"):
        val = getattr(args, key)
        if val is not None:
            setattr(cfg, key, val)
    cfg.densify = bool(args.densify)
    cfg.refine_cameras = bool(args.refine_cameras)
    if args.test_pose_refinement:
        cfg.test_pose_refinement = args.test_pose_refinement
    if args.white_background:
        cfg.background = (1.0, 1.0, 1.0)
    from shared.files import out_dir

    ds = open_dataset(args.dataset, args.intrinsics, args.strict)
    out_dir(args.out)
    out = train_dataset(ds, args.points, args.out, cfg, progress=not args.quiet)
    keys = ("psnr", "ssim", "iterations", "seconds", "gaussians", "it_per_s", "backend", "resolution",
            "test_view_registration")
    print(json.dumps({k: out.get(k) for k in keys}))
    print(f"wrote {args.out}/splat.ply, splat.splat, renders/, train.json", file=sys.stderr)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    from shared.cli import add_strict_arg

    p = sub.add_parser("train", help="train a 3D Gaussian splat on an alignment and evaluate held-out views")
    p.add_argument("dataset", help="dataset folder or transforms.json (the images)")
    p.add_argument("--points", required=True, help="ALIGN_DIR written by `exploregs align`")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--iterations", type=int, help="optimisation steps (default: TrainConfig.iterations)")
    p.add_argument("--test-every", type=int, help="hold out every N-th image, 0 = none (default 8)")
    p.add_argument("--max-size", type=int, help="long image side for training and evaluation")
    p.add_argument("--sh-degree", type=int, choices=[0, 1, 2, 3])
    p.add_argument("--max-gaussians", type=int, help="budget for the initial cloud")
    p.add_argument("--backend", choices=["auto", "cpu", "torch", "gsplat"], help="rasterizer (default auto)")
    p.add_argument("--densify", action="store_true", help="adaptive density control (clone/split/prune)")
    p.add_argument("--refine-cameras", action="store_true", help="optimise training poses too")
    p.add_argument("--test-pose-refinement", choices=["auto", "on", "off"])
    p.add_argument("--refine-steps", type=int, help="steps of test-time pose refinement")
    p.add_argument("--white-background", action="store_true")
    p.add_argument("--seed", type=int)
    p.add_argument("--threads", type=int, help="CPU threads (torch and the numba kernels)")
    p.add_argument("--intrinsics", help="fx,fy,cx,cy[,k1,k2,p1,p2] for a plain image folder")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_strict_arg(p)
    p.set_defaults(func=_train)
