"""Collision-free paths in the map: a 2.5-D traversability grid over the flight band, Dijkstra, shortcuts.

The vehicle flies inside an altitude band ``[z_lo, z_hi]``. A map column (x, y) is *traversable* when none of
its voxels in the band (plus a margin of one voxel above and below) is OCCUPIED, at least ``min_known`` of
them are observed FREE, and it lies farther than ``radius`` from every blocked column. Over traversable
columns any altitude in the band is collision-free, so a path is a 2-D grid path (8-neighbour Dijkstra,
scipy's csgraph) plus a straight altitude ramp; ``dis`` of Eq. 1 is its length.
"""

from __future__ import annotations

import numpy as np

from edge.explore.config import BandConfig
from edge.explore.occupancy import FREE, OCCUPIED, OccupancyMap

_OFFS = ((1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1))


def band_slice(omap: OccupancyMap, band: BandConfig) -> slice:
    k0 = max(0, int(np.floor((band.z_lo - omap.lo[2]) / omap.voxel)) - 1)
    k1 = min(omap.shape[2], int(np.ceil((band.z_hi - omap.lo[2]) / omap.voxel)) + 1)
    return slice(k0, k1)


def traversable_grid(state: np.ndarray, omap: OccupancyMap, band: BandConfig) -> np.ndarray:
    """Boolean (nx, ny) grid of columns the vehicle may cross at any altitude of the band."""
    from scipy import ndimage

    col = state[:, :, band_slice(omap, band)]
    occ = (col == OCCUPIED).any(axis=2)
    known = (col == FREE).mean(axis=2) >= band.min_known
    blocked = occ | ~known
    clear = ndimage.distance_transform_edt(~blocked) * omap.voxel
    return clear > band.radius


class GridGraph:
    """8-neighbour graph over the True cells of a 2-D grid, with Dijkstra from a few sources."""

    def __init__(self, grid: np.ndarray, cell: float):
        from scipy.sparse import csr_matrix

        self.grid = np.asarray(grid, bool)
        self.cell = float(cell)
        nx, ny = self.grid.shape
        ids = np.arange(nx * ny).reshape(nx, ny)
        rows, cols, w = [], [], []
        for dx, dy in _OFFS:
            a = self.grid[max(0, -dx):nx - max(0, dx), max(0, -dy):ny - max(0, dy)]
            b = self.grid[max(0, dx):nx - max(0, -dx) or None, max(0, dy):ny - max(0, -dy) or None]
            ok = a & b
            if dx and dy:  # no corner cutting
                ok &= self.grid[max(0, dx):nx - max(0, -dx) or None, max(0, -dy):ny - max(0, dy)]
                ok &= self.grid[max(0, -dx):nx - max(0, dx), max(0, dy):ny - max(0, -dy) or None]
            src = ids[max(0, -dx):nx - max(0, dx), max(0, -dy):ny - max(0, dy)][ok]
            dst = ids[max(0, dx):nx - max(0, -dx) or None, max(0, dy):ny - max(0, -dy) or None][ok]
            rows.append(src)
            cols.append(dst)
            w.append(np.full(len(src), np.hypot(dx, dy) * self.cell))
        self.n = nx * ny
        self.matrix = csr_matrix((np.concatenate(w), (np.concatenate(rows), np.concatenate(cols))),
                                 shape=(self.n, self.n))

    def node(self, ij: tuple[int, int]) -> int:
        return int(ij[0]) * self.grid.shape[1] + int(ij[1])

    def dijkstra(self, sources: list[int]) -> tuple[np.ndarray, np.ndarray]:
        """Distances (len(sources), n) in metres (inf = unreachable) and predecessors."""
        from scipy.sparse.csgraph import dijkstra

        d, p = dijkstra(self.matrix, directed=True, indices=np.asarray(sources, np.int64), return_predecessors=True)
        return np.atleast_2d(d), np.atleast_2d(p)

    def path(self, pred_row: np.ndarray, source: int, target: int) -> list[tuple[int, int]]:
        """Cells from ``source`` to ``target`` along ``pred_row`` (Dijkstra from ``source``); empty if unreachable."""
        ny = self.grid.shape[1]
        if target != source and pred_row[target] < 0:
            return []
        out = []
        v = int(target)
        while v >= 0:
            out.append((v // ny, v % ny))
            if v == source:
                break
            v = int(pred_row[v])
        return out[::-1]


def nearest_free(grid: np.ndarray, ij: tuple[int, int], max_r: int = 10) -> tuple[int, int] | None:
    """The True cell nearest to ``ij`` within ``max_r`` cells, or None."""
    i, j = ij
    nx, ny = grid.shape
    if 0 <= i < nx and 0 <= j < ny and grid[i, j]:
        return i, j
    best, bd = None, np.inf
    for a in range(max(0, i - max_r), min(nx, i + max_r + 1)):
        for b in range(max(0, j - max_r), min(ny, j + max_r + 1)):
            if grid[a, b]:
                d = (a - i) ** 2 + (b - j) ** 2
                if d < bd:
                    best, bd = (a, b), d
    return best


def segment_clear(grid: np.ndarray, a: np.ndarray, b: np.ndarray) -> bool:
    """Whether the straight segment between cell coordinates ``a`` and ``b`` (floats) stays on True cells."""
    n = int(np.ceil(np.max(np.abs(np.asarray(b) - np.asarray(a))) * 3)) + 2
    t = np.linspace(0.0, 1.0, n)[:, None]
    pts = np.asarray(a)[None] * (1 - t) + np.asarray(b)[None] * t
    ij = np.floor(pts + 0.5).astype(np.int64)
    nx, ny = grid.shape
    if np.any((ij < 0) | (ij >= (nx, ny))):
        return False
    # check the cells the segment's swept width touches, not only the nearest
    for off in ((0.0, 0.0), (0.3, 0.3), (-0.3, 0.3), (0.3, -0.3), (-0.3, -0.3)):
        q = np.clip(np.floor(pts + 0.5 + np.asarray(off)).astype(np.int64), 0, (nx - 1, ny - 1))
        if not grid[q[:, 0], q[:, 1]].all():
            return False
    return True


def shortcut(grid: np.ndarray, cells: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """Drop intermediate cells while the straight line stays on traversable cells (greedy, from the start)."""
    if len(cells) <= 2:
        return list(cells)
    out = [cells[0]]
    i = 0
    while i < len(cells) - 1:
        j = len(cells) - 1
        while j > i + 1 and not segment_clear(grid, np.array(cells[i], float), np.array(cells[j], float)):
            j -= 1
        out.append(cells[j])
        i = j
    return out


def path_length(points: np.ndarray) -> float:
    p = np.asarray(points, dtype=np.float64)
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) if len(p) > 1 else 0.0
