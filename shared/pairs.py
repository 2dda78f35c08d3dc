"""The pair graph the selector emits and the server consumes (``pairs.json``)."""

from __future__ import annotations

import json
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

from shared.errors import InputError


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
        adj = self.adjacency()
        seen: set[int] = set()
        comps = []
        for s in range(len(self.keyframes)):
            if s in seen:
                continue
            stack, comp = [s], []
            seen.add(s)
            while stack:
                u = stack.pop()
                comp.append(u)
                for v in adj[u]:
                    if v not in seen:
                        seen.add(v)
                        stack.append(v)
            comps.append(sorted(comp))
        return sorted(comps, key=len, reverse=True)

    def is_connected(self) -> bool:
        return len(self.keyframes) <= 1 or len(self.components()) == 1

    def to_dict(self) -> dict:
        return {"keyframes": list(self.keyframes), "pairs": [[i, j] for i, j in self.pairs],
                "ms_per_frame": float(self.ms_per_frame), "strategy": self.strategy, "params": self.params,
                **self.extra}

    def save(self, path: str | Path) -> None:
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(json.dumps(self.to_dict(), indent=2))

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
