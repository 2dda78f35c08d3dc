"""Dataset-level pair selection: a dataset's frames, in file order, as a flight sequence -> a PairSet."""

from __future__ import annotations

import time

from edge.selector import FrameGeometry, MatchSelector, SelectorConfig
from edge.vocabulary import Vocabulary
from shared.datasets import Dataset
from shared.errors import InputError
from shared.pairs import PairSet, parse_strategy, strategy_pairs

__all__ = ["select_pairs", "parse_strategy"]


def select_pairs(dataset: Dataset, strategy: str = "bow", max_size: int | None = 640,
                 config: SelectorConfig | None = None, progress: bool = True,
                 vocabulary: Vocabulary | None = None) -> PairSet:
    """Keyframes and pairs of ``dataset`` by ``strategy``: ``bow`` streams every frame through the
    :class:`~edge.selector.MatchSelector` (images at long side ``max_size``; with their depth and poses where the
    dataset has both, for ``hold_share``); ``complete`` and ``swin-K`` keep
    every frame as a keyframe and pair all frames, or each frame with its next K. A missing or unreadable
    image file raises :class:`InputError` naming it."""
    names = dataset.names
    fixed = strategy_pairs(names, strategy)
    if not names:
        raise InputError(f"dataset {dataset.root} has no frames")
    extra = {"skipped_files": list(dataset.skipped)}  # the broken files the dataset reader left out
    if fixed is not None:
        fixed.extra.update(extra)
        return fixed
    sel = MatchSelector(config, vocabulary)
    it = range(len(dataset))
    bar = None
    if progress:
        from shared.progress import progress as make_bar

        bar = make_bar(total=len(dataset), desc="select", unit="frame")
    t0 = time.perf_counter()
    geometry = sel.config.hold_share > 0 and dataset.has_depth and dataset.has_poses
    poses = dataset.poses() if geometry else None
    for i in it:
        img = dataset.image(i, max_size)
        geo = FrameGeometry(dataset.camera(i, max_size), poses[i], dataset.depth(i, max_size)) if geometry else None
        sel.add_frame(img, names[i], geo)
        if bar is not None:
            bar.update(1)
            bar.set_postfix(keyframes=len(sel.keyframes), pairs=len(sel.pairs), refresh=False)
    if bar is not None:
        bar.close()
    ps = sel.pair_set()
    ps.params["max_size"] = max_size
    ps.extra["wall_s"] = time.perf_counter() - t0
    ps.extra.update(extra)
    return ps
