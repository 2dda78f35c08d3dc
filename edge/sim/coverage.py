"""Ground truth for a flight: the world's reachable surface and how much of it the camera has seen.

*Reachable surface*: surface samples (uniform over the mesh area) that the camera could see from some place
the vehicle can reach: a position in the flight band over a column that is free of the world with the
planner's clearance and connected to the start, within ``max_depth``, inside the vertical field of view of the
level camera (any yaw), with a clear line of sight (open3d ray cast). Up to ``n_candidates`` random reachable
positions within range are tried per sample.

*Seen*: a reachable sample that projects into a recorded frame with a depth that agrees with the rendered
(noise-free) depth at that pixel. Coverage = seen / reachable.
"""

from __future__ import annotations

import numpy as np

from edge.explore.paths import BandConfig
from edge.sim.camera import RGBDCamera
from edge.sim.config import CoverageConfig
from edge.sim.world import sample_surface
from shared.camera import Camera, check_pose, invert_pose


def truth_traversable(cam: RGBDCamera, lo: np.ndarray, shape: tuple[int, int], cell: float, band: BandConfig
                      ) -> np.ndarray:
    """(nx, ny) columns whose whole band is farther than ``band.radius`` from the world mesh."""
    xs = lo[0] + (np.arange(shape[0]) + 0.5) * cell
    ys = lo[1] + (np.arange(shape[1]) + 0.5) * cell
    zs = np.arange(band.z_lo - cell, band.z_hi + cell + 1e-9, cell)
    g = np.stack(np.meshgrid(xs, ys, zs, indexing="ij"), -1).reshape(-1, 3)
    d = cam.distance(g).reshape(len(xs), len(ys), len(zs))
    return (d > band.radius).all(axis=2)


def reachable_cells(free: np.ndarray, start_ij: tuple[int, int]) -> np.ndarray:
    """The 8-connected component of ``free`` that holds ``start_ij`` (or the nearest free cell)."""
    from scipy import ndimage

    lab, _ = ndimage.label(free, structure=np.ones((3, 3), bool))
    i, j = start_ij
    if not (0 <= i < free.shape[0] and 0 <= j < free.shape[1]) or lab[i, j] == 0:
        cells = np.argwhere(lab > 0)
        if len(cells) == 0:
            return np.zeros_like(free)
        i, j = cells[np.argmin(np.sum((cells - np.array([i, j])) ** 2, axis=1))]
    return lab == lab[i, j]


class CoverageModel:
    """Reachable surface samples of a world and the share of them seen so far."""

    def __init__(self, cam: RGBDCamera, lo: np.ndarray, hi: np.ndarray, start: np.ndarray, band: BandConfig,
                 config: CoverageConfig | None = None, seed: int = 0):
        self.config = c = config or CoverageConfig()
        self.cam = cam
        self.camera: Camera = cam.camera
        self.band = band
        self.lo = np.asarray(lo, dtype=np.float64)
        shape = tuple(int(np.ceil(x)) for x in (np.asarray(hi)[:2] - self.lo[:2]) / c.cell)
        self.cell = c.cell
        self.free = truth_traversable(cam, self.lo, shape, c.cell, band)
        sij = tuple(np.floor((np.asarray(start)[:2] - self.lo[:2]) / c.cell).astype(int))
        self.reach_cells = reachable_cells(self.free, sij)
        rng = np.random.default_rng(seed)
        self.points, self.normals, _ = sample_surface(cam.world, c.n_samples, seed)
        self.reachable = self._reachable(rng)
        self.seen = np.zeros(len(self.points), bool)

    def positions(self) -> np.ndarray:
        """Candidate vehicle positions: reachable cells every ``spacing`` metres at three band heights."""
        step = max(1, int(round(self.config.spacing / self.cell)))
        ij = np.argwhere(self.reach_cells)
        ij = ij[(ij[:, 0] % step == 0) & (ij[:, 1] % step == 0)]
        xy = self.lo[:2] + (ij + 0.5) * self.cell
        zs = np.linspace(self.band.z_lo, self.band.z_hi, 3)
        return np.array([[x, y, z] for z in zs for x, y in xy]) if len(xy) else np.zeros((0, 3))

    def _reachable(self, rng: np.random.Generator) -> np.ndarray:
        pos = self.positions()
        out = np.zeros(len(self.points), bool)
        if len(pos) == 0:
            return out
        cfg = self.cam.config
        half_v = 0.5 * self.camera.fov()[1]
        k = self.config.n_candidates
        chunk = 1000
        for a in range(0, len(self.points), chunk):
            pts = self.points[a:a + chunk]
            vec = pts[:, None, :] - pos[None, :, :]  # P, C, 3 (candidate -> point)
            dist = np.linalg.norm(vec, axis=2)
            elev = np.arctan2(vec[..., 2], np.hypot(vec[..., 0], vec[..., 1]))
            ok = (dist <= cfg.max_depth) & (dist >= cfg.min_depth) & (np.abs(elev) <= half_v)
            score = np.where(ok, rng.random(ok.shape), -1.0)
            pick = np.argsort(-score, axis=1)[:, :k]
            valid = np.take_along_axis(score, pick, 1) >= 0
            pi, ci = np.nonzero(valid)
            cand = pick[pi, ci]
            origins = pos[cand]
            d = pts[pi] - origins
            ln = np.linalg.norm(d, axis=1)
            hits = self.cam.cast(origins, d / ln[:, None])
            vis = hits["t_hit"] >= ln - self.config.depth_tol
            seen = np.zeros(len(pts), bool)
            seen[pi[vis]] = True
            out[a:a + chunk] = seen
        return out

    def observe(self, depth: np.ndarray, c2w: np.ndarray) -> None:
        """Mark the samples visible in one frame (noise-free z-depth, 0 = no return)."""
        w2c = invert_pose(check_pose(c2w, "frame pose"))
        pc = np.einsum("nj,ij->ni", self.points, w2c[:3, :3]) + w2c[:3, 3]  # not BLAS: see camera.render
        uv, z = self.camera.project(pc)
        cfg = self.cam.config
        u = np.floor(uv[:, 0] + 0.5).astype(np.int64)
        v = np.floor(uv[:, 1] + 0.5).astype(np.int64)
        ok = (z >= cfg.min_depth) & (z <= cfg.max_depth) & (u >= 0) & (u < self.camera.width) & (v >= 0) & (
            v < self.camera.height)
        idx = np.nonzero(ok)[0]
        d = depth[v[idx], u[idx]]
        agree = (d > 0) & (np.abs(d - z[idx]) <= self.config.depth_tol + self.config.depth_tol_rel * z[idx])
        self.seen[idx[agree]] = True

    @property
    def coverage(self) -> float:
        n = int(self.reachable.sum())
        return float((self.seen & self.reachable).sum() / n) if n else 0.0
