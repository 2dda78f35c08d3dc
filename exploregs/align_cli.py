"""``exploregs align`` and ``exploregs export-onnx``: thin layers over :mod:`server.align.api` and
:mod:`server.pointmaps.export` (heavy imports inside the handlers). The CLI layer may import both sides: pairs
for ``align`` come from the edge's selector when none are given."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from server.align.config import AlignConfig
from shared.config import add_config_args, from_args


def _align(args: argparse.Namespace) -> int:
    from server.align.api import align_dataset, write_alignment
    from shared.config import write_config
    from shared.datasets import open_dataset
    from shared.files import out_dir
    from shared.pairs import PairSet
    from shared.selection import SelectConfig

    cfg = from_args(AlignConfig, args)
    ds = open_dataset(args.dataset, args.intrinsics, args.strict)
    out = out_dir(args.out)
    source = None
    if args.pairs:
        pairs = PairSet.load(args.pairs)
        source = str(args.pairs)
    elif (Path(ds.root) / "pairs.json").is_file():
        pairs = None
    else:
        from edge.select import select_pairs

        sc = SelectConfig()
        pairs, source = select_pairs(ds, sc.strategy, sc.max_size, sc.selector, progress=not args.quiet), \
            f"selector ({sc.strategy})"
    n_keyframes = None
    if cfg.views == "all":
        # every image gets a pose, as in `exploregs run`'s views all: the frames outside the pair graph are
        # attached to their neighbouring keyframes in file order (the same policy code as run's)
        from server.align.api import resolve_pairs
        from shared.pairs import pose_graph

        pairs, found = resolve_pairs(ds, pairs)
        source = source or found
        n_keyframes = len(pairs.keyframes)
        pairs, n_bridged = pose_graph(pairs, ds.names, ds.names, cfg.attach_pairs)
    res = align_dataset(ds, pairs, cfg, progress=not args.quiet)
    if source:
        res.stats["pairs_source"] = source
    res.stats["views"] = cfg.views
    if n_keyframes is not None:
        res.stats["n_keyframes"] = n_keyframes
        res.stats["bridged_pairs"] = n_bridged
    write_alignment(res, out, ds)
    write_config(cfg, out)
    s = res.stats
    if s.get("views_unposed"):
        bad = s["views_unposed"]
        print(f"exploregs align: {len(bad)} of {s['n_views']} views got no pose: {', '.join(bad[:10])}"
              + (", ..." if len(bad) > 10 else "") + " (listed in align.json, views_unposed)", file=sys.stderr)
    keys = ("n_views", "n_registered", "n_placed_by_prior", "n_pairs", "ate", "ate_estimated", "ate_all", "rre_deg",
            "points_source", "seconds", "route", "backend", "poses")
    print(json.dumps({k: s.get(k) for k in keys}))
    return 0


def _export(args: argparse.Namespace) -> int:
    from server.pointmaps.export import export_onnx

    shape = None
    if args.shape:
        try:
            h, w = (int(x) for x in args.shape.lower().split("x"))
        except ValueError as e:
            from shared.errors import InputError

            raise InputError(f"--shape {args.shape!r}: expected HxW, e.g. 288x512") from e
        shape = (h, w)
    out = export_onnx(args.checkpoint, args.arch, args.size, args.out, shape)
    print(out)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    from shared.cli import add_strict_arg

    p = sub.add_parser("align", help="camera poses and a fused point cloud from the selected pairs")
    p.add_argument("dataset", help="dataset folder or transforms.json")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--pairs", help="pairs.json from `exploregs select` (default: DATASET/pairs.json, else the "
                                   "selector with its default settings)")
    p.add_argument("--intrinsics", help="fx,fy,cx,cy[,k1,k2,p1,p2] for a plain image folder")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    add_strict_arg(p)
    add_config_args(p, AlignConfig)
    p.set_defaults(func=_align)
    e = sub.add_parser("export-onnx", help="export DUSt3R/MASt3R (your own install and checkpoint) to ONNX")
    e.add_argument("--checkpoint", required=True)
    e.add_argument("--arch", required=True, choices=["dust3r", "mast3r"])
    from server.config import EXPORT_SIZE

    e.add_argument("--size", type=int, default=EXPORT_SIZE, help=f"long image side (default {EXPORT_SIZE})")
    e.add_argument("--out", help="output .onnx (default: beside the checkpoint)")
    e.add_argument("--shape", help="input HxW of the exported model (multiples of 16; default 384x512 for "
                                   "--size 512; fox portrait frames need 512x288)")
    e.set_defaults(func=_export)
