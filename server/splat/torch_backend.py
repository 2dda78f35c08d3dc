"""Plain vectorised torch compositing (autograd does the backward): the baseline the numba backend is
measured against, and a second independent implementation of the compositing rules.

Gaussians are binned into 16x16 tiles (the exact footprint box of :mod:`server.splat.cpu`, 8x8 there), each tile's
list is padded to the longest, and chunks of tiles are evaluated as dense ``(tiles, K, 256)`` tensors with a
cumulative product for the transmittance. Each chunk runs under activation checkpointing so memory stays
bounded by one chunk, at the price of recomputing it in the backward pass.
"""

from __future__ import annotations

import math

import torch
from torch.utils.checkpoint import checkpoint

from server.splat.rasterize import ALPHA_MAX, ALPHA_MIN, T_MIN

TILE = 16
CHUNK_ELEMS = 1 << 22


def _bin(means2d: torch.Tensor, conics: torch.Tensor, opac: torch.Tensor, depths: torch.Tensor, width: int,
         height: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-tile padded lists of Gaussian ids, front to back: ``(ntiles, K)`` ids (``-1`` pads)."""
    with torch.no_grad():
        a, b, c = conics.unbind(-1)
        det = a * c - b * b
        t = torch.log(255.0 * opac.clamp_min(1e-12))
        ok = (opac >= ALPHA_MIN) & (det > 0)
        dets = torch.where(det > 0, det, torch.ones_like(det))
        ex = torch.sqrt(torch.clamp_min(2 * t * c / dets, 0)) + 1e-3
        ey = torch.sqrt(torch.clamp_min(2 * t * a / dets, 0)) + 1e-3
        mx, my = means2d[:, 0], means2d[:, 1]
        x0 = torch.ceil(mx - ex - 0.5).clamp_min(0)
        x1 = torch.floor(mx + ex - 0.5).clamp_max(width - 1)
        y0 = torch.ceil(my - ey - 0.5).clamp_min(0)
        y1 = torch.floor(my + ey - 0.5).clamp_max(height - 1)
        ok &= (x1 >= x0) & (y1 >= y0)
        tw, th = math.ceil(width / TILE), math.ceil(height / TILE)
        tx0, tx1 = (x0 // TILE).long(), (x1 // TILE).long()
        ty0, ty1 = (y0 // TILE).long(), (y1 // TILE).long()
        nx, ny = (tx1 - tx0 + 1).clamp_min(0), (ty1 - ty0 + 1).clamp_min(0)
        cnt = torch.where(ok, nx * ny, torch.zeros_like(nx))
        gid = torch.repeat_interleave(torch.arange(len(cnt)), cnt)
        first = torch.cumsum(cnt, 0) - cnt
        local = torch.arange(len(gid)) - first[gid]
        tile = (ty0[gid] + local // nx[gid]) * tw + tx0[gid] + local % nx[gid]
        rank = torch.empty_like(depths, dtype=torch.long)
        rank[torch.sort(depths, stable=True).indices] = torch.arange(len(depths))
        key = tile * len(depths) + rank[gid]
        order = torch.argsort(key)
        tile, gid = tile[order], gid[order]
        per = torch.bincount(tile, minlength=tw * th)
        kmax = int(per.max()) if len(per) else 0
        start = torch.cumsum(per, 0) - per
        slot = torch.arange(len(tile)) - start[tile]
        lists = torch.full((tw * th, max(kmax, 1)), -1, dtype=torch.long)
        lists[tile, slot] = gid
    return lists, torch.tensor([tw, th])


def _chunk(lists: torch.Tensor, pix: torch.Tensor, means2d: torch.Tensor, conics: torch.Tensor,
           opac: torch.Tensor, colors: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    valid = lists >= 0
    ids = lists.clamp_min(0)
    m = means2d[ids]  # (c, K, 2)
    q = conics[ids]
    dx = m[:, :, None, 0] - pix[:, None, :, 0]  # (c, K, P)
    dy = m[:, :, None, 1] - pix[:, None, :, 1]
    sigma = 0.5 * (q[..., 0, None] * dx * dx + q[..., 2, None] * dy * dy) + q[..., 1, None] * dx * dy
    alpha = torch.clamp(opac[ids][..., None] * torch.exp(-sigma), max=ALPHA_MAX)
    use = valid[..., None] & (sigma >= 0) & (alpha >= ALPHA_MIN)
    alpha = torch.where(use, alpha, torch.zeros_like(alpha))
    with torch.no_grad():
        keep = torch.cumprod(1 - alpha, dim=1) >= T_MIN
    alpha = alpha * keep
    trans = torch.cumprod(1 - alpha, dim=1)
    t_excl = torch.cat([torch.ones_like(trans[:, :1]), trans[:, :-1]], dim=1)
    w = alpha * t_excl
    col = torch.einsum("ckp,ckd->cpd", w, colors[ids])
    return col, trans[:, -1]


def rasterize_2d(means2d: torch.Tensor, conics: torch.Tensor, opacities: torch.Tensor, colors: torch.Tensor,
                 depths: torch.Tensor, bg: torch.Tensor, width: int, height: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Same contract as :func:`server.splat.cpu.rasterize_2d`."""
    if means2d.shape[0] == 0:
        img = bg.reshape(1, 1, -1).expand(height, width, -1) + 0 * colors.sum()
        return img.contiguous(), torch.zeros(height, width, dtype=colors.dtype)
    lists, (tw, th) = _bin(means2d, conics, opacities, depths, width, height)
    tw, th = int(tw), int(th)
    dt = colors.dtype
    ly, lx = torch.meshgrid(torch.arange(TILE), torch.arange(TILE), indexing="ij")
    tyy, txx = torch.meshgrid(torch.arange(th), torch.arange(tw), indexing="ij")
    px = (txx.reshape(-1, 1) * TILE + lx.reshape(1, -1)).to(dt) + 0.5
    py = (tyy.reshape(-1, 1) * TILE + ly.reshape(1, -1)).to(dt) + 0.5
    pix = torch.stack([px, py], -1)  # (ntiles, P, 2); pixels past the image edge are cropped below
    step = max(1, CHUNK_ELEMS // (lists.shape[1] * TILE * TILE))
    cols, trans = [], []
    for s in range(0, lists.shape[0], step):
        args = (lists[s:s + step], pix[s:s + step], means2d, conics, opacities, colors)
        if torch.is_grad_enabled() and any(t.requires_grad for t in (means2d, conics, opacities, colors)):
            col, tr = checkpoint(_chunk, *args, use_reentrant=False)
        else:
            col, tr = _chunk(*args)
        cols.append(col)
        trans.append(tr)
    col = torch.cat(cols) + torch.cat(trans)[..., None] * bg
    tr = torch.cat(trans)
    img = col.reshape(th, tw, TILE, TILE, -1).permute(0, 2, 1, 3, 4).reshape(th * TILE, tw * TILE, -1)
    tmap = tr.reshape(th, tw, TILE, TILE).permute(0, 2, 1, 3).reshape(th * TILE, tw * TILE)
    return img[:height, :width].contiguous(), 1 - tmap[:height, :width]
