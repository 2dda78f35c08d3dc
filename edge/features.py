"""FAST corners + BRIEF descriptors (256 bits), the selector's front end.

FAST (Rosten & Drummond) runs on the grayscale image with threshold ``t`` and non-maximum suppression; the
strongest ``max_keypoints`` corners are kept, spread over a coarse grid so that one textured patch cannot take
the whole budget (this bounds the per-frame cost). BRIEF (Calonder et al.) is OpenCV's
``cv2.xfeatures2d.BriefDescriptorExtractor`` with 32 bytes = 256 bits; descriptors are ``uint8`` Nx32 arrays,
compared by Hamming distance.
"""

from __future__ import annotations

import time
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

    def __init__(self, config: FeatureConfig | None = None):
        import cv2

        self.config = config or FeatureConfig()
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
        t0 = time.perf_counter()
        g = self.gray(image, name)
        kps = self._fast.detect(g, None)
        kps = _spread(kps, g.shape, self.config)
        t1 = time.perf_counter()
        if kps:
            kps, desc = self._brief.compute(g, kps)
        if not kps or desc is None:
            desc = np.zeros((0, DESCRIPTOR_BYTES), np.uint8)
            kps = []
        t2 = time.perf_counter()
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
