"""Bag-of-Binary-Words vocabulary: a hierarchical k-majority tree over 256-bit BRIEF descriptors (DBoW2 style).

The tree has branching factor ``k`` and at most ``L`` levels below the root. Each node holds a binary centre;
a descriptor descends from the root by taking, at every level, the child whose centre is nearest in Hamming
distance (the first one on ties). The leaf it reaches is its *word*. Training clusters the descriptors of a
node with k-majority (k-means++ seeding under Hamming distance, then assign / bitwise-majority update until
stable), recursively; a node with at most ``k`` descriptors, or at depth ``L``, becomes a leaf. Word weights
are tf-idf: ``idf_w = log(N / N_w)`` over the N training images, ``N_w`` of which contain word w; a frame's
vector holds ``tf * idf`` per word and is L1-normalised.

The score of Eq. 4, ``s(a, b) = 1 - 1/2 |a/|a| - b/|b||_1``, equals ``sum_w min(a_w, b_w)`` for non-negative
L1-normalised vectors (1 for identical vectors, 0 for vectors without a common word).

File format (``numpy.savez_compressed``, see :meth:`Vocabulary.save`):

=================  ==============  ===============================================================
key                dtype / shape   meaning
=================  ==============  ===============================================================
``format``         str             ``"exploregs-bow-v1"``
``k``, ``levels``  int64 scalars   branching factor and depth limit
``centers``        uint8 (M, 32)   node centres; row 0 is the root (unused, zeros)
``first_child``    int32 (M,)      id of a node's first child (its children are contiguous), ``-1`` at leaves
``n_children``     int32 (M,)      number of children (0 at leaves, at most ``k``)
``word_of_node``   int32 (M,)      word id of each leaf node, ``-1`` for inner nodes
``idf``            float32 (W,)    idf weight of each word (W = number of leaves)
``meta``           str             JSON: descriptor, seed, training images, ...
=================  ==============  ===============================================================
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from edge.config import VocabConfig
from shared.errors import InputError

FORMAT = "exploregs-bow-v1"
DEFAULT_PATH = Path(__file__).resolve().parent / "data" / "vocab.npz"


@dataclass
class BowVector:
    """Sparse L1-normalised bag-of-words vector: sorted word ids and their (positive) weights."""

    ids: np.ndarray  # int32, sorted, unique
    weights: np.ndarray  # float64, sum 1 (or empty)

    def __len__(self) -> int:
        return len(self.ids)

    def dense(self, n_words: int) -> np.ndarray:
        v = np.zeros(n_words)
        v[self.ids] = self.weights
        return v


def hamming(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamming distances between uint8 descriptor arrays broadcast along all but the last (byte) axis."""
    return np.bitwise_count(np.bitwise_xor(a, b)).sum(axis=-1, dtype=np.int32)


def _as_u64(d: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(d, dtype=np.uint8).view(np.uint64)


def score(a: BowVector, b: BowVector) -> float:
    """Eq. 4, the L1 score of two normalised BoW vectors, via their common words."""
    if not len(a) or not len(b):
        return 0.0
    _, ia, ib = np.intersect1d(a.ids, b.ids, assume_unique=True, return_indices=True)
    return float(np.minimum(a.weights[ia], b.weights[ib]).sum())


def score_reference(a: np.ndarray, b: np.ndarray) -> float:
    """Eq. 4 literally on dense vectors: ``1 - 1/2 |a/|a|_1 - b/|b|_1|_1`` (0 when either is empty)."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    na, nb = np.abs(a).sum(), np.abs(b).sum()
    if na == 0 or nb == 0:
        return 0.0
    return float(1.0 - 0.5 * np.abs(a / na - b / nb).sum())


@dataclass
class Vocabulary:
    """A trained k-majority tree with tf-idf word weights (see the module docstring for the layout)."""

    k: int
    levels: int
    centers: np.ndarray
    first_child: np.ndarray
    n_children: np.ndarray
    word_of_node: np.ndarray
    idf: np.ndarray
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.centers = np.ascontiguousarray(self.centers, np.uint8)
        self.first_child = np.ascontiguousarray(self.first_child, np.int32)
        self.n_children = np.ascontiguousarray(self.n_children, np.int32)
        self.word_of_node = np.ascontiguousarray(self.word_of_node, np.int32)
        self.idf = np.ascontiguousarray(self.idf, np.float64)
        m = len(self.centers)
        nc, fc = self.n_children, self.first_child
        ok = (self.centers.ndim == 2 and self.centers.shape[1] == 32 and fc.shape == (m,) and nc.shape == (m,)
              and self.word_of_node.shape == (m,) and m >= 1 and nc.min(initial=0) >= 0
              and nc.max(initial=0) <= self.k and np.all((nc == 0) | ((fc > 0) & (fc + nc <= m)))
              and np.array_equal(nc == 0, self.word_of_node >= 0)
              and len(self.idf) == int(self.word_of_node.max(initial=-1)) + 1)
        if not ok:
            raise InputError("vocabulary arrays are inconsistent (centers/first_child/n_children/word_of_node/idf)")
        self._c64 = _as_u64(self.centers)
        # padded k-wide child table: absent children point at node 0 and get an impossible distance
        j = np.arange(self.k)
        self._has = j[None, :] < nc[:, None]
        self._ch = np.where(self._has, fc[:, None] + j[None, :], 0).astype(np.int32)
        self._leaf = nc == 0
        self._pen = np.where(self._has, 0, 1024).astype(np.int16)  # absent children never win
        # per inner node, its children's centres side by side: one contiguous gather per descriptor and level
        inner = np.flatnonzero(~self._leaf)
        self._row = np.full(m, -1, np.int64)
        self._row[inner] = np.arange(len(inner))
        self._cc = np.ascontiguousarray(self._c64[self._ch[inner]])  # (inner, k, 4) uint64
        self._chi = self._ch[inner]
        self._peni = self._pen[inner]

    def children(self, node: int) -> range:
        """Child node ids of ``node`` (empty at a leaf)."""
        f, n = int(self.first_child[node]), int(self.n_children[node])
        return range(f, f + n)

    @property
    def n_words(self) -> int:
        return len(self.idf)

    # ------------------------------------------------------------------------------------ transform

    def words(self, descriptors: np.ndarray) -> np.ndarray:
        """Word id of each Nx32 uint8 descriptor (vectorised: one level of the tree at a time)."""
        return self.words_and_nodes(descriptors)[0]

    def words_and_nodes(self, descriptors: np.ndarray, level: int = 2) -> tuple[np.ndarray, np.ndarray]:
        """Word ids and the node each descriptor passed at depth ``level`` (its leaf where the tree is
        shallower): descriptors that share that node are candidate matches (DBoW2's direct index)."""
        d = _check_desc(descriptors)
        d64 = _as_u64(d)
        node = np.zeros(len(d), np.int64)
        at_level = None
        for depth in range(self.levels):
            act = np.flatnonzero(~self._leaf[node])
            if not len(act):
                break
            r = self._row[node[act]]
            x = np.bitwise_count(d64[act, None, :] ^ self._cc[r])  # (n, k, 4) popcounts of 64-bit words
            dist = x[..., 0].astype(np.int16) + x[..., 1] + x[..., 2] + x[..., 3] + self._peni[r]
            node[act] = self._chi[r, dist.argmin(1)]
            if depth + 1 == level:
                at_level = node.copy()
        return self.word_of_node[node], (node.copy() if at_level is None else at_level)

    def words_reference(self, descriptors: np.ndarray) -> np.ndarray:
        """Slow obvious twin of :meth:`words`: one descriptor at a time, Python integers for Hamming."""
        d = _check_desc(descriptors)
        cent = [int.from_bytes(c.tobytes(), "little") for c in self.centers]
        out = np.empty(len(d), np.int32)
        for n, row in enumerate(d):
            x = int.from_bytes(row.tobytes(), "little")
            node = 0
            while self.word_of_node[node] < 0:
                best, best_d = -1, 1 << 30
                for c in self.children(node):
                    dist = bin(x ^ cent[c]).count("1")
                    if dist < best_d:
                        best, best_d = int(c), dist
                node = best
            out[n] = self.word_of_node[node]
        return out

    def bow_from_words(self, words: np.ndarray) -> BowVector:
        """tf-idf weights of a word list, L1-normalised (words with zero idf are dropped)."""
        if not len(words):
            return BowVector(np.zeros(0, np.int32), np.zeros(0))
        ids, counts = np.unique(words, return_counts=True)
        w = counts / len(words) * self.idf[ids]
        keep = w > 0
        ids, w = ids[keep].astype(np.int32), w[keep]
        s = w.sum()
        return BowVector(ids, w / s if s > 0 else w)

    def transform(self, descriptors: np.ndarray) -> BowVector:
        """BoW vector of a frame's descriptors (the fast path)."""
        return self.bow_from_words(self.words(descriptors))

    def transform_reference(self, descriptors: np.ndarray) -> np.ndarray:
        """Dense BoW vector computed the slow obvious way (reference for tests)."""
        words = self.words_reference(descriptors)
        v = np.zeros(self.n_words)
        for w in words:
            v[w] += 1.0
        if len(words):
            v = v / len(words) * self.idf
        s = v.sum()
        return v / s if s > 0 else v

    # ------------------------------------------------------------------------------------ files

    def save(self, path: str | Path) -> None:
        """Write the documented ``.npz`` file (deterministic content)."""
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        with open(p, "wb") as f:
            np.savez_compressed(f, format=np.array(FORMAT), k=np.int64(self.k), levels=np.int64(self.levels),
                                centers=self.centers, first_child=self.first_child,
                                n_children=self.n_children, word_of_node=self.word_of_node,
                                idf=self.idf.astype(np.float32), meta=np.array(json.dumps(self.meta, sort_keys=True)))

    @classmethod
    def load(cls, path: str | Path) -> Vocabulary:
        """Read a vocabulary written by :meth:`save`; :class:`InputError` naming the file otherwise."""
        p = Path(path)
        if not p.is_file():
            raise InputError(f"vocabulary file not found: {p}")
        try:
            with np.load(p, allow_pickle=False) as z:
                if str(z["format"]) != FORMAT:
                    raise InputError(f"{p}: not an {FORMAT} vocabulary (format {str(z['format'])!r})")
                return cls(int(z["k"]), int(z["levels"]), z["centers"], z["first_child"], z["n_children"],
                           z["word_of_node"], z["idf"], json.loads(str(z["meta"])))
        except (OSError, KeyError, ValueError) as e:
            raise InputError(f"{p}: not a readable vocabulary file ({e})") from e


_DEFAULT: Vocabulary | None = None


def default_vocabulary() -> Vocabulary:
    """The vocabulary shipped in the package (``edge/data/vocab.npz``, see ``edge/data/VOCAB.md``), cached."""
    global _DEFAULT
    if _DEFAULT is None:
        _DEFAULT = Vocabulary.load(DEFAULT_PATH)
    return _DEFAULT


def _check_desc(descriptors: np.ndarray) -> np.ndarray:
    d = np.asarray(descriptors)
    if d.size == 0:
        return np.zeros((0, 32), np.uint8)
    if d.dtype != np.uint8 or d.ndim != 2 or d.shape[1] != 32:
        raise InputError(f"descriptors must be Nx32 uint8 (256-bit BRIEF), got {d.dtype} {d.shape}")
    return np.ascontiguousarray(d)


# ---------------------------------------------------------------------------------------- training


def _majority(d: np.ndarray) -> np.ndarray:
    """Bitwise majority of uint8 descriptors (ties -> 0, as DBoW2)."""
    bits = np.unpackbits(d, axis=1)
    return np.packbits(bits.sum(0, dtype=np.int64) * 2 > len(d))


def kmajority(d: np.ndarray, k: int, rng: np.random.Generator, max_iter: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """Cluster uint8 descriptors into at most ``k`` groups; returns (centres, assignment)."""
    n = len(d)
    d64 = _as_u64(d)
    first = int(rng.integers(n))
    idx = [first]
    mind = np.bitwise_count(d64 ^ d64[first]).sum(-1).astype(np.float64)
    for _ in range(1, k):  # k-means++ seeding under Hamming distance
        p = mind ** 2
        if p.sum() <= 0:
            break
        c = int(rng.choice(n, p=p / p.sum()))
        idx.append(c)
        mind = np.minimum(mind, np.bitwise_count(d64 ^ d64[c]).sum(-1))
    centers = d[idx].copy()
    assign = np.full(n, -1)
    for _ in range(max_iter):
        dist = np.bitwise_count(d64[:, None, :] ^ _as_u64(centers)[None]).sum(-1)
        new = dist.argmin(1)
        if np.array_equal(new, assign):
            break
        assign = new
        centers = np.stack([_majority(d[assign == c]) if np.any(assign == c) else centers[c]
                            for c in range(len(centers))])
    used = np.unique(assign)  # drop empty clusters, renumber
    remap = np.full(len(centers), -1)
    remap[used] = np.arange(len(used))
    return centers[used], remap[assign]


def train_vocabulary(descriptor_sets: list[np.ndarray], k: int, levels: int, seed: int = 0,
                     meta: dict | None = None, progress: bool = False) -> Vocabulary:
    """Train a vocabulary from per-image descriptor arrays (the images also define the idf weights)."""
    if k < 2 or levels < 1:
        raise InputError(f"vocabulary needs k >= 2 and levels >= 1, got k={k}, levels={levels}")
    sets = [_check_desc(d) for d in descriptor_sets]
    sets = [d for d in sets if len(d)]
    if not sets:
        raise InputError("no descriptors to train a vocabulary on")
    all_d = np.concatenate(sets)
    if len(all_d) < k:
        raise InputError(f"only {len(all_d)} descriptors: need at least k={k}")
    rng = np.random.default_rng(seed)
    centers = [np.zeros(32, np.uint8)]
    children: list[list[int]] = [[]]
    queue = [(0, np.arange(len(all_d)), 0)]  # breadth first: (node, member rows, depth)
    bar = None
    if progress:
        from shared.progress import progress

        bar = progress(desc="vocab nodes", unit="node")
    while queue:
        node, rows, depth = queue.pop(0)
        if depth >= levels or len(rows) <= k:
            continue
        cen, assign = kmajority(all_d[rows], k, rng)
        if len(cen) < 2:
            continue
        for c in range(len(cen)):
            cid = len(centers)
            centers.append(cen[c])
            children.append([])
            children[node].append(cid)
            queue.append((cid, rows[assign == c], depth + 1))
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    m = len(centers)
    n_ch = np.array([len(c) for c in children], np.int32)
    first = np.array([c[0] if c else -1 for c in children], np.int32)
    assert all(c == list(range(c[0], c[0] + len(c))) for c in children if c)  # contiguous by construction
    is_leaf = n_ch == 0
    word_of_node = np.full(m, -1, np.int32)
    word_of_node[is_leaf] = np.arange(int(is_leaf.sum()), dtype=np.int32)
    voc = Vocabulary(k, levels, np.stack(centers), first, n_ch, word_of_node, np.ones(int(is_leaf.sum())),
                     dict(meta or {}, seed=seed, n_images=len(sets), n_descriptors=int(len(all_d))))
    df = np.zeros(voc.n_words)
    for d in sets:
        df[np.unique(voc.words(d))] += 1
    voc.idf = np.where(df > 0, np.log(len(sets) / np.maximum(df, 1)), 0.0)
    voc.meta["n_words"] = voc.n_words
    return voc


def augmented_views(image: np.ndarray, n_views: int, rng: np.random.Generator,
                    size: tuple[int, int] = (640, 480)) -> list[np.ndarray]:
    """The image itself (fitted to ``size``) plus ``n_views`` random perspective views of it: a texture seen
    from different distances and angles, as a flying camera would (deterministic given ``rng``)."""
    import cv2

    h, w = image.shape[:2]
    out = [image]
    tw, th = size
    for _ in range(n_views):
        s = rng.uniform(0.35, 1.0)  # share of the texture seen
        cw, ch = s * w, s * h
        x0, y0 = rng.uniform(0, w - cw), rng.uniform(0, h - ch)
        src = np.float32([[x0, y0], [x0 + cw, y0], [x0 + cw, y0 + ch], [x0, y0 + ch]])
        src += rng.uniform(-0.12, 0.12, (4, 2)).astype(np.float32) * np.float32([cw, ch])
        dst = np.float32([[0, 0], [tw, 0], [tw, th], [0, th]])
        hmat = cv2.getPerspectiveTransform(src, dst)
        out.append(cv2.warpPerspective(image, hmat, (tw, th), flags=cv2.INTER_LINEAR,
                                       borderMode=cv2.BORDER_REFLECT))
    return out


def train_from_images(paths: list[str | Path], config: VocabConfig | None = None, progress: bool = True) -> Vocabulary:
    """FAST + BRIEF on each image (and ``config.views`` random perspective views of it), then
    :func:`train_vocabulary`. Each view counts as one training image for the idf weights; files with identical
    bytes are used once."""
    import hashlib

    from edge.features import FeatureConfig, FeatureExtractor
    from shared.images import load_image

    vc = config or VocabConfig()
    k, levels, seed, max_size, views_per_image = vc.k, vc.levels, vc.seed, vc.max_size, vc.views
    cfg = FeatureConfig(fast_threshold=vc.fast_threshold)
    fe = FeatureExtractor(cfg)
    rng = np.random.default_rng(seed)
    sets = []
    seen: set[str] = set()
    uniq = []
    for p in paths:
        if not Path(p).is_file():
            raise InputError(f"training image not found: {p}")
        h = hashlib.sha1(Path(p).read_bytes()).hexdigest()
        if h not in seen:
            seen.add(h)
            uniq.append(p)
    paths = uniq
    it = paths
    if progress:
        from shared.progress import progress

        it = progress(paths, desc="vocab features", unit="img")
    for p in it:
        img = load_image(p, max_size)
        for view in augmented_views(img, views_per_image, rng):
            sets.append(fe.extract(view, str(p))[0].descriptors)
    names = sorted({Path(p).name for p in paths})
    meta = {"descriptor": "BRIEF-256 (cv2.xfeatures2d)", "fast_threshold": cfg.fast_threshold,
            "max_keypoints": cfg.max_keypoints, "max_size": max_size, "views_per_image": views_per_image,
            "training_images": names}
    return train_vocabulary(sets, k, levels, seed, meta, progress)


__all__ = ["BowVector", "Vocabulary", "score", "score_reference", "hamming", "kmajority", "train_vocabulary",
           "train_from_images", "augmented_views", "default_vocabulary", "DEFAULT_PATH", "FORMAT"]
