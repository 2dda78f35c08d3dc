"""gsplat backend (CUDA only; imported lazily by :func:`server.splat.rasterize.rasterize`; ``pip install
exploregs[gsplat]``).

Calls ``gsplat.rasterization(means, quats, scales, opacities, colors, viewmats, Ks, width, height,
sh_degree=..., backgrounds=..., packed=False, eps2d=0.3, rasterize_mode="classic")`` with a batch of one
camera. Its conventions are ours (world-to-camera viewmat in OpenCV axes, pixel centres at +0.5 as in
:mod:`shared.camera`, 3DGS compositing), so images agree with the CPU backend up to float32 and its alpha clamp
(0.999 vs 0.99).

Tensors already on the GPU (training with this backend keeps the Gaussians, Adam's state and the views there,
:func:`server.splat.train.fit`) are used as they are and the result stays on the GPU; CPU inputs (a one-off
render) are moved and the result comes back to their device. ``info["means2d"]`` is the tensor whose gradient
is retained, ``(1, N, 2)``; ``info["rows"]`` picks the visible Gaussians' rows of it and ``info["ids"]`` names
them (the same indices: unpacked, one row per Gaussian), so densification counts a Gaussian only in the views
that see it.
"""

from __future__ import annotations

import torch

from server.splat.rasterize import RenderResult
from shared.errors import InputError


def available() -> str | None:
    """None when gsplat can render here, else the reason it cannot."""
    try:
        import gsplat  # noqa: F401
    except ImportError:
        return "the gsplat package is not installed (pip install 'exploregs[gsplat]')"
    if not torch.cuda.is_available():
        return "no CUDA device"
    return None


def render(means: torch.Tensor, quats: torch.Tensor, scales: torch.Tensor, opacities: torch.Tensor,
           colors: torch.Tensor, viewmat: torch.Tensor, K: torch.Tensor, width: int, height: int,
           sh_degree: int | None, background: torch.Tensor) -> RenderResult:
    """Render one view on the GPU (see the module docs for where tensors live)."""
    why = available()
    if why is not None:
        raise InputError(f"backend 'gsplat': {why}")
    import gsplat

    src = means.device
    dev = src if src.type == "cuda" else torch.device("cuda")
    f32 = torch.float32

    def on(t: torch.Tensor) -> torch.Tensor:
        return t if t.device == dev and t.dtype == f32 else t.to(dev, f32)

    img, alpha, meta = gsplat.rasterization(
        on(means), on(quats), on(scales), on(opacities), on(colors), on(viewmat)[None], on(K)[None], int(width),
        int(height), sh_degree=sh_degree, backgrounds=on(background)[None], packed=False, eps2d=0.3,
        rasterize_mode="classic")
    m2d = meta.get("means2d")
    if m2d is not None and m2d.requires_grad:
        m2d.retain_grad()
    radii = meta["radii"][0]  # (N,) or, in newer gsplat, (N, 2)
    visible = (radii > 0).all(-1) if radii.ndim == 2 else radii > 0
    rows = torch.nonzero(visible).flatten()
    info = {"backend": "gsplat", "requested": "gsplat", "means2d": m2d, "rows": rows, "ids": rows, "meta": meta}
    img, alpha = img[0], alpha[0, ..., 0]
    if src != dev:
        img, alpha = img.to(src), alpha.to(src)
    return RenderResult(img, alpha, info)
