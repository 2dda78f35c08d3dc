"""An RGB-D camera by ray casting (open3d ``RaycastingScene``): no GL needed.

One ray per pixel centre, direction ``R @ ((u - cx) / fx, (v - cy) / fy, 1)`` (OpenCV axes, see
:mod:`shared.camera`), so the hit distance ``t_hit`` *is* the z-depth. ``primitive_uvs`` from open3d are the
barycentric weights ``(b1, b2)`` of corners 1 and 2 (corner 0 gets ``1 - b1 - b2``), not texture coordinates:
the triangle's corner UVs are interpolated with them, wrapped to [0, 1), and looked up at column ``s * W``,
row ``(1 - t) * H`` (the convention of :mod:`edge.sim.world`), bilinear. Colour = texture x a headlight
Lambert term ``ambient + (1 - ambient) * |n . ray|`` so that faces of one texture still differ in shade.

Depth is 0 where nothing is hit or beyond ``max_depth``; ``noise=True`` adds RealSense-D455-like noise, an RMS
error growing with the square of the distance (2 % at 4 m: ``sigma = 0.005 z^2``), and drops returns closer
than ``min_depth``.
"""

from __future__ import annotations

import numpy as np

from edge.sim.config import CameraConfig
from edge.sim.world import World
from shared.camera import check_pose
from shared.errors import InputError


def build_scene(world: World):
    """An open3d ``RaycastingScene`` holding the world mesh (geometry id 0, primitive ids = triangle ids)."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(world.mesh.vertices.astype(np.float32)),
                        o3d.core.Tensor(world.mesh.triangles.astype(np.uint32)))
    return scene


class RGBDCamera:
    """Renders float32 RGB (HxWx3, [0, 1]) and z-depth (HxW metres, 0 = no return) from an OpenCV c2w pose."""

    def __init__(self, world: World, config: CameraConfig | None = None, scene=None, seed: int = 0):
        self.world = world
        self.config = config or CameraConfig()
        self.camera = self.config.camera()
        self.scene = scene if scene is not None else build_scene(world)
        self._rays_cam = self.camera.pixel_rays().reshape(-1, 3).astype(np.float32)
        self._rng = np.random.default_rng(seed)
        self._tri_uv = world.mesh.uvs.astype(np.float32)
        self._tri_mat = world.mesh.material_ids
        # every material as one texture in a flat texel array (a flat colour is a 1x1 texture)
        texs = [m.texture if m.texture is not None else np.array([[m.color]], np.float32) for m in world.materials]
        self._tex_w = np.array([t.shape[1] for t in texs], np.int64)
        self._tex_h = np.array([t.shape[0] for t in texs], np.int64)
        self._tex_off = np.concatenate([[0], np.cumsum(self._tex_w * self._tex_h)[:-1]]).astype(np.int64)
        self._texels = np.concatenate([t.reshape(-1, 3) for t in texs]).astype(np.float32)
        # per triangle, for the fast path: corner-0 UV and the two UV edges (T, 6), texture w, h (float) and the
        # texel offset (int), so one hit costs two gathers of triangle data and four of texels
        uv = self._tri_uv
        self._tri_st = np.concatenate([uv[:, 0], uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]], axis=1)
        self._tri_wh = np.stack([self._tex_w, self._tex_h], 1)[self._tri_mat].astype(np.float32)
        self._tri_off = self._tex_off[self._tri_mat]
        if len(self._texels) >= np.iinfo(np.int32).max:
            raise InputError(f"world textures hold {len(self._texels)} texels: too many for the renderer")

    def cast(self, origins: np.ndarray, directions: np.ndarray) -> dict:
        """Raw open3d hits for N rays: ``t_hit``, ``primitive_ids``, ``primitive_uvs``, ``primitive_normals``."""
        import open3d as o3d

        rays = np.concatenate([origins, directions], axis=1).astype(np.float32)
        ans = self.scene.cast_rays(o3d.core.Tensor(rays))
        return {k: ans[k].numpy() for k in ("t_hit", "primitive_ids", "primitive_uvs", "primitive_normals")}

    def shade(self, prim: np.ndarray, bary: np.ndarray, normals: np.ndarray, dirs: np.ndarray) -> np.ndarray:
        """Colour of N hits: textured (bilinear, wrapped UVs) or flat, with headlight Lambert shading.

        The fast twin of :meth:`shade_reference` (same result to float32 rounding): per-triangle tables,
        float32/int32 arithmetic, no work on the misses when everything is hit (indoors).
        """
        n = len(prim)
        hit = prim != np.iinfo(np.uint32).max
        all_hit = bool(hit.all())
        if not all_hit and not hit.any():
            return np.zeros((n, 3), np.float32)
        idx = None if all_hit else np.nonzero(hit)[0]
        pid = (prim if all_hit else prim[idx]).astype(np.int64)
        b = bary if all_hit else bary[idx]
        b1, b2 = b[:, 0:1], b[:, 1:2]
        tst = np.take(self._tri_st, pid, axis=0)  # np.take: several times faster than fancy indexing
        st = tst[:, 0:2] + b1 * tst[:, 2:4] + b2 * tst[:, 4:6]
        st -= np.floor(st)
        wh = np.take(self._tri_wh, pid, axis=0)
        x = st[:, 0] * wh[:, 0] - 0.5
        y = (1.0 - st[:, 1]) * wh[:, 1] - 0.5
        x0f, y0f = np.floor(x), np.floor(y)
        fx, fy = (x - x0f)[:, None], (y - y0f)[:, None]
        w = wh[:, 0].astype(np.int32)
        h = wh[:, 1].astype(np.int32)
        x0, y0 = x0f.astype(np.int32), y0f.astype(np.int32)
        x0 += w * (x0 < 0)  # x in [-0.5, w - 0.5): only the edges wrap
        y0 += h * (y0 < 0)
        x1, y1 = x0 + 1, y0 + 1
        x1 -= w * (x1 >= w)
        y1 -= h * (y1 >= h)
        off = np.take(self._tri_off, pid).astype(np.int32)
        r0, r1 = off + y0 * w, off + y1 * w
        t = self._texels
        col = ((np.take(t, r0 + x0, axis=0) * (1 - fx) + np.take(t, r0 + x1, axis=0) * fx) * (1 - fy)
               + (np.take(t, r1 + x0, axis=0) * (1 - fx) + np.take(t, r1 + x1, axis=0) * fx) * fy)
        d = dirs if all_hit else dirs[idx]
        nrm = normals if all_hit else normals[idx]
        lam = np.abs(np.einsum("ij,ij->i", nrm, d)) / np.sqrt(np.einsum("ij,ij->i", d, d))
        a = self.config.ambient
        col *= (a + (1 - a) * lam)[:, None]
        np.clip(col, 0.0, 1.0, out=col)
        if all_hit:
            return col.astype(np.float32, copy=False)
        rgb = np.zeros((n, 3), np.float32)
        rgb[idx] = col
        return rgb

    def shade_reference(self, prim: np.ndarray, bary: np.ndarray, normals: np.ndarray, dirs: np.ndarray
                        ) -> np.ndarray:
        """The obvious version of :meth:`shade` (per-corner UV interpolation, modulo wrap; for tests)."""
        n = len(prim)
        rgb = np.zeros((n, 3), np.float32)
        hit = prim != np.iinfo(np.uint32).max
        if not hit.any():
            return rgb
        idx = np.nonzero(hit)[0]
        pid = prim[idx].astype(np.int64)
        b1, b2 = bary[idx, 0], bary[idx, 1]
        uv = self._tri_uv[pid]
        st = (1 - b1 - b2)[:, None] * uv[:, 0] + b1[:, None] * uv[:, 1] + b2[:, None] * uv[:, 2]
        st -= np.floor(st)
        mats = self._tri_mat[pid]
        w, h, off = self._tex_w[mats], self._tex_h[mats], self._tex_off[mats]
        x = st[:, 0] * w - 0.5
        y = (1.0 - st[:, 1]) * h - 0.5
        x0, y0 = np.floor(x), np.floor(y)
        fx, fy = (x - x0)[:, None], (y - y0)[:, None]
        x0, y0 = x0.astype(np.int64) % w, y0.astype(np.int64) % h
        x1, y1 = (x0 + 1) % w, (y0 + 1) % h
        t = self._texels
        col = ((t[off + y0 * w + x0] * (1 - fx) + t[off + y0 * w + x1] * fx) * (1 - fy)
               + (t[off + y1 * w + x0] * (1 - fx) + t[off + y1 * w + x1] * fx) * fy)
        d = dirs[idx] / np.linalg.norm(dirs[idx], axis=1, keepdims=True)
        lam = np.abs(np.sum(normals[idx] * d, axis=1))
        a = self.config.ambient
        rgb[idx] = col * (a + (1 - a) * lam)[:, None]
        return np.clip(rgb, 0.0, 1.0)

    def render(self, c2w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """RGB and z-depth from an OpenCV camera-to-world pose (noise-free depth kept in ``last_clean_depth``)."""
        import open3d as o3d

        m = check_pose(c2w, "camera pose")
        # world rays R @ ray_cam, one column at a time: a BLAS matmul here is slowed tenfold by open3d's
        # worker threads competing with OpenBLAS's on a busy machine
        r = m[:3, :3].astype(np.float32)
        rx, ry = self._rays_cam[:, 0], self._rays_cam[:, 1]
        rays = np.empty((len(rx), 6), np.float32)
        rays[:, :3] = m[:3, 3]
        for i in range(3):
            rays[:, 3 + i] = r[i, 0] * rx + r[i, 1] * ry + r[i, 2]
        dirs = rays[:, 3:]
        ans = self.scene.cast_rays(o3d.core.Tensor(rays))
        hits = {k: ans[k].numpy() for k in ("t_hit", "primitive_ids", "primitive_uvs", "primitive_normals")}
        h, w = self.camera.height, self.camera.width
        depth = hits["t_hit"].astype(np.float32)
        rgb = self.shade(hits["primitive_ids"], hits["primitive_uvs"], hits["primitive_normals"], dirs)
        depth[~np.isfinite(depth)] = 0.0
        c = self.config
        clean = depth.copy()
        clean[(clean < c.min_depth) | (clean > c.max_depth)] = 0.0
        self.last_clean_depth = clean.reshape(h, w)
        if c.noise:
            depth = depth + self._rng.standard_normal(depth.shape, dtype=np.float32) * c.noise_coeff * depth ** 2
        depth[(depth < c.min_depth) | (depth > c.max_depth)] = 0.0
        return rgb.reshape(h, w, 3), depth.reshape(h, w)

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Unsigned distance from each of N points to the world mesh (for collision checks)."""
        import open3d as o3d

        p = np.asarray(points, dtype=np.float32).reshape(-1, 3)
        if not np.all(np.isfinite(p)):
            raise InputError("distance query: points contain NaN or infinite values")
        return self.scene.compute_distance(o3d.core.Tensor(p)).numpy()


def vehicle_camera_pose(position: np.ndarray, yaw: float, pitch: float = 0.0) -> np.ndarray:
    """OpenCV c2w of a forward camera on a level vehicle at ``position`` with ENU ``yaw`` (0 = +x, CCW).

    ``pitch`` > 0 tilts the camera up.
    """
    cy, sy, cp, sp = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch)
    fwd = np.array([cy * cp, sy * cp, sp])
    right = np.array([sy, -cy, 0.0])
    down = np.cross(fwd, right)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = right, down, fwd, np.asarray(position, dtype=np.float64)
    return m
