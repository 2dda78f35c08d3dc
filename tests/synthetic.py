"""A tiny RGB-D scene with known geometry for end-to-end tests: a textured ground plane seen from a few posed
cameras, depth by exact ray-plane intersection. Written as a nerfstudio transforms.json dataset."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from shared.camera import Camera, look_at
from shared.datasets import write_transforms
from shared.images import save_depth, save_image


def plane_texture(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """A rich, non-repeating colour pattern on the plane z = 0 (float RGB in [0, 1])."""
    r = 0.5 + 0.5 * np.sin(3.1 * x + 1.7 * np.sin(2.3 * y))
    g = 0.5 + 0.5 * np.sin(2.7 * y + 1.3 * np.cos(1.9 * x))
    b = 0.5 + 0.5 * np.sin(4.3 * (x + y) + np.sin(5.0 * x * y))
    checker = ((np.floor(x * 2) + np.floor(y * 2)) % 2) * 0.25
    return np.clip(np.stack([r, g, b], -1) * 0.75 + checker[..., None], 0, 1)


def render_plane(cam: Camera, c2w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    rays = cam.pixel_rays() @ c2w[:3, :3].T  # world directions with camera z = 1
    o = c2w[:3, 3]
    t = -o[2] / np.where(np.abs(rays[..., 2]) < 1e-9, -1e-9, rays[..., 2])  # hit z = 0; t is camera z-depth
    t = np.where(t > 0, t, 0.0)
    p = o + rays * t[..., None]
    img = plane_texture(p[..., 0], p[..., 1]).astype(np.float32)
    img[t <= 0] = 0.0
    return img, t


def make_plane_dataset(root: Path, n: int = 8, width: int = 64, height: int = 48) -> Path:
    """Write ``n`` posed RGB-D frames orbiting above the plane; returns ``root``."""
    cam = Camera(width, height, 0.9 * width, 0.9 * width, width / 2, height / 2)
    names, poses, depths = [], [], []
    for k in range(n):
        a = 0.5 * k / max(1, n - 1)
        eye = np.array([2.0 * np.cos(a), 2.0 * np.sin(a), 2.5])
        c2w = look_at(eye, [0.3 * np.cos(a), 0.3 * np.sin(a), 0.0])
        img, depth = render_plane(cam, c2w)
        name = f"images/{k:04d}.png"
        save_image(root / name, img)
        save_depth(root / f"depth/{k:04d}.png", depth)
        names.append(name)
        depths.append(f"depth/{k:04d}.png")
        poses.append(c2w)
    write_transforms(root / "transforms.json", names, np.stack(poses), [cam] * n,
                     extra={"depth_unit_scale_factor": 0.001}, depth_names=depths)
    return root
