"""FAST corners + BRIEF descriptors (256 bits), the selector's front end.

FAST (Rosten & Drummond) runs on the grayscale image with threshold ``t`` and non-maximum suppression; the
strongest ``max_keypoints`` corners are kept, spread over a coarse grid so that one textured patch cannot take
the whole budget (this bounds the per-frame cost). BRIEF (Calonder et al.) is OpenCV's
``cv2.xfeatures2d.BriefDescriptorExtractor`` with 32 bytes = 256 bits; descriptors are ``uint8`` Nx32 arrays,
compared by Hamming distance.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from shared.errors import InputError

DESCRIPTOR_BYTES = 32  # 256-bit BRIEF
BORDER = 28  # BRIEF drops keypoints whose 48x48 patch (plus the 9x9 smoothing) leaves the image


@dataclass
class FeatureConfig:
    """FAST threshold ``t``, keypoint budget and grid for spreading them."""

    fast_threshold: int = 20
    max_keypoints: int = 1000
    grid: tuple[int, int] = (4, 4)  # (rows, cols) cells; each keeps its share of the strongest corners

    def __post_init__(self) -> None:
        if not 1 <= int(self.fast_threshold) <= 255:
            raise InputError(f"fast_threshold must be in 1..255, got {self.fast_threshold}")
        if int(self.max_keypoints) < 1:
            raise InputError(f"max_keypoints must be positive, got {self.max_keypoints}")


@dataclass
class Features:
    """Keypoints (Nx2 pixel xy), FAST responses (N) and BRIEF descriptors (Nx32 uint8)."""

    xy: np.ndarray
    response: np.ndarray
    descriptors: np.ndarray

    def __len__(self) -> int:
        return len(self.descriptors)


class FeatureExtractor:
    """FAST + BRIEF with reusable OpenCV objects; :meth:`extract` also reports its split timings in ms."""

    def __init__(self, config: FeatureConfig | None = None, clock: Callable[[], float] = time.perf_counter):
        import cv2

        self.config = config or FeatureConfig()
        self._clock = clock
        if not hasattr(cv2, "xfeatures2d"):
            raise RuntimeError("cv2.xfeatures2d is missing: install opencv-contrib-python-headless")
        self._fast = cv2.FastFeatureDetector_create(threshold=int(self.config.fast_threshold),
                                                    nonmaxSuppression=True)
        self._brief = cv2.xfeatures2d.BriefDescriptorExtractor_create(DESCRIPTOR_BYTES)

    def gray(self, image: np.ndarray, name: str = "image") -> np.ndarray:
        """Validate an RGB frame (uint8, or float in [0, 1]) and return it as uint8 grayscale."""
        return frame_to_gray(image, name)

    def extract(self, image: np.ndarray, name: str = "image") -> tuple[Features, dict[str, float]]:
        """FAST corners and BRIEF descriptors of an RGB frame; timings ``{"fast", "brief"}`` in ms."""
        t0 = self._clock()
        g = self.gray(image, name)
        kps = self._fast.detect(g, None)
        kps = _spread(kps, g.shape, self.config)
        t1 = self._clock()
        if kps:
            kps, desc = self._brief.compute(g, kps)
        if not kps or desc is None:
            desc = np.zeros((0, DESCRIPTOR_BYTES), np.uint8)
            kps = []
        t2 = self._clock()
        xy = np.array([k.pt for k in kps], np.float32).reshape(-1, 2)
        resp = np.array([k.response for k in kps], np.float32)
        return Features(xy, resp, np.ascontiguousarray(desc, dtype=np.uint8)), {
            "fast": (t1 - t0) * 1e3, "brief": (t2 - t1) * 1e3}


def frame_to_gray(image: np.ndarray, name: str = "image") -> np.ndarray:
    """HxWx3 RGB (uint8, or float32/64 in [0, 1]) to uint8 gray; :class:`InputError` naming ``name`` otherwise."""
    import cv2

    a = np.asarray(image)
    if a.ndim != 3 or a.shape[2] != 3:
        raise InputError(f"{name}: expected an HxWx3 RGB image, got shape {a.shape}")
    if a.shape[0] < 2 or a.shape[1] < 2:
        raise InputError(f"{name}: image is too small ({a.shape[1]}x{a.shape[0]})")
    if a.dtype == np.uint8:
        return cv2.cvtColor(np.ascontiguousarray(a), cv2.COLOR_RGB2GRAY)
    if a.dtype not in (np.float32, np.float64):
        raise InputError(f"{name}: unsupported dtype {a.dtype} (use uint8, or float32 in [0, 1])")
    g = cv2.cvtColor(np.ascontiguousarray(a, dtype=np.float32), cv2.COLOR_RGB2GRAY)
    if not np.isfinite(float(g.sum())):
        raise InputError(f"{name}: image contains NaN or infinite values")
    return cv2.convertScaleAbs(g, alpha=255.0)  # saturating round to uint8


def _spread(kps: tuple, shape: tuple[int, int], cfg: FeatureConfig) -> list:
    """Keep at most ``max_keypoints`` corners inside the BRIEF border, strongest first per grid cell."""
    h, w = shape
    if not kps:
        return []
    pts = np.array([k.pt for k in kps], np.float32)
    resp = np.array([k.response for k in kps], np.float32)
    inside = (pts[:, 0] >= BORDER) & (pts[:, 0] < w - BORDER) & (pts[:, 1] >= BORDER) & (pts[:, 1] < h - BORDER)
    idx = np.flatnonzero(inside)
    if len(idx) <= cfg.max_keypoints:
        return [kps[i] for i in idx]
    rows, cols = cfg.grid
    cell = (np.minimum((pts[idx, 1] * rows / h).astype(int), rows - 1) * cols
            + np.minimum((pts[idx, 0] * cols / w).astype(int), cols - 1))
    # rank of each corner inside its cell by response; take round-robin by rank until the budget is met
    order = np.lexsort((-resp[idx], cell))
    sorted_cell = cell[order]
    starts = np.searchsorted(sorted_cell, sorted_cell, side="left")
    rank = np.arange(len(order)) - starts
    pick = order[np.lexsort((-resp[idx][order], rank))][: cfg.max_keypoints]
    return [kps[i] for i in idx[np.sort(pick)]]


def extract_features(image: np.ndarray, config: FeatureConfig | None = None) -> Features:
    """One-shot FAST + BRIEF (builds the OpenCV objects each call; use :class:`FeatureExtractor` in loops)."""
    return FeatureExtractor(config).extract(image)[0]


def _hamming_rows(a64: np.ndarray, b64: np.ndarray) -> np.ndarray:
    x = np.bitwise_count(a64 ^ b64)
    return x[:, 0].astype(np.int16) + x[:, 1] + x[:, 2] + x[:, 3]


def match_descriptors(da: np.ndarray, db: np.ndarray, ga: np.ndarray | None = None, gb: np.ndarray | None = None,
                      max_hamming: int = 64) -> np.ndarray:
    """Mutual nearest neighbours by Hamming distance (<= ``max_hamming``) between Nx32 uint8 descriptor sets,
    comparing only descriptors in the same group (``ga``/``gb``, e.g. vocabulary nodes: DBoW2's direct index);
    no groups compares all. Returns Mx2 index pairs (into a, into b), sorted by a, ties to the lower index."""
    na, nb = len(da), len(db)
    ga = np.zeros(na, np.int64) if ga is None else np.asarray(ga, np.int64)
    gb = np.zeros(nb, np.int64) if gb is None else np.asarray(gb, np.int64)
    if not na or not nb:
        return np.zeros((0, 2), np.int64)
    a64 = np.ascontiguousarray(da, np.uint8).view(np.uint64)
    b64 = np.ascontiguousarray(db, np.uint8).view(np.uint64)
    ob = np.argsort(gb, kind="stable")
    gbs = gb[ob]
    start = np.searchsorted(gbs, ga, "left")
    cnt = np.searchsorted(gbs, ga, "right") - start
    tot = int(cnt.sum())
    if not tot:
        return np.zeros((0, 2), np.int64)
    ia = np.repeat(np.arange(na), cnt)
    off = np.arange(tot) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    ib = ob[np.repeat(start, cnt) + off]
    dist = _hamming_rows(a64[ia], b64[ib]).astype(np.int64)
    # nearest b of each a: candidates of one a are contiguous, so a segment minimum of (dist | b) packed
    bb, ab = max(1, nb.bit_length()), max(1, na.bit_length())
    has = np.flatnonzero(cnt)
    seg = np.minimum.reduceat((dist << bb) | ib, (np.cumsum(cnt) - cnt)[has])
    b_of_a, d_of_a = seg & ((1 << bb) - 1), seg >> bb
    # nearest a of each b: an unbuffered minimum over (dist | a) packed
    best_b = np.full(nb, np.iinfo(np.int64).max, np.int64)
    np.minimum.at(best_b, ib, (dist << ab) | ia)
    a_of_b = np.where(best_b == np.iinfo(np.int64).max, -1, best_b & ((1 << ab) - 1))
    keep = (a_of_b[b_of_a] == has) & (d_of_a <= max_hamming)
    return np.stack([has[keep], b_of_a[keep]], axis=1)


def match_descriptors_reference(da: np.ndarray, db: np.ndarray, ga: np.ndarray | None = None,
                                gb: np.ndarray | None = None, max_hamming: int = 64) -> np.ndarray:
    """Slow obvious twin of :func:`match_descriptors` (Python loops, Python integer popcounts)."""
    ga = [0] * len(da) if ga is None else list(ga)
    gb = [0] * len(db) if gb is None else list(gb)
    ia_int = [int.from_bytes(r.tobytes(), "little") for r in da]
    ib_int = [int.from_bytes(r.tobytes(), "little") for r in db]

    def nearest(x: int, g: int, pool: list[int], groups: list) -> tuple[int, int]:
        best, best_d = -1, 1 << 30
        for j, y in enumerate(pool):
            if groups[j] == g:
                dd = bin(x ^ y).count("1")
                if dd < best_d:
                    best, best_d = j, dd
        return best, best_d

    out = []
    for i, x in enumerate(ia_int):
        j, dd = nearest(x, ga[i], ib_int, gb)
        if j >= 0 and dd <= max_hamming and nearest(ib_int[j], gb[j], ia_int, ga)[0] == i:
            out.append((i, j))
    return np.array(out, np.int64).reshape(-1, 2)
