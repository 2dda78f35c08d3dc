"""``exploregs datasets ...`` subcommands."""

from __future__ import annotations

import argparse
import json


def add_dataset_args(p: argparse.ArgumentParser, max_size: int | None = None) -> None:
    """The arguments every dataset-reading command shares."""
    p.add_argument("dataset", help="transforms.json, a COLMAP model folder, or a folder of images")
    p.add_argument("--intrinsics", default=None, help="fx,fy,cx,cy[,k1,k2,p1,p2] for a plain image folder")
    p.add_argument("--max-size", type=int, default=max_size, help="long image side in pixels")
    add_strict_arg(p)


def add_strict_arg(p: argparse.ArgumentParser) -> None:
    """``--strict``: a broken image file stops the command before any work (default: skipped and listed)."""
    p.add_argument("--strict", action="store_true",
                   help="fail at once, naming every broken image file (default: skip them and list them in the "
                        "log and the outputs' skipped_files)")


def register(sub: argparse._SubParsersAction) -> None:
    ds = sub.add_parser("datasets", help="inspect datasets")
    dsub = ds.add_subparsers(dest="datasets_command", metavar="ACTION", required=True)
    ins = dsub.add_parser("inspect", help="image count, resolution, intrinsics, poses, depth")
    add_dataset_args(ins)
    ins.add_argument("--json", action="store_true", help="print JSON")
    ins.set_defaults(func=_inspect)


def _inspect(args: argparse.Namespace) -> int:
    from shared.datasets import open_dataset, summarize

    ds = open_dataset(args.dataset, args.intrinsics, args.strict)
    info = summarize(ds, args.max_size)
    if args.json:
        print(json.dumps(info, indent=2))
    else:
        for k, v in info.items():
            print(f"{k:>12}: {v}")
    return 0
