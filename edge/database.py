"""Inverted-index database of BoW vectors: word -> (entry, weight) postings, queried with the L1 score (Eq. 4).

For L1-normalised non-negative vectors ``s(a, b) = sum_w min(a_w, b_w)``, so a query touches only the
postings of its own words: the cost grows with the words of the query and the entries that share them,
not with the size of the database.
"""

from __future__ import annotations

import numpy as np

from edge.vocabulary import BowVector, score


class Database:
    """Entries are added in order and keep their index (``0, 1, ...``)."""

    def __init__(self) -> None:
        self._postings: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # word -> (entries, weights)
        self._vectors: list[BowVector] = []

    def __len__(self) -> int:
        return len(self._vectors)

    def vector(self, entry: int) -> BowVector:
        return self._vectors[entry]

    def add(self, v: BowVector) -> int:
        """Store ``v``; returns its entry index."""
        e = len(self._vectors)
        for w, x in zip(v.ids.tolist(), v.weights.tolist(), strict=True):
            p = self._postings.get(w)
            if p is None:
                self._postings[w] = (np.array([e], np.int64), np.array([x]))
            else:
                self._postings[w] = (np.append(p[0], e), np.append(p[1], x))
        self._vectors.append(v)
        return e

    def scores(self, v: BowVector) -> np.ndarray:
        """Eq. 4 score of ``v`` against every entry (zeros for entries without a common word)."""
        ents, vals, xs, lens = [], [], [], []
        get = self._postings.get
        for w, x in zip(v.ids.tolist(), v.weights.tolist(), strict=True):
            p = get(w)
            if p is not None:
                ents.append(p[0])
                vals.append(p[1])
                xs.append(x)
                lens.append(len(p[0]))
        if not ents:
            return np.zeros(len(self._vectors))
        mins = np.minimum(np.concatenate(vals), np.repeat(xs, lens))
        return np.bincount(np.concatenate(ents), weights=mins, minlength=len(self._vectors))

    def scores_reference(self, v: BowVector) -> np.ndarray:
        """Brute-force twin of :meth:`scores`: Eq. 4 against each stored vector in turn."""
        return np.array([score(v, u) for u in self._vectors])

    def query(self, v: BowVector, max_results: int = 10, exclude: set[int] | None = None) -> list[tuple[int, float]]:
        """Best ``max_results`` entries by score (highest first, ties by lower index), skipping ``exclude``."""
        s = self.scores(v)
        if exclude:
            s[list(exclude)] = -1.0
        order = np.lexsort((np.arange(len(s)), -s))
        return [(int(i), float(s[i])) for i in order[:max_results] if s[i] > 0]
