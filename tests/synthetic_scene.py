"""Synthetic scenes with known geometry for the pointmap and alignment tests (not a test module)."""

from __future__ import annotations

import numpy as np

from server.pointmaps.base import PairPointmap
from shared.camera import Camera, invert_pose, look_at


def ring_cameras(n: int, radius: float = 4.0, height: float = 0.8, arc: float = 2.2, seed: int = 0) -> np.ndarray:
    """``n`` OpenCV c2w poses on an arc around the origin, looking at it (jittered)."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        a = arc * k / max(n - 1, 1) + rng.normal(0, 0.02)
        eye = np.array([radius * np.cos(a), radius * np.sin(a), height + rng.normal(0, 0.1)])
        out.append(look_at(eye, rng.normal(0, 0.05, 3)))
    return np.stack(out)


def box_depth(cam: Camera, c2w: np.ndarray, half: float = 1.0, wall: float = 8.0) -> np.ndarray:
    """Z-depth of a scene made of a cube (side ``2*half``) at the origin inside a large box room."""
    rays_c = cam.pixel_rays().reshape(-1, 3)
    d = rays_c @ c2w[:3, :3].T
    o = c2w[:3, 3]

    def slab(lo: float, hi: float, inside: bool) -> np.ndarray:
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (lo - o) / d
            t2 = (hi - o) / d
        tmin = np.nanmax(np.minimum(t1, t2), axis=1)
        tmax = np.nanmin(np.maximum(t1, t2), axis=1)
        if inside:
            return tmax
        return np.where((tmax >= tmin) & (tmin > 0), tmin, np.inf)

    t = np.minimum(slab(-half, half, False), slab(-wall, wall, True))
    return t.reshape(cam.height, cam.width)  # ray z = 1, so t is the z-depth


def exact_pointmaps(cam: Camera, c2w: np.ndarray, pairs: list[tuple[int, int]], scales: np.ndarray | None = None
                    ) -> list[PairPointmap]:
    """Noise-free pointmaps of each pair in frame i, multiplied by a per-pair scale."""
    depth = [box_depth(cam, m) for m in c2w]
    out = []
    for k, (i, j) in enumerate(pairs):
        s = 1.0 if scales is None else float(scales[k])
        t_ij = invert_pose(c2w[i]) @ c2w[j]
        pi = cam.backproject(depth[i])
        pj = cam.backproject(depth[j]) @ t_ij[:3, :3].T + t_ij[:3, 3]
        c = np.ones(depth[i].shape)
        ts = t_ij.copy()
        ts[:3, 3] *= s
        out.append(PairPointmap(i, j, s * pi, s * pj, c, c.copy(), ts, 1.0 + k % 3))
    return out


def _value_noise(p: np.ndarray, freq: float, seed: int) -> np.ndarray:
    """Trilinear value noise of Nx3 points at lattice frequency ``freq``."""
    q = p * freq
    i0 = np.floor(q).astype(np.int64)
    f = q - i0
    f = f * f * (3 - 2 * f)

    def h(ix: np.ndarray) -> np.ndarray:
        x = (ix[:, 0] * 73856093) ^ (ix[:, 1] * 19349663) ^ (ix[:, 2] * 83492791) ^ seed
        x = (x ^ (x >> 13)) * 1274126177
        return ((x ^ (x >> 16)) & 0xFFFF) / 65535.0

    out = np.zeros(len(p))
    for dx in (0, 1):
        for dy in (0, 1):
            for dz in (0, 1):
                w = (f[:, 0] if dx else 1 - f[:, 0]) * (f[:, 1] if dy else 1 - f[:, 1])
                w = w * (f[:, 2] if dz else 1 - f[:, 2])
                out += w * h(i0 + np.array([dx, dy, dz]))
    return out


def render(cam: Camera, c2w: np.ndarray, half: float = 1.0, wall: float = 8.0) -> tuple[np.ndarray, np.ndarray]:
    """Image (HxWx3 float32) and z-depth of the textured cube-in-a-room scene (procedural 3-D noise texture)."""
    depth = box_depth(cam, c2w, half, wall)
    x = (cam.pixel_rays() * depth[..., None]).reshape(-1, 3) @ c2w[:3, :3].T + c2w[:3, 3]
    g = 0.5 * _value_noise(x, 6.0, 1) + 0.3 * _value_noise(x, 17.0, 2) + 0.2 * _value_noise(x, 41.0, 3)
    g = np.clip((g - 0.2) / 0.6, 0, 1)
    img = np.stack([g, 0.8 * g + 0.1, 0.6 * g + 0.2], -1).reshape(cam.height, cam.width, 3).astype(np.float32)
    return img, depth
