"""Projective point-to-plane ICP between two RGB-D views (KinectFusion's data association): view j's depth points,
moved by the current pose, are projected into view i and paired with the point of i's depth map at that pixel,
so no nearest-neighbour search is needed; each step solves the linearised point-to-plane least squares with
Tukey weights (iteratively reweighted). The target's normals come from its organised depth map by central
differences. Numpy only: the depth backend's ICP without open3d (``DepthBackend(icp="open3d")`` is the
nearest-neighbour reference it is measured against, ``benchmarks/pairs.py``)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shared.camera import Camera, pixel_index


@dataclass
class DepthTarget:
    """An ICP target: view i's organised points (HxWx3, camera frame), their normals (HxWx3) and where both are
    valid (HxW)."""

    camera: Camera
    points: np.ndarray
    normals: np.ndarray
    valid: np.ndarray

    def planarity(self) -> float:
        """Smallest eigenvalue of the second-moment matrix of the normals (every other pixel's): near 0 where the
        depth is (near-)planar, 1/3 for normals spread evenly over the sphere."""
        n = self.normals[::2, ::2][self.valid[::2, ::2]]
        return float(np.linalg.eigvalsh(n.T @ n / len(n))[0]) if len(n) else 0.0


def depth_target(camera: Camera, depth: np.ndarray, step: int = 2, max_jump: float = 0.05) -> DepthTarget:
    """View ``depth``'s ICP target. A pixel's normal is the cross product of its neighbours' differences ``step``
    pixels away along the row and the column; it is valid where all four neighbours have depth within ``max_jump``
    of its own (relative), so no normal spans an occlusion edge."""
    z = np.asarray(depth, np.float64)
    pts = camera.backproject(z)
    ok = z > 0
    n = np.zeros_like(pts)
    valid = np.zeros_like(ok)
    s = step
    if z.shape[0] > 2 * s and z.shape[1] > 2 * s:
        c = z[s:-s, s:-s]
        near = ok[s:-s, s:-s].copy()
        for nb in (z[s:-s, 2 * s:], z[s:-s, :-2 * s], z[2 * s:, s:-s], z[:-2 * s, s:-s]):
            near &= (nb > 0) & (np.abs(nb - c) <= max_jump * c)
        dx = pts[s:-s, 2 * s:] - pts[s:-s, :-2 * s]
        dy = pts[2 * s:, s:-s] - pts[:-2 * s, s:-s]
        cr = np.cross(dx, dy)
        norm = np.linalg.norm(cr, axis=-1)
        near &= norm > 0
        n[s:-s, s:-s] = np.where(near[..., None], cr / np.where(norm > 0, norm, 1.0)[..., None], 0.0)
        valid[s:-s, s:-s] = near
    return DepthTarget(camera, pts, n, valid)


def depth_source(camera: Camera, depth: np.ndarray, stride: int) -> np.ndarray:
    """View ``depth``'s ICP source: every ``stride``-th pixel's point with depth (Nx3, camera frame)."""
    z = np.asarray(depth, np.float64)[::stride, ::stride]
    rays = camera.pixel_rays()[::stride, ::stride]
    return (rays * z[..., None])[z > 0]


def _exp_se3(x: np.ndarray) -> np.ndarray:
    """4x4 rigid motion of a small twist ``x = (w, v)`` (rotation vector, translation), rotation by Rodrigues."""
    w, v = x[:3], x[3:]
    th = float(np.linalg.norm(w))
    k = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    if th < 1e-12:
        r = np.eye(3) + k
    else:
        r = np.eye(3) + np.sin(th) / th * k + (1 - np.cos(th)) / th ** 2 * (k @ k)
    out = np.eye(4)
    out[:3, :3], out[:3, 3] = r, v
    return out


@dataclass
class IcpResult:
    """Pose of the source camera in the target's frame, the share of source points with a partner within the last
    stage's reach (open3d's fitness), their RMS distance, and the steps taken."""

    transformation: np.ndarray
    fitness: float
    rmse: float
    iterations: int


def projective_icp(source: np.ndarray, target: DepthTarget, reach: float, tukey_k: float, init: np.ndarray,
                   max_iterations: int = 20, tolerance: float = 1e-4) -> IcpResult:
    """Point-to-plane ICP of ``source`` (Nx3 in its camera frame) onto ``target`` from pose ``init`` (source
    camera in the target's frame): pairs farther apart than ``reach`` are dropped, residuals weighted by Tukey's
    biweight of width ``tukey_k``; ends after ``max_iterations`` or once fitness and RMSE change by less than
    ``tolerance`` (relative), as open3d's convergence criteria do."""
    cam = target.camera
    h, w = target.valid.shape
    t = np.asarray(init, np.float64).copy()
    fitness = rmse = 0.0
    for step in range(max_iterations + 1):  # the last pass only scores the final pose
        p = source @ t[:3, :3].T + t[:3, 3]
        z = p[:, 2]
        front = z > 1e-9
        zs = np.where(front, z, 1.0)
        uv = pixel_index(np.c_[cam.fx * p[:, 0] / zs + cam.cx, cam.fy * p[:, 1] / zs + cam.cy])
        k = np.flatnonzero(front & (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h))
        u, v = uv[k, 0], uv[k, 1]
        ok = target.valid[v, u]
        k, u, v = k[ok], u[ok], v[ok]
        d = p[k] - target.points[v, u]
        dist = np.linalg.norm(d, axis=1)
        near = dist < reach
        k, d, dist, u, v = k[near], d[near], dist[near], u[near], v[near]
        new_fitness = len(k) / max(len(source), 1)
        new_rmse = float(np.sqrt(np.mean(dist ** 2))) if len(k) else 0.0
        converged = step > 0 and abs(new_fitness - fitness) <= tolerance * max(fitness, 1e-12) and \
            abs(new_rmse - rmse) <= tolerance * max(rmse, 1e-12)
        fitness, rmse = new_fitness, new_rmse
        if converged or step == max_iterations or len(k) < 6:
            return IcpResult(t, fitness, rmse, step)
        n = target.normals[v, u]
        r = np.einsum("ij,ij->i", n, d)
        wt = np.where(np.abs(r) < tukey_k, (1 - (r / tukey_k) ** 2) ** 2, 0.0)
        jac = np.c_[np.cross(p[k], n), n]
        jw = jac * wt[:, None]
        try:
            x = -np.linalg.solve(jw.T @ jac, jw.T @ r)
        except np.linalg.LinAlgError:
            return IcpResult(t, fitness, rmse, step)
        t = _exp_se3(x) @ t
    return IcpResult(t, fitness, rmse, max_iterations)
