"""Fusion of aligned pointmaps into one coloured cloud: confidence threshold, a confidence-weighted mean per
view pixel over the pairs that saw it (the chi of Eq. 10 at full resolution), voxel down-sampling and
statistical outlier removal (numpy and scipy's KD-tree, open3d's rules: ``clean_cloud_open3d`` is the reference)."""

from __future__ import annotations

import numpy as np

from server.pointmaps.base import PairPointmap


def fuse_pointmaps(images: list[np.ndarray], pointmaps: list[PairPointmap],
                   sim3: list[tuple[float, np.ndarray, np.ndarray]], conf_threshold: float = 0.3,
                   voxel: float = 0.004, stride: int = 2, neighbors: int = 20, std_ratio: float = 2.0,
                   max_points: int = 400_000, progress: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World points (M,3), colours (M,3) in [0, 1] and confidence (M,) from pointmaps and their pair transforms
    (``x_world = s R x_i + t``). ``voxel`` is a share of the cloud's bounding-box diagonal."""
    acc: dict[int, list[np.ndarray]] = {}
    it = zip(pointmaps, sim3, strict=True)
    if progress:
        from shared.progress import progress as bar

        it = bar(it, total=len(pointmaps), desc="fusion")
    for p, (s, r, t) in it:
        pi, pj, ci, cj = p.strided(stride)
        for v, x, c in ((p.i, pi, ci), (p.j, pj, cj)):
            xs = x.reshape(-1, 3)
            cs = c.reshape(-1).astype(np.float64)
            cs = np.where(cs >= conf_threshold, cs, 0.0)
            if v not in acc:
                acc[v] = [np.zeros_like(xs, dtype=np.float64), np.zeros(len(cs)), np.zeros(len(cs))]
            a = acc[v]
            a[0] += cs[:, None] * (s * xs @ r.T + t)
            a[1] += cs
            a[2] = np.maximum(a[2], cs)
    pts, cols, confs = [], [], []
    for v, (sx, sw, cmax) in sorted(acc.items()):
        ok = sw > 0
        if not ok.any():
            continue
        pts.append(sx[ok] / sw[ok, None])
        cols.append(images[v][::stride, ::stride].reshape(-1, 3)[ok])
        confs.append(cmax[ok])
    if not pts:
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0)
    return clean_cloud(np.vstack(pts), np.vstack(cols), np.concatenate(confs), voxel, neighbors, std_ratio,
                       max_points)


def clean_cloud(points: np.ndarray, colors: np.ndarray, conf: np.ndarray, voxel: float = 0.004,
                neighbors: int = 20, std_ratio: float = 2.0, max_points: int = 400_000
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Voxel down-sampling (``voxel`` x robust bbox diagonal: points, colours and confidence averaged per voxel,
    voxels in lexicographic order) then statistical outlier removal (a point goes when its mean distance to its
    ``neighbors`` nearest points, itself included, exceeds the cloud's mean of those by ``std_ratio`` standard
    deviations), then at most ``max_points`` drawn at random."""
    from scipy.spatial import cKDTree

    if len(points) == 0:
        return points, colors, conf
    p = np.asarray(points, np.float64)
    c = np.clip(np.asarray(colors, np.float64), 0, 1)
    n = np.asarray(conf, np.float64)
    if voxel > 0:
        size = voxel * _robust_diagonal(p)
        cell = np.floor((p - (p.min(axis=0) - size / 2)) / size).astype(np.int64)
        dims = cell.max(axis=0) + 1
        if float(np.prod(dims.astype(np.float64))) < 2.0 ** 62:  # one int64 key per cell, lexicographic in (x, y, z)
            _, inv, count = np.unique(np.ravel_multi_index(cell.T, tuple(dims)), return_inverse=True,
                                      return_counts=True)
        else:  # a grid too large for one key (far outliers, a tiny voxel): the same cells by rows, slower
            _, inv, count = np.unique(cell, axis=0, return_inverse=True, return_counts=True)
            inv = inv.ravel()

        def mean(x: np.ndarray) -> np.ndarray:
            return np.stack([np.bincount(inv, x[:, k], len(count)) for k in range(x.shape[1])], 1) / count[:, None]

        p, c, n = mean(p), mean(c), mean(n[:, None])[:, 0]
    if neighbors > 0 and len(p) > neighbors:
        d, _ = cKDTree(p).query(p, k=neighbors, workers=-1)
        avg = d.mean(axis=1)
        keep = (avg > 0) & (avg < avg.mean() + std_ratio * avg.std(ddof=1))
        p, c, n = p[keep], c[keep], n[keep]
    return _at_most(p, c, n, max_points)


def _at_most(p: np.ndarray, c: np.ndarray, n: np.ndarray, max_points: int
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """At most ``max_points`` of the cloud, drawn at random (seed 0)."""
    if len(p) > max_points:
        k = np.random.default_rng(0).choice(len(p), max_points, replace=False)
        p, c, n = p[k], c[k], n[k]
    return p, c, n


def _robust_diagonal(points: np.ndarray) -> float:
    """Diagonal of the box between the points' 1st and 99th percentiles (1 when that is 0)."""
    lo, hi = np.percentile(points, 1, axis=0), np.percentile(points, 99, axis=0)
    return float(np.linalg.norm(hi - lo)) or 1.0


def clean_cloud_open3d(points: np.ndarray, colors: np.ndarray, conf: np.ndarray, voxel: float = 0.004,
                       neighbors: int = 20, std_ratio: float = 2.0, max_points: int = 400_000
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`clean_cloud` by open3d (``voxel_down_sample``, ``remove_statistical_outlier``): the reference it is
    tested against (its voxels come out in hash order)."""
    import open3d as o3d

    if len(points) == 0:
        return points, colors, conf
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points.astype(np.float64)))
    pc.colors = o3d.utility.Vector3dVector(np.clip(colors, 0, 1).astype(np.float64))
    # carry confidence through the voxel grid in the normals' x (averaged like the colours)
    pc.normals = o3d.utility.Vector3dVector(np.c_[conf, np.zeros((len(conf), 2))].astype(np.float64))
    if voxel > 0:
        pc = pc.voxel_down_sample(voxel * _robust_diagonal(points))
    if neighbors > 0 and len(pc.points) > neighbors:
        pc, _ = pc.remove_statistical_outlier(nb_neighbors=neighbors, std_ratio=std_ratio)
    p, c, n = np.asarray(pc.points), np.asarray(pc.colors), np.asarray(pc.normals)[:, 0]
    return _at_most(p, c, n, max_points)
