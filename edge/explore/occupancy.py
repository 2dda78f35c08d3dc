"""Occupancy voxel map from depth images: log-odds per voxel, updated by casting each depth ray through the grid.

A ray marks the voxels it passes as free (``l_miss``) and the voxel of its end point as occupied (``l_hit``),
each voxel at most once per image, hits winning over misses. A pixel with no return (0: nothing within range)
clears the ray up to ``max_range``. Rays are taken every ``stride`` pixels; the march steps half a voxel.
States: :data:`UNKNOWN` (never observed), :data:`FREE` (log-odds < ``free_below``), :data:`OCCUPIED`
(log-odds > ``occupied_above``); between the two thresholds a voxel counts as unknown.

``sticky`` (default): once OCCUPIED, a voxel ignores misses. The world is static, and at 0.2 m voxels the
rays that graze past a box top or a face near a voxel boundary outnumber the ones that end on it: without this,
low clutter in the flight band was erased and flown into. Surface points are also taken from every
``hit_stride``-th pixel within ``hit_range`` (marked occupied only, not marched), so that thin rods such as a
pallet jack's handle, which fall between the sparse rays, are mapped.
"""

from __future__ import annotations

import numpy as np

from edge.explore.config import MapConfig
from shared.camera import Camera, check_pose
from shared.errors import InputError

UNKNOWN, FREE, OCCUPIED = np.int8(-1), np.int8(0), np.int8(1)


class OccupancyMap:
    """A box ``[lo, hi)`` of voxels (index ``(i, j, k)`` = floor((p - lo) / voxel))."""

    def __init__(self, lo: np.ndarray, hi: np.ndarray, config: MapConfig | None = None):
        self.config = config or MapConfig()
        self.lo = np.asarray(lo, dtype=np.float64)
        v = self.config.voxel
        self.shape = tuple(int(np.ceil(x)) for x in (np.asarray(hi, dtype=np.float64) - self.lo) / v)
        if min(self.shape) <= 0:
            raise InputError(f"map box is empty: lo={lo}, hi={hi}")
        self.hi = self.lo + np.array(self.shape) * v
        self.logodds = np.zeros(self.shape, np.float32)
        self.observed = np.zeros(self.shape, bool)
        self.n_updates = 0

    @property
    def voxel(self) -> float:
        return self.config.voxel

    def index(self, points: np.ndarray) -> np.ndarray:
        """Nx3 world points to Nx3 integer voxel indices (may be outside the box)."""
        return np.floor((np.asarray(points, dtype=np.float64) - self.lo) / self.voxel).astype(np.int64)

    def center(self, idx: np.ndarray) -> np.ndarray:
        """Nx3 voxel indices to their centres in world metres."""
        return self.lo + (np.asarray(idx, dtype=np.float64) + 0.5) * self.voxel

    def inside(self, idx: np.ndarray) -> np.ndarray:
        idx = np.asarray(idx)
        return np.all((idx >= 0) & (idx < np.array(self.shape)), axis=-1)

    def state(self) -> np.ndarray:
        """int8 grid of UNKNOWN / FREE / OCCUPIED."""
        s = np.full(self.shape, UNKNOWN, np.int8)
        s[self.observed & (self.logodds < self.config.free_below)] = FREE
        s[self.observed & (self.logodds > self.config.occupied_above)] = OCCUPIED
        return s

    def _linear(self, idx: np.ndarray) -> np.ndarray:
        return np.ravel_multi_index(idx.T, self.shape)

    def update(self, origin: np.ndarray, endpoints: np.ndarray, hit: np.ndarray,
               extra_hits: np.ndarray | None = None) -> None:
        """Integrate rays from ``origin`` to Nx3 ``endpoints``; ``hit[i]`` says whether ray i ends on a surface.
        ``extra_hits`` (Mx3) are further surface points of the same image (marked occupied, not marched)."""
        origin = np.asarray(origin, dtype=np.float64)
        endpoints = np.asarray(endpoints, dtype=np.float64)
        if not (np.all(np.isfinite(origin)) and np.all(np.isfinite(endpoints))):
            raise InputError("map update: origin or endpoints contain NaN or infinite values")
        if len(endpoints) == 0:
            return
        c = self.config
        vec = endpoints - origin
        length = np.linalg.norm(vec, axis=1)
        step = 0.5 * c.voxel
        n_steps = int(np.ceil(length.max() / step)) + 1
        t = np.arange(n_steps) * step
        # march every ray to just before its end (the end voxel itself is the hit)
        valid = t[None, :] < (length[:, None] - 0.5 * c.voxel)
        dirs = vec / np.maximum(length, 1e-9)[:, None]
        pts = origin + dirs[:, None, :] * t[None, :, None]
        free_idx = self.index(pts[valid])
        free_idx = free_idx[self.inside(free_idx)]
        n = int(np.prod(self.shape))
        free_mask = np.zeros(n, bool)
        if len(free_idx):
            free_mask[self._linear(free_idx)] = True
        hit_mask = np.zeros(n, bool)
        hit_pts = endpoints[hit]
        if extra_hits is not None and len(extra_hits):
            hit_pts = np.concatenate([hit_pts, np.asarray(extra_hits, dtype=np.float64).reshape(-1, 3)])
        hit_idx = self.index(hit_pts)
        hit_idx = hit_idx[self.inside(hit_idx)]
        if len(hit_idx):
            hit_mask[self._linear(hit_idx)] = True
        free_mask &= ~hit_mask
        lo = self.logodds.reshape(-1)
        if c.sticky:  # a static world: rays grazing past a surface must not erase it
            free_mask &= lo <= c.occupied_above
        obs = self.observed.reshape(-1)
        lo[free_mask] = np.maximum(lo[free_mask] + c.l_miss, c.l_min)
        lo[hit_mask] = np.minimum(lo[hit_mask] + c.l_hit, c.l_max)
        obs[free_mask | hit_mask] = True
        self.n_updates += 1

    def integrate_depth(self, depth: np.ndarray, camera: Camera, c2w: np.ndarray) -> None:
        """Integrate a z-depth image (metres, 0 = no return within range) seen from OpenCV ``c2w``."""
        d = np.asarray(depth, dtype=np.float64)
        if d.shape != (camera.height, camera.width):
            raise InputError(f"depth shape {d.shape} does not match camera {camera.height}x{camera.width}")
        m = check_pose(c2w, "depth pose")
        s = self.config.stride
        rays = camera.pixel_rays()[s // 2::s, s // 2::s].reshape(-1, 3)
        z = d[s // 2::s, s // 2::s].reshape(-1)
        z = np.where(np.isfinite(z), z, 0.0)
        norm = np.linalg.norm(rays, axis=1)
        rng = z * norm
        hit = (z > 0) & (rng <= self.config.max_range)
        dist = np.where(hit, rng, self.config.max_range)
        dirs_w = np.einsum("nj,ij->ni", rays / norm[:, None], m[:3, :3])  # not BLAS: see edge.sim.camera.render
        extra = None
        if self.config.hit_stride < s:  # surfaces from denser pixels (thin rods fall between sparse rays)
            h = self.config.hit_stride
            zd = d[::h, ::h]
            ok = np.isfinite(zd) & (zd > 0) & (zd <= self.config.hit_range)
            pc = camera.pixel_rays()[::h, ::h][ok] * zd[ok][:, None]
            extra = np.einsum("nj,ij->ni", pc, m[:3, :3]) + m[:3, 3]
        self.update(m[:3, 3], m[:3, 3] + dirs_w * dist[:, None], hit, extra)

    def clear_sphere(self, center: np.ndarray, radius: float) -> None:
        """Mark the never-observed voxels within ``radius`` of ``center`` free (the vehicle has been there).

        Observed voxels keep their evidence: clearing an OCCUPIED voxel near the vehicle would let the planner
        creep towards a surface (each approach clears more of it) until it touches it."""
        c = np.asarray(center, dtype=np.float64)
        r = int(np.ceil(radius / self.voxel))
        base = self.index(c[None])[0]
        g = np.stack(np.meshgrid(*[np.arange(-r, r + 1)] * 3, indexing="ij"), -1).reshape(-1, 3) + base
        g = g[self.inside(g)]
        g = g[np.linalg.norm(self.center(g) - c, axis=1) <= radius]
        g = g[~self.observed[tuple(g.T)]]
        if len(g):
            ii = tuple(g.T)
            self.logodds[ii] = np.minimum(self.logodds[ii], self.config.free_below - 0.1)
            self.observed[ii] = True
