"""The pair graph the selector emits and the server consumes: :class:`PairSet` (``pairs.json``, its one reader
and writer) and every builder of pairs, so each policy lives here once: the fixed strategies
(:func:`strategy_pairs`: ``complete``, ``swin-K``), joining components along the flight
(:func:`bridge_components`), attaching frames to their keyframes (:func:`attach_frames`), the graph the alignment
poses (:func:`pose_graph`) and the SfM mapper's retrieval pairs for unregistered views (:func:`retrieval_pairs`).
The Match Selector (``edge.selector``) makes the ``bow`` graph from images."""

from __future__ import annotations

import json
import re
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from shared.errors import InputError
from shared.files import write_json

if TYPE_CHECKING:
    import numpy as np


class _DisjointSets:
    """Union-find over ``0..n-1`` (path halving), started from the edges ``pairs``."""

    def __init__(self, n: int, pairs: list[tuple[int, int]] = ()) -> None:
        self.parent = list(range(n))
        for i, j in pairs:
            self.union(i, j)

    def find(self, a: int) -> int:
        parent = self.parent
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    def union(self, a: int, b: int) -> bool:
        """Join the sets of ``a`` and ``b``; False when they were one already."""
        ra, rb = self.find(a), self.find(b)
        if ra == rb:
            return False
        self.parent[ra] = rb
        return True


def pair_components(n: int, pairs: list[tuple[int, int]]) -> list[list[int]]:
    """Connected components of a pair graph over ``n`` views (largest first)."""
    sets = _DisjointSets(n, pairs)
    comps: dict[int, list[int]] = {}
    for v in range(n):
        comps.setdefault(sets.find(v), []).append(v)
    return sorted(comps.values(), key=lambda c: (-len(c), c[0]))


@dataclass
class PairSet:
    """Keyframes (image names, flight order) and unordered pairs ``(i, j)``, ``i < j``, indices into them."""

    keyframes: list[str]
    pairs: list[tuple[int, int]]
    strategy: str = "bow"
    params: dict = field(default_factory=dict)
    ms_per_frame: float = 0.0
    extra: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = len(self.keyframes)
        seen = set()
        clean = []
        for q in self.pairs:
            if len(q) != 2:
                raise InputError(f"pair {q!r} is not [i, j]")
            i, j = sorted((int(q[0]), int(q[1])))
            if i == j or not (0 <= i < n and 0 <= j < n):
                raise InputError(f"pair {list(q)} is out of range or a self pair (keyframes: {n})")
            if (i, j) not in seen:
                seen.add((i, j))
                clean.append((i, j))
        self.pairs = sorted(clean)

    def adjacency(self) -> dict[int, set[int]]:
        adj: dict[int, set[int]] = defaultdict(set)
        for i, j in self.pairs:
            adj[i].add(j)
            adj[j].add(i)
        return adj

    def components(self) -> list[list[int]]:
        """Connected components of the pair graph over all keyframes (largest first)."""
        return pair_components(len(self.keyframes), self.pairs)

    def is_connected(self) -> bool:
        return len(self.keyframes) <= 1 or len(self.components()) == 1

    def without(self, names: set[str] | list[str]) -> PairSet:
        """The pair graph less the keyframes ``names`` (e.g. frames whose files were skipped as broken) and every
        pair that touches them; the others keep their order."""
        drop = set(names)
        keep = [k for k, n in enumerate(self.keyframes) if n not in drop]
        if len(keep) == len(self.keyframes):
            return self
        remap = {k: r for r, k in enumerate(keep)}
        return PairSet([self.keyframes[k] for k in keep],
                       [(remap[i], remap[j]) for i, j in self.pairs if i in remap and j in remap],
                       self.strategy, dict(self.params), self.ms_per_frame, dict(self.extra))

    def to_dict(self) -> dict:
        return {"keyframes": list(self.keyframes), "pairs": [[i, j] for i, j in self.pairs],
                "ms_per_frame": float(self.ms_per_frame), "strategy": self.strategy, "params": self.params,
                **self.extra}

    def save(self, path: str | Path) -> None:
        """Write ``pairs.json`` (atomically: a reader never sees half of it)."""
        write_json(path, self.to_dict())

    @classmethod
    def load(cls, path: str | Path) -> PairSet:
        p = Path(path)
        if p.is_dir():
            p = p / "pairs.json"
        if not p.is_file():
            raise InputError(f"pairs file not found: {p}")
        try:
            d = json.loads(p.read_text())
        except ValueError as e:
            raise InputError(f"{p}: not valid JSON ({e})") from e
        if not isinstance(d, dict) or not isinstance(d.get("keyframes"), list) or not isinstance(
                d.get("pairs"), list):
            raise InputError(f"{p}: needs 'keyframes' and 'pairs' lists")
        known = {"keyframes", "pairs", "strategy", "params", "ms_per_frame"}
        try:
            return cls(list(d["keyframes"]), [tuple(q) for q in d["pairs"]], d.get("strategy", "unknown"),
                       d.get("params", {}), float(d.get("ms_per_frame", 0.0)),
                       {k: v for k, v in d.items() if k not in known})
        except (TypeError, ValueError) as e:
            raise InputError(f"{p}: {e}") from e


def complete_pairs(n: int) -> list[tuple[int, int]]:
    """Every unordered pair of ``n`` views (the complete graph)."""
    return [(i, j) for i in range(n) for j in range(i + 1, n)]


def sliding_window_pairs(n: int, k: int) -> list[tuple[int, int]]:
    """Each view paired with its next ``k`` views in sequence order."""
    return [(i, j) for i in range(n) for j in range(i + 1, min(n, i + k + 1))]


def bridge_components(ps: PairSet) -> PairSet:
    """Join a fragmented pair graph along the flight: consecutive keyframes (flight order) that lie in different
    components are paired, which adds exactly ``components - 1`` pairs (listed in ``extra["bridged_pairs"]``);
    a connected graph is returned as it is.

    The selector forms no pair for a keyframe without a reference (a blank wall, a fast turn), and alignment
    needs one connected graph; consecutive keyframes of a continuous flight overlap (median depth overlap
    0.71 at the 0.25 s frame period, ``benchmarks/explore.py --pairs``). Used onboard (the mission's pairs.json)
    and by the server's select stage."""
    n = len(ps.keyframes)
    sets = _DisjointSets(n, ps.pairs)
    added = [(i, i + 1) for i in range(n - 1) if sets.union(i, i + 1)]
    if not added:
        return ps
    extra = dict(ps.extra)
    extra["bridged_pairs"] = [list(q) for q in added]
    return PairSet(list(ps.keyframes), list(ps.pairs) + added, ps.strategy, ps.params, ps.ms_per_frame, extra)


STRATEGIES = "bow | complete | swin-K"


def parse_strategy(strategy: str) -> tuple[str, int]:
    """``"bow"``, ``"complete"`` or ``"swin-K"`` (K >= 1) to ``(kind, K)``."""
    s = strategy.strip().lower()
    if s in ("bow", "complete"):
        return s, 0
    m = re.fullmatch(r"swin-(\d+)", s)
    if m and int(m.group(1)) >= 1:
        return "swin", int(m.group(1))
    raise InputError(f"--strategy {strategy!r}: expected {STRATEGIES}")


def strategy_pairs(names: list[str], strategy: str) -> PairSet | None:
    """The pair graph of a fixed strategy over frames ``names`` (every frame a keyframe): ``complete`` or
    ``swin-K``; None for ``bow``, which needs the Match Selector (images, :mod:`edge.select`)."""
    kind, k = parse_strategy(strategy)
    if kind == "complete":
        return PairSet(list(names), complete_pairs(len(names)), "complete", {}, 0.0)
    if kind == "swin":
        return PairSet(list(names), sliding_window_pairs(len(names), k), f"swin-{k}", {"window": k}, 0.0)
    return None


def attach_frames(ps: PairSet, order: list[str], frames: list[str], neighbours: int = 2) -> PairSet:
    """Add the frames ``frames`` (names) to the graph, each (unless it is a keyframe already) paired with the
    keyframes just before and after it in flight order ``order`` (every frame's name, in order; ``neighbours=1``:
    only the nearer of the two, the earlier on a tie); keyframes stay in flight order. Used so the alignment poses
    frames the selector skipped (``views="all"``) and the held-out views (registered as the peer's SfM does).
    ``extra["registered_test_views"]`` is set."""
    rank = {n: k for k, n in enumerate(order)}
    kf = list(ps.keyframes)
    pairs = list(ps.pairs)
    for name in frames:
        if name in kf:
            continue
        t = rank[name]
        kf.append(name)
        ti = len(kf) - 1
        before = [k for k, n in enumerate(kf[:-1]) if rank[n] < t]
        after = [k for k, n in enumerate(kf[:-1]) if rank[n] > t]
        cands = [c for c in (max(before, key=lambda k: rank[kf[k]], default=None),
                             min(after, key=lambda k: rank[kf[k]], default=None)) if c is not None]
        if neighbours == 1 and len(cands) == 2:
            cands = [min(cands, key=lambda k: (abs(rank[kf[k]] - t), rank[kf[k]]))]
        pairs.extend((cand, ti) for cand in cands)
    new_order = sorted(range(len(kf)), key=lambda k: rank[kf[k]])
    remap = {old: new for new, old in enumerate(new_order)}
    out = PairSet([kf[k] for k in new_order], [(remap[i], remap[j]) for i, j in pairs], ps.strategy, ps.params,
                  ps.ms_per_frame, dict(ps.extra))
    out.extra["registered_test_views"] = True
    return out


def pose_graph(ps: PairSet, order: list[str], attach: list[str] | None = None, neighbours: int = 2
               ) -> tuple[PairSet, int]:
    """The graph the alignment poses: ``ps`` with the frames ``attach`` (names) attached to their neighbouring
    keyframes in flight order ``order`` (:func:`attach_frames`, ``neighbours`` each; none when ``attach`` is None),
    then its components bridged along the flight (:func:`bridge_components`). Returns it and the number of bridging
    pairs added. The one policy of ``exploregs run``'s select stage and ``exploregs align --align.views all``."""
    out = attach_frames(ps, order, attach, neighbours) if attach is not None else ps
    bridged = bridge_components(out)
    return bridged, len(bridged.pairs) - len(out.pairs)


def retrieval_pairs(sim: np.ndarray, queries: list[int], pairs: list[tuple[int, int]], k: int
                    ) -> list[tuple[int, int]]:
    """Retrieval pairs for views the mapper could not register: each query view with its ``k`` most similar
    other views (row ``a`` of the similarity matrix ``sim`` scores query ``queries[a]`` against every view),
    skipping pairs already in ``pairs``; sorted unordered pairs ``(i, j)``, ``i < j``."""
    import numpy as np

    have = {tuple(sorted(q)) for q in pairs}
    out: set[tuple[int, int]] = set()
    for a, u in enumerate(queries):
        added = 0
        for x in (int(x) for x in np.argsort(-sim[a], kind="stable")):
            if x == u:
                continue
            q = (min(u, x), max(u, x))
            if q in have or q in out:
                continue
            out.add(q)
            added += 1
            if added >= k:
                break
    return sorted(out)


def held_out(n: int, test_every: int, most: int = 0) -> list[int]:
    """Indices of the held-out (test) views among ``n`` frames in file order: every ``test_every``-th (i % k == 0),
    thinned evenly over the sequence to ``most`` of them when there are more (0: all); none when ``test_every`` is
    0 or there are fewer than ``test_every + 2`` frames (so something trains)."""
    if not (test_every and test_every > 0 and n >= test_every + 2):
        return []
    grid = list(range(0, n, test_every))
    if most <= 0 or len(grid) <= most:
        return grid
    if most == 1:
        return [grid[len(grid) // 2]]
    return [grid[round(k * (len(grid) - 1) / (most - 1))] for k in range(most)]
