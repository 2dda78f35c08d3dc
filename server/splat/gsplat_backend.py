"""gsplat backend (CUDA only; imported lazily by :func:`server.splat.rasterize.rasterize`).

Calls ``gsplat.rasterization(means, quats, scales, opacities, colors, viewmats, Ks, width, height,
sh_degree=..., backgrounds=..., packed=False, eps2d=0.3, rasterize_mode="classic")`` with a batch of one
camera. Its conventions are ours (world-to-camera viewmat in OpenCV axes, pixel centres at +0.5, 3DGS
compositing), so images agree with the CPU backend up to float32 and its alpha clamp (0.999 vs 0.99).
"""

from __future__ import annotations

import torch

from server.splat.rasterize import RenderResult
from shared.errors import InputError


def render(means: torch.Tensor, quats: torch.Tensor, scales: torch.Tensor, opacities: torch.Tensor,
           colors: torch.Tensor, viewmat: torch.Tensor, K: torch.Tensor, width: int, height: int,
           sh_degree: int | None, background: torch.Tensor) -> RenderResult:
    """Render one view on the GPU; inputs may live on the CPU (they are moved and the result comes back)."""
    try:
        import gsplat
    except ImportError as e:
        raise InputError("backend 'gsplat' needs the gsplat package (pip install gsplat) and CUDA") from e
    if not torch.cuda.is_available():
        raise InputError("backend 'gsplat' needs a CUDA device")
    dev = torch.device("cuda")
    src = means.device
    f32 = torch.float32
    args = [t.to(dev, f32) for t in (means, quats, scales, opacities, colors)]
    img, alpha, meta = gsplat.rasterization(
        *args, viewmat.to(dev, f32)[None], K.to(dev, f32)[None], int(width), int(height),
        sh_degree=sh_degree, backgrounds=background.to(dev, f32)[None], packed=False, eps2d=0.3,
        rasterize_mode="classic")
    m2d = meta.get("means2d")
    if m2d is not None and m2d.requires_grad:
        m2d.retain_grad()
    info = {"backend": "gsplat", "means2d": m2d[0] if m2d is not None else None,
            "ids": torch.arange(means.shape[0], device=dev), "meta": meta}
    return RenderResult(img[0].to(src), alpha[0, ..., 0].to(src), info)
