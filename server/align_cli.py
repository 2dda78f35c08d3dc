"""``exploregs align`` and ``exploregs export-onnx``: thin layers over :mod:`server.align.api` and
:mod:`server.pointmaps.export` (heavy imports inside the handlers)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def _select_pairs(dataset, max_size: int | None):  # noqa: ANN001, ANN202
    """The edge selector through the CLI layer (the server library never imports edge); swin-5 until it exists."""
    try:
        from edge.select import select_pairs
    except ImportError:
        print("exploregs align: the edge selector (edge.select.select_pairs) is not available; "
              "using a sliding window of 5", file=sys.stderr)
        return None, None
    ps = select_pairs(dataset, "bow", max_size)
    return ps, "selector (bow)"


def _align(args: argparse.Namespace) -> int:
    from server.align.api import AlignConfig, align_dataset, write_alignment
    from shared.datasets import open_dataset
    from shared.files import out_dir
    from shared.pairs import PairSet

    ds = open_dataset(args.dataset, args.intrinsics, args.strict)
    out = out_dir(args.out)
    source = None
    if args.pairs:
        pairs = PairSet.load(args.pairs)
        source = str(args.pairs)
    elif (Path(ds.root) / "pairs.json").is_file():
        pairs = None
    else:
        pairs, source = _select_pairs(ds, args.max_size)
    n_keyframes = None
    if args.views == "all":
        # every image gets a pose, as in `exploregs run --views all`: the frames outside the pair graph are
        # attached to their neighbouring keyframes in file order (the same policy code as run's)
        from server.align.api import resolve_pairs
        from shared.pairs import attach_frames, bridge_components

        pairs, found = resolve_pairs(ds, pairs)
        source = source or found
        n_keyframes = len(pairs.keyframes)
        pairs = bridge_components(attach_frames(pairs, ds.names, ds.names))
    cfg = AlignConfig(solver=args.solver)
    res = align_dataset(ds, pairs, args.route, args.backend, args.poses, args.max_size, cfg,
                        progress=not args.quiet, mapper=args.mapper)
    if source:
        res.stats["pairs_source"] = source
    res.stats["views"] = args.views
    if n_keyframes is not None:
        res.stats["n_keyframes"] = n_keyframes
    write_alignment(res, out, ds)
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
                                   "selector)")
    p.add_argument("--route", default="sfm", choices=["sfm", "pointmaps"])
    p.add_argument("--backend", default="stereo", help="stereo | depth | onnx:MODEL.onnx (route pointmaps)")
    p.add_argument("--poses", default="none", choices=["none", "prior", "given"])
    p.add_argument("--views", default="all", choices=["all", "keyframes"],
                   help="all (default): pose every image, each frame outside the pair graph paired with its "
                        "neighbouring keyframes (as in `run`); keyframes: only the pair graph's")
    p.add_argument("--max-size", type=int, default=512)
    p.add_argument("--solver", default="closed", choices=["closed", "adam"], help="Eq. 10 solver")
    p.add_argument("--mapper", default="incremental", choices=["incremental", "global"], help="route sfm")
    p.add_argument("--intrinsics", help="fx,fy,cx,cy[,k1,k2,p1,p2] for a plain image folder")
    add_strict_arg(p)
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=_align)
    e = sub.add_parser("export-onnx", help="export DUSt3R/MASt3R (your own install and checkpoint) to ONNX")
    e.add_argument("--checkpoint", required=True)
    e.add_argument("--arch", required=True, choices=["dust3r", "mast3r"])
    e.add_argument("--size", type=int, default=512)
    e.add_argument("--out", help="output .onnx (default: beside the checkpoint)")
    e.add_argument("--shape", help="input HxW of the exported model (multiples of 16; default 384x512 for "
                                   "--size 512; fox portrait frames need 512x288)")
    e.set_defaults(func=_export)
