"""Candidate viewpoints for frontier clusters and their utility.

Candidates for a cluster are placed around its mean: along both directions of its PCA normal (the principal
axis of least spread, projected to the ground plane) and on rings of ``radii`` x ``n_angles``, at the heights
of the flight band; only traversable columns survive. A candidate looks at the cluster (yaw towards its
mean). Utility = the cluster's boundary points (its frontier voxels) plus the unknown voxels next to them that
the camera would see: inside the horizontal and vertical field of view, within range, and with no OCCUPIED
voxel on the line of sight (sampled every half voxel). The counts are estimated on at most ``max_points``
samples of each and scaled to the full sets.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from edge.explore.config import ViewpointConfig
from edge.explore.frontiers import FrontierCluster
from edge.explore.occupancy import OCCUPIED, UNKNOWN, OccupancyMap
from edge.explore.paths import BandConfig

_N6 = np.array([(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)])


@dataclass
class Viewpoint:
    position: np.ndarray  # (3,) world metres
    yaw: float  # ENU, radians
    utility: float
    cluster: int  # index into the cluster list it was made for


def _unknown_neighbours(cluster: FrontierCluster, state: np.ndarray) -> np.ndarray:
    nb = (cluster.voxels[:, None, :] + _N6[None]).reshape(-1, 3)
    ok = np.all((nb >= 0) & (nb < np.array(state.shape)), axis=1)
    nb = nb[ok]
    nb = nb[state[tuple(nb.T)] == UNKNOWN]
    return np.unique(nb, axis=0) if len(nb) else nb


def visible_counts(cands: np.ndarray, yaws: np.ndarray, targets: np.ndarray, state: np.ndarray,
                   omap: OccupancyMap, cfg: ViewpointConfig) -> np.ndarray:
    """For C candidate positions/yaws, how many of the P target points each would see (C,)."""
    if len(targets) == 0 or len(cands) == 0:
        return np.zeros(len(cands))
    vec = targets[None, :, :] - cands[:, None, :]  # C, P, 3
    dist = np.linalg.norm(vec, axis=2)
    horiz = np.hypot(vec[..., 0], vec[..., 1])
    elev = np.arctan2(vec[..., 2], horiz)
    az = np.arctan2(vec[..., 1], vec[..., 0]) - yaws[:, None]
    az = (az + np.pi) % (2 * np.pi) - np.pi
    ok = (dist >= cfg.min_range) & (dist <= cfg.max_range) & (np.abs(az) <= cfg.fov_margin * cfg.hfov / 2) & (
        np.abs(elev) <= cfg.fov_margin * cfg.vfov / 2)
    if not ok.any():
        return np.zeros(len(cands))
    ci, pi = np.nonzero(ok)
    step = 0.5 * omap.voxel
    n = int(np.ceil(dist[ci, pi].max() / step))
    t = np.arange(1, n) * step  # samples from the candidate towards the target
    v = vec[ci, pi] / dist[ci, pi, None]
    pts = cands[ci][:, None, :] + v[:, None, :] * t[None, :, None]
    before = t[None, :] < (dist[ci, pi, None] - omap.voxel)  # stop one voxel short of the target
    f = (pts.reshape(-1, 3) - omap.lo) / omap.voxel
    shape = np.array(omap.shape)
    inside = np.all((f >= 0) & (f < shape), axis=1)
    ii = np.minimum(np.maximum(f, 0), shape - 1).astype(np.int64)
    flat = (ii[:, 0] * shape[1] + ii[:, 1]) * shape[2] + ii[:, 2]
    occ = (state.reshape(-1)[flat] == OCCUPIED) & inside
    blocked = (occ.reshape(pts.shape[:2]) & before).any(axis=1)
    counts = np.zeros(len(cands))
    np.add.at(counts, ci[~blocked], 1.0)
    return counts


def candidate_positions(cluster: FrontierCluster, band: BandConfig, cfg: ViewpointConfig) -> np.ndarray:
    """Candidate positions around a cluster (M, 3), PCA-normal ones first."""
    m = cluster.mean
    normal = cluster.axes[2].copy()
    normal[2] = 0.0
    dirs = []
    if np.linalg.norm(normal) > 0.3:
        normal /= np.linalg.norm(normal)
        dirs += [normal, -normal]
    ang = np.linspace(0, 2 * np.pi, cfg.n_angles, endpoint=False)
    dirs += list(np.stack([np.cos(ang), np.sin(ang), np.zeros_like(ang)], 1))
    heights = np.linspace(band.z_lo, band.z_hi, cfg.n_heights)
    out = [m + r * d for r in cfg.radii for d in dirs]
    out = np.array(out)
    pos = np.repeat(out, len(heights), axis=0)
    hs = np.tile(heights, len(out))
    pos[:, 2] = hs
    return pos


def known_free_at(cands: np.ndarray, free: np.ndarray, omap: OccupancyMap) -> np.ndarray:
    """(C,) whether each candidate's voxel and the voxels right above and below it are in ``free``."""
    idx = omap.index(cands)
    ok = omap.inside(idx)
    for dk in (-1, 0, 1):
        q = idx + np.array([0, 0, dk])
        q[:, 2] = np.clip(q[:, 2], 0, omap.shape[2] - 1)
        ok[ok] &= free[tuple(q[ok].T)]
    return ok


def best_viewpoint(cluster: FrontierCluster, index: int, state: np.ndarray, omap: OccupancyMap,
                   trav: np.ndarray, band: BandConfig, cfg: ViewpointConfig,
                   rng: np.random.Generator, free: np.ndarray | None = None) -> Viewpoint | None:
    """The highest-utility traversable candidate for ``cluster``, or None when none sees enough of it.

    With ``free`` (a boolean voxel grid, the map's observed FREE voxels) a candidate must also stand in
    voxels seen free: a traversable column may still hold unseen voxels low in the band (a level camera does
    not see the floor near it), and a viewpoint there can sit inside a box that was never looked at."""
    cands = candidate_positions(cluster, band, cfg)
    ij = np.floor((cands[:, :2] - omap.lo[:2]) / omap.voxel).astype(np.int64)
    ok = np.all((ij >= 0) & (ij < trav.shape), axis=1)
    ok[ok] = trav[ij[ok, 0], ij[ok, 1]]
    if free is not None:
        ok[ok] = known_free_at(cands[ok], free, omap)
    cands = cands[ok]
    if len(cands) == 0:
        return None
    if len(cands) > cfg.max_candidates:
        cands = cands[np.sort(rng.choice(len(cands), cfg.max_candidates, replace=False))]
    yaws = np.arctan2(cluster.mean[1] - cands[:, 1], cluster.mean[0] - cands[:, 0])
    bnd = cluster.points
    unk = _unknown_neighbours(cluster, state)
    unk_pts = omap.center(unk) if len(unk) else np.zeros((0, 3))
    util = np.zeros(len(cands))
    for pts in (bnd, unk_pts):
        if len(pts) == 0:
            continue
        sample = pts if len(pts) <= cfg.max_points else pts[rng.choice(len(pts), cfg.max_points, replace=False)]
        util += visible_counts(cands, yaws, sample, state, omap, cfg) * (len(pts) / len(sample))
    k = int(np.argmax(util))
    if util[k] < cfg.min_utility:
        return None
    return Viewpoint(cands[k].copy(), float(yaws[k]), float(util[k]), index)
