"""``exploregs select`` (pairs.json from a dataset) and ``exploregs vocab train`` (a BoW vocabulary)."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    from edge.config import VocabConfig
    from shared.cli import add_strict_arg
    from shared.config import add_config_args, add_dataclass_args
    from shared.selection import SelectConfig

    p = sub.add_parser("select", help="keyframes and pairs of a dataset (writes DIR/pairs.json, DIR/config.json)")
    p.add_argument("dataset", help="transforms.json, a COLMAP model folder, or a folder of images")
    p.add_argument("--intrinsics", default=None, help="fx,fy,cx,cy[,k1,k2,p1,p2] for a plain image folder")
    p.add_argument("--out", required=True, help="output folder (pairs.json is written there)")
    p.add_argument("--vocab", default=None, help="vocabulary .npz (default: the shipped edge/data/vocab.npz)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_strict_arg(p)
    add_config_args(p, SelectConfig)
    p.set_defaults(func=_select)

    v = sub.add_parser("vocab", help="bag-of-words vocabularies")
    vsub = v.add_subparsers(dest="vocab_command", metavar="ACTION", required=True)
    t = vsub.add_parser("train", help="train a k-majority vocabulary on images (deterministic with --seed)")
    t.add_argument("images", nargs="+", help="image files or folders (searched recursively, sorted)")
    t.add_argument("--out", required=True, help="vocabulary .npz to write")
    t.add_argument("--quiet", action="store_true", help="no progress bar")
    add_dataclass_args(t, VocabConfig)
    t.set_defaults(func=_vocab_train)


def _select(args: argparse.Namespace) -> int:
    from edge.select import select_pairs
    from edge.vocabulary import Vocabulary
    from shared.config import from_args, write_config
    from shared.datasets import open_dataset
    from shared.files import out_dir
    from shared.selection import SelectConfig

    cfg = from_args(SelectConfig, args)
    ds = open_dataset(args.dataset, args.intrinsics, args.strict)
    out = out_dir(args.out)
    voc = Vocabulary.load(args.vocab) if args.vocab else None
    ps = select_pairs(ds, cfg.strategy, cfg.max_size, cfg.selector, progress=not args.quiet, vocabulary=voc)
    ps.save(out / "pairs.json")
    write_config(cfg, out)
    skipped = f", {len(ds.skipped)} broken file(s) skipped (pairs.json: skipped_files)" if ds.skipped else ""
    print(f"{ps.strategy}: {len(ps.keyframes)} keyframes of {len(ds)} frames, {len(ps.pairs)} pairs, "
          f"{ps.ms_per_frame:.1f} ms/frame{skipped} -> {out / 'pairs.json'}")
    return 0


def _vocab_train(args: argparse.Namespace) -> int:
    from edge.config import VocabConfig
    from edge.vocabulary import train_from_images
    from shared.config import from_args
    from shared.errors import InputError
    from shared.images import IMAGE_SUFFIXES

    paths: list[Path] = []
    for a in args.images:
        p = Path(a)
        if p.is_dir():
            paths += sorted(f for f in p.rglob("*") if f.is_file() and f.suffix.lower() in IMAGE_SUFFIXES)
        elif p.is_file():
            paths.append(p)
        else:
            raise InputError(f"training image not found: {p}")
    if not paths:
        raise InputError(f"no images found in {args.images}")
    voc = train_from_images(paths, from_args(VocabConfig, args), progress=not args.quiet)
    voc.save(args.out)
    size = Path(args.out).stat().st_size
    print(f"vocabulary: {voc.n_words} words (k={voc.k}, L={voc.levels}) from {voc.meta['n_images']} views, "
          f"{size / 1e6:.1f} MB -> {args.out}")
    return 0
