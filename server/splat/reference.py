"""Slow, obvious reference renderer: float64, one Gaussian at a time, every pixel of the image (no tiles,
no boxes), differentiable through torch autograd. Use it on tiny scenes only (tests).

It re-derives the projection per Gaussian with explicit matrices rather than calling
:func:`server.splat.rasterize.project`, so the fast path is checked end to end. The compositing rules are
the ones in :mod:`server.splat.rasterize`.
"""

from __future__ import annotations

import torch

from server.splat.rasterize import ALPHA_MAX, ALPHA_MIN, EPS2D, NEAR, T_MIN, eval_sh


def _rotmat(q: torch.Tensor) -> torch.Tensor:
    w, x, y, z = q / torch.sqrt((q * q).sum())
    return torch.stack([
        torch.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)]),
        torch.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)]),
        torch.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]),
    ])


def render(means: torch.Tensor, quats: torch.Tensor, scales: torch.Tensor, opacities: torch.Tensor,
           colors: torch.Tensor, viewmat: torch.Tensor, K: torch.Tensor, width: int, height: int,
           sh_degree: int | None, background: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``(H, W, C)`` image and ``(H, W)`` alpha in float64 (see :func:`server.splat.rasterize.rasterize`)."""
    f64 = torch.float64
    means, quats, scales, opacities, colors, viewmat, K, bg = (
        t.to(f64) for t in (means, quats, scales, opacities, colors, viewmat, K, background))
    R, tr = viewmat[:3, :3], viewmat[:3, 3]
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    campos = -R.T @ tr
    ys, xs = torch.meshgrid(torch.arange(height, dtype=f64) + 0.5, torch.arange(width, dtype=f64) + 0.5,
                            indexing="ij")
    splats = []
    for i in range(means.shape[0]):
        pc = R @ means[i] + tr
        if not bool(pc[2] > NEAR):
            continue
        z = pc[2]
        lim_x = ((width - cx) / fx + 0.15 * width / fx, cx / fx + 0.15 * width / fx)
        lim_y = ((height - cy) / fy + 0.15 * height / fy, cy / fy + 0.15 * height / fy)
        tx = z * torch.clamp(pc[0] / z, -lim_x[1], lim_x[0])
        ty = z * torch.clamp(pc[1] / z, -lim_y[1], lim_y[0])
        zero = torch.zeros((), dtype=f64)
        J = torch.stack([torch.stack([fx / z, zero, -fx * tx / z ** 2]),
                         torch.stack([zero, fy / z, -fy * ty / z ** 2])])
        Rq = _rotmat(quats[i])
        S = torch.diag(scales[i])
        sigma3 = Rq @ S @ S @ Rq.T
        cov = J @ R @ sigma3 @ R.T @ J.T + EPS2D * torch.eye(2, dtype=f64)
        if not bool(torch.det(cov) > 0):
            continue
        conic = torch.linalg.inv(cov)
        mean2d = torch.stack([fx * pc[0] / z + cx, fy * pc[1] / z + cy])
        if sh_degree is None:
            col = colors[i]
        else:
            d = means[i] - campos
            col = torch.clamp_min(eval_sh(sh_degree, colors[i:i + 1], (d / torch.sqrt((d * d).sum()))[None])[0]
                                  + 0.5, 0.0)
        splats.append((float(z.detach()), i, mean2d, conic, opacities[i], col))
    splats.sort(key=lambda s: (s[0], s[1]))
    T = torch.ones(height, width, dtype=f64)
    done = torch.zeros(height, width, dtype=torch.bool)
    img = torch.zeros(height, width, bg.shape[0], dtype=f64)
    for _, _, m, conic, o, col in splats:
        dx, dy = m[0] - xs, m[1] - ys
        sigma = 0.5 * (conic[0, 0] * dx * dx + conic[1, 1] * dy * dy) + conic[0, 1] * dx * dy
        alpha = torch.clamp(o * torch.exp(-sigma), max=ALPHA_MAX)
        use = (sigma >= 0) & (alpha >= ALPHA_MIN) & ~done
        stop = use & (T * (1 - alpha) < T_MIN)
        done = done | stop
        use = use & ~stop
        a = torch.where(use, alpha, torch.zeros_like(alpha))
        img = img + (a * T)[..., None] * col
        T = T * (1 - a)
    img = img + T[..., None] * bg
    return img, 1 - T
