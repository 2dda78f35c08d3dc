"""Frontiers by neighbour-voxel analysis, clustered, with PCA per cluster.

A frontier voxel is a FREE voxel with at least one UNKNOWN 6-neighbour (inside the map box). Frontier voxels
are grouped into 26-connected components and each component is cut into ``block``-sized cubes so that one
viewpoint can see a whole cluster (FUEL splits recursively along the first principal axis instead; the cube
cut is one vectorised pass and gave the same tours here at a fraction of the time). Each cluster gets its
mean, principal axes and spreads (PCA, batched); the viewpoints use the axis of least spread as the normal.
:func:`frontier_mask_reference` is the obvious per-voxel twin of the vectorised :func:`frontier_mask`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from edge.explore.occupancy import FREE, UNKNOWN

_N6 = ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1))


@dataclass
class FrontierCluster:
    """Voxel indices (N, 3), their centres in metres, mean and principal axes (rows, largest first)."""

    voxels: np.ndarray
    points: np.ndarray
    mean: np.ndarray
    axes: np.ndarray
    spread: np.ndarray  # standard deviations along ``axes``
    key: bytes = b""

    @property
    def size(self) -> int:
        return len(self.voxels)


def frontier_mask(state: np.ndarray) -> np.ndarray:
    """Boolean grid: FREE voxels with an UNKNOWN 6-neighbour."""
    unk = state == UNKNOWN
    near = np.zeros_like(unk)
    near[1:] |= unk[:-1]
    near[:-1] |= unk[1:]
    near[:, 1:] |= unk[:, :-1]
    near[:, :-1] |= unk[:, 1:]
    near[:, :, 1:] |= unk[:, :, :-1]
    near[:, :, :-1] |= unk[:, :, 1:]
    return (state == FREE) & near


def fill_holes(state: np.ndarray, min_free: int = 4, iterations: int = 2) -> np.ndarray:
    """UNKNOWN voxels with at least ``min_free`` FREE 6-neighbours become FREE (gaps between sparse rays)."""
    st = state.copy()
    for _ in range(iterations):
        free = (st == FREE).astype(np.int8)
        cnt = np.zeros(st.shape, np.int8)
        cnt[1:] += free[:-1]
        cnt[:-1] += free[1:]
        cnt[:, 1:] += free[:, :-1]
        cnt[:, :-1] += free[:, 1:]
        cnt[:, :, 1:] += free[:, :, :-1]
        cnt[:, :, :-1] += free[:, :, 1:]
        fill = (st == UNKNOWN) & (cnt >= min_free)
        if not fill.any():
            break
        st[fill] = FREE
    return st


def frontier_mask_reference(state: np.ndarray) -> np.ndarray:
    """Per-voxel loop version of :func:`frontier_mask` (for tests)."""
    out = np.zeros(state.shape, bool)
    nx, ny, nz = state.shape
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                if state[i, j, k] != FREE:
                    continue
                for di, dj, dk in _N6:
                    a, b, c = i + di, j + dj, k + dk
                    if 0 <= a < nx and 0 <= b < ny and 0 <= c < nz and state[a, b, c] == UNKNOWN:
                        out[i, j, k] = True
                        break
    return out


def cluster_stats(points: np.ndarray, labels: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-label mean (n, 3), principal axes (n, 3, 3; rows, largest spread first) and spreads (n, 3)."""
    cnt = np.maximum(np.bincount(labels, minlength=n), 1).astype(np.float64)
    mean = np.stack([np.bincount(labels, points[:, d], n) for d in range(3)], 1) / cnt[:, None]
    c = points - mean[labels]
    cov = np.empty((n, 3, 3))
    for a in range(3):
        for b in range(a, 3):
            cov[:, a, b] = cov[:, b, a] = np.bincount(labels, c[:, a] * c[:, b], n) / cnt
    vals, vecs = np.linalg.eigh(cov)  # ascending
    axes = np.transpose(vecs[:, :, ::-1], (0, 2, 1))
    return mean, axes, np.sqrt(np.maximum(vals[:, ::-1], 0.0))


def cluster_frontiers(mask: np.ndarray, lo: np.ndarray, voxel: float, min_size: int = 8,
                      block: float = 2.0) -> list[FrontierCluster]:
    """Connected (26-neighbour) frontier components, each cut into ``block``-metre cubes so that one
    viewpoint can see a whole cluster; PCA (mean, axes, spreads) per cluster; small ones dropped."""
    from scipy import ndimage

    labels, n = ndimage.label(mask, structure=np.ones((3, 3, 3), bool))
    if n == 0:
        return []
    idx = np.argwhere(labels > 0)
    pts = lo + (idx + 0.5) * voxel
    b = np.floor(pts / block).astype(np.int64)
    b -= b.min(axis=0)
    key = ((labels[tuple(idx.T)].astype(np.int64) * (b[:, 0].max() + 1) + b[:, 0]) * (b[:, 1].max() + 1)
           + b[:, 1]) * (b[:, 2].max() + 1) + b[:, 2]
    _, inv, counts = np.unique(key, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)
    keep = counts >= min_size
    if not keep.any():
        return []
    remap = np.full(len(counts), -1)
    remap[keep] = np.arange(keep.sum())
    lab = remap[inv]
    sel = lab >= 0
    idx, pts, lab = idx[sel], pts[sel], lab[sel]
    m = int(keep.sum())
    mean, axes, spread = cluster_stats(pts, lab, m)
    order = np.argsort(lab, kind="stable")
    bounds = np.searchsorted(lab[order], np.arange(m + 1))
    out = []
    for k in range(m):
        ii = order[bounds[k]:bounds[k + 1]]
        vox = idx[ii]
        out.append(FrontierCluster(vox, pts[ii], mean[k], axes[k], spread[k], vox.astype(np.int32).tobytes()))
    return out
