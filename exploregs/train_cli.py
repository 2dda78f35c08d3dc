"""``exploregs train``: a thin layer over :func:`server.splat.api.train_dataset` (torch imported lazily)."""

from __future__ import annotations

import argparse
import json
import sys

from server.splat.config import TrainConfig
from shared.config import add_config_args, from_args


def _train(args: argparse.Namespace) -> int:
    from server.splat.api import train_dataset
    from shared.config import write_config
    from shared.datasets import open_dataset
    from shared.files import out_dir

    cfg = from_args(TrainConfig, args)
    ds = open_dataset(args.dataset, args.intrinsics, args.strict)
    out_dir(args.out)
    out = train_dataset(ds, args.points, args.out, cfg, progress=not args.quiet)
    write_config(cfg, args.out)
    keys = ("psnr", "ssim", "iterations", "seconds", "gaussians", "it_per_s", "rasterizer", "resolution",
            "test_view_registration")
    print(json.dumps({k: out.get(k) for k in keys}))
    print(f"wrote {args.out}/splat.ply, splat.splat, renders/, train.json, config.json", file=sys.stderr)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    from shared.cli import add_strict_arg

    p = sub.add_parser("train", help="train a 3D Gaussian splat on an alignment and evaluate held-out views")
    p.add_argument("dataset", help="dataset folder or transforms.json (the images)")
    p.add_argument("--points", required=True, help="ALIGN_DIR written by `exploregs align`")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--intrinsics", help="fx,fy,cx,cy[,k1,k2,p1,p2] for a plain image folder")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_strict_arg(p)
    add_config_args(p, TrainConfig)
    p.set_defaults(func=_train)
