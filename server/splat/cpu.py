"""Fast CPU backend: tile-based compositing of projected 2D Gaussians, forward and backward, in numba.

The image is cut into 16x16 tiles. Each Gaussian is binned into the tiles its *exact* footprint touches:
the box of the ellipse ``sigma <= ln(255 o)`` (outside it ``alpha < 1/255`` and the Gaussian is skipped
anyway), so the result equals dense per-pixel compositing (:mod:`server.splat.reference`). Tiles are the
parallel unit (``numba.prange``); inside a tile Gaussians are visited front to back and only the pixels of
their box are touched. The backward pass walks each tile back to front, recovering the transmittance by
division (as 3DGS does), writes one gradient row per (tile, Gaussian) instance, and a serial pass sums the
rows per Gaussian. Memory is linear in the number of instances (about the Gaussian count times the tiles
each covers). The kernels are compiled for float32 and float64 alike; tests run them in float64 against
the reference.

Derivatives: ``dC/dc_i = alpha_i T_i``, ``dC/dalpha_i = T_i (c_i - R_i)`` with ``R_i`` the colour behind
``i`` (background included) normalised by ``T_{i+1}``, ``d(1 - T_N)/dalpha_i = T_N / (1 - alpha_i)``; where
``alpha`` is clamped at 0.99 the gradient with respect to opacity and shape is zero (the exact derivative).
"""

from __future__ import annotations

import math
import os

import numba as nb
import numpy as np
import torch

TILE = 16
_ALPHA_MIN = 1.0 / 255.0
_ALPHA_MAX = 0.99
_T_MIN = 1e-4


def set_threads(n: int | None = None) -> int:
    """Threads for the numba kernels (default: the cores torch uses); returns the number set."""
    n = n or torch.get_num_threads() or os.cpu_count() or 1
    n = max(1, min(int(n), nb.config.NUMBA_NUM_THREADS))
    nb.set_num_threads(n)
    return n


EXP_STEP = 64
EXP_TABLE = np.exp(-np.arange(6 * EXP_STEP + 2) / EXP_STEP)


@nb.njit(cache=True, inline="always")
def _exp_neg(etab, sigma):
    """``exp(-sigma)`` for ``0 <= sigma <= 6``: table at 1/64 steps times a 4th-order Taylor term (relative
    error < 1e-11), several times faster than libm's exp in these loops."""
    u = sigma * EXP_STEP
    k = int(u)
    r = (u - k) * (etab[0] / EXP_STEP)
    one = etab[0]
    return etab[k] * (one - r * (one - r * (one / 2 - r * (one / 6 - r * (one / 24)))))


@nb.njit(cache=True)
def _bin(means2d, conics, opac, order, width, height, tile):
    """Pixel boxes per Gaussian and the per-tile lists of Gaussian ids in ``order`` (front to back)."""
    n = means2d.shape[0]
    tw = (width + tile - 1) // tile
    th = (height + tile - 1) // tile
    box = np.zeros((n, 4), np.int32)  # x0, x1, y0, y1 inclusive; x1 < x0 when empty
    box[:, 1] = -1
    counts = np.zeros(tw * th + 1, np.int64)
    for k in range(order.shape[0]):
        g = order[k]
        o = opac[g]
        if not (o >= _ALPHA_MIN):
            continue
        a, b, c = conics[g, 0], conics[g, 1], conics[g, 2]
        det = a * c - b * b
        if not (det > 0):
            continue
        t = math.log(255.0 * o)
        ex = math.sqrt(2.0 * t * c / det) + 1e-3
        ey = math.sqrt(2.0 * t * a / det) + 1e-3
        mx, my = means2d[g, 0], means2d[g, 1]
        fx0, fx1 = mx - ex - 0.5, mx + ex - 0.5
        fy0, fy1 = my - ey - 0.5, my + ey - 0.5
        if not (fx1 >= 0 and fy1 >= 0 and fx0 <= width - 1 and fy0 <= height - 1):
            continue
        x0 = max(0, int(math.ceil(fx0)))
        x1 = min(width - 1, int(math.floor(fx1)))
        y0 = max(0, int(math.ceil(fy0)))
        y1 = min(height - 1, int(math.floor(fy1)))
        if x1 < x0 or y1 < y0:
            continue
        box[g, 0], box[g, 1], box[g, 2], box[g, 3] = x0, x1, y0, y1
        for ty in range(y0 // tile, y1 // tile + 1):
            for tx in range(x0 // tile, x1 // tile + 1):
                counts[ty * tw + tx + 1] += 1
    starts = np.cumsum(counts)
    ptr = starts[:-1].copy()
    inst = np.empty(starts[-1], np.int64)
    for k in range(order.shape[0]):
        g = order[k]
        if box[g, 1] < box[g, 0]:
            continue
        for ty in range(box[g, 2] // tile, box[g, 3] // tile + 1):
            for tx in range(box[g, 0] // tile, box[g, 1] // tile + 1):
                t = ty * tw + tx
                inst[ptr[t]] = g
                ptr[t] += 1
    return box, inst, starts


@nb.njit(parallel=True, cache=True)
def _forward(etab, means2d, conics, opac, colors, bg, box, inst, starts, width, height, tile, img, tfinal, last):
    tw = (width + tile - 1) // tile
    th = (height + tile - 1) // tile
    nch = colors.shape[1]
    for t in nb.prange(tw * th):
        px0 = (t % tw) * tile
        py0 = (t // tw) * tile
        px1 = min(px0 + tile, width)
        py1 = min(py0 + tile, height)
        w = px1 - px0
        npx = w * (py1 - py0)
        T = np.ones(npx, colors.dtype)
        acc = np.zeros((npx, nch), colors.dtype)
        lastk = np.zeros(npx, np.int64)
        done = np.zeros(npx, np.bool_)
        ndone = 0
        zero = colors[0, 0] * 0
        half, one = zero + np.float32(0.5), zero + np.float32(1.0)
        amax, tmin = zero + np.float32(_ALPHA_MAX), zero + np.float32(_T_MIN)
        for k in range(starts[t], starts[t + 1]):
            g = inst[k]
            bx0, bx1 = max(box[g, 0], px0), min(box[g, 1], px1 - 1)
            by0, by1 = max(box[g, 2], py0), min(box[g, 3], py1 - 1)
            mx, my = means2d[g, 0] - half, means2d[g, 1] - half
            a, b, c, o = half * conics[g, 0], conics[g, 1], half * conics[g, 2], opac[g]
            lo = math.log(o * 255)  # alpha >= 1/255  <=>  sigma <= lo
            for y in range(by0, by1 + 1):
                dy = my - y
                cy2 = c * dy * dy
                bdy = b * dy
                for x in range(bx0, bx1 + 1):
                    p = (y - py0) * w + (x - px0)
                    if done[p]:
                        continue
                    dx = mx - x
                    sigma = (a * dx + bdy) * dx + cy2
                    if sigma > lo or sigma < zero:
                        continue
                    al = min(amax, o * _exp_neg(etab, sigma))
                    nt = T[p] * (one - al)
                    if nt < tmin:
                        done[p] = True
                        ndone += 1
                        continue
                    wt = al * T[p]
                    for ch in range(nch):
                        acc[p, ch] += wt * colors[g, ch]
                    T[p] = nt
                    lastk[p] = k + 1
            if ndone == npx:
                break
        for y in range(py0, py1):
            for x in range(px0, px1):
                p = (y - py0) * w + (x - px0)
                for ch in range(nch):
                    img[y, x, ch] = acc[p, ch] + T[p] * bg[ch]
                tfinal[y, x] = T[p]
                last[y, x] = lastk[p]


@nb.njit(parallel=True, cache=True)
def _backward(etab, means2d, conics, opac, colors, bg, box, inst, starts, width, height, tile, tfinal, last,
              g_img, g_alpha, ginst):
    """Per-instance gradients ``ginst[k] = (d mx, d my, d a, d b, d c, d o, d colour...)``."""
    tw = (width + tile - 1) // tile
    th = (height + tile - 1) // tile
    nch = colors.shape[1]
    for t in nb.prange(tw * th):
        px0 = (t % tw) * tile
        py0 = (t // tw) * tile
        px1 = min(px0 + tile, width)
        py1 = min(py0 + tile, height)
        w = px1 - px0
        npx = w * (py1 - py0)
        T = np.empty(npx, colors.dtype)
        R = np.empty((npx, nch), colors.dtype)
        lastk = np.empty(npx, np.int64)
        kmax = starts[t]
        for y in range(py0, py1):
            for x in range(px0, px1):
                p = (y - py0) * w + (x - px0)
                T[p] = tfinal[y, x]
                lastk[p] = last[y, x]
                kmax = max(kmax, last[y, x])
                for ch in range(nch):
                    R[p, ch] = bg[ch]
        gc_ = np.zeros(nch, colors.dtype)
        zero = colors[0, 0] * 0
        half, amax = zero + np.float32(0.5), zero + np.float32(_ALPHA_MAX)
        for k in range(kmax - 1, starts[t] - 1, -1):
            g = inst[k]
            bx0, bx1 = max(box[g, 0], px0), min(box[g, 1], px1 - 1)
            by0, by1 = max(box[g, 2], py0), min(box[g, 3], py1 - 1)
            mx, my = means2d[g, 0] - half, means2d[g, 1] - half
            a, b, c, o = conics[g, 0], conics[g, 1], conics[g, 2], opac[g]
            ha, hc = half * a, half * c
            lo = math.log(o * 255)
            gmx = gmy = ga = gb = gcc = go = zero
            for ch in range(nch):
                gc_[ch] = 0.0
            for y in range(by0, by1 + 1):
                dy = my - y
                cy2 = hc * dy * dy
                bdy = b * dy
                for x in range(bx0, bx1 + 1):
                    p = (y - py0) * w + (x - px0)
                    if k >= lastk[p]:
                        continue
                    dx = mx - x
                    sigma = (ha * dx + bdy) * dx + cy2
                    if sigma > lo or sigma < zero:
                        continue
                    G = _exp_neg(etab, sigma)
                    al_raw = o * G
                    al = min(amax, al_raw)
                    Tp = T[p] / (1 - al)
                    dal = g_alpha[y, x] * tfinal[y, x] / (1 - al)
                    for ch in range(nch):
                        gpix = g_img[y, x, ch]
                        gc_[ch] += al * Tp * gpix
                        dal += Tp * (colors[g, ch] - R[p, ch]) * gpix
                        R[p, ch] = al * colors[g, ch] + (1 - al) * R[p, ch]
                    T[p] = Tp
                    if al_raw > amax:
                        continue
                    go += G * dal
                    dsig = -al * dal
                    gmx += dsig * (a * dx + b * dy)
                    gmy += dsig * (b * dx + c * dy)
                    ga += dsig * 0.5 * dx * dx
                    gb += dsig * dx * dy
                    gcc += dsig * 0.5 * dy * dy
            ginst[k, 0] = gmx
            ginst[k, 1] = gmy
            ginst[k, 2] = ga
            ginst[k, 3] = gb
            ginst[k, 4] = gcc
            ginst[k, 5] = go
            for ch in range(nch):
                ginst[k, 6 + ch] = gc_[ch]


@nb.njit(cache=True)
def _scatter(inst, ginst, out):
    for k in range(inst.shape[0]):
        g = inst[k]
        for j in range(ginst.shape[1]):
            out[g, j] += ginst[k, j]


def forward_np(means2d: np.ndarray, conics: np.ndarray, opac: np.ndarray, colors: np.ndarray,
               depths: np.ndarray, bg: np.ndarray, width: int, height: int, tile: int = TILE) -> tuple:
    """Forward pass on numpy arrays; returns ``(image, alpha, state)`` where state feeds :func:`backward_np`."""
    dt = colors.dtype
    order = np.argsort(depths, kind="stable")
    box, inst, starts = _bin(means2d, conics, opac, order, width, height, tile)
    img = np.empty((height, width, colors.shape[1]), dt)
    tfinal = np.empty((height, width), dt)
    last = np.empty((height, width), np.int64)
    _forward(EXP_TABLE.astype(dt), means2d, conics, opac, colors, bg, box, inst, starts, width, height, tile, img, tfinal, last)
    return img, 1 - tfinal, (box, inst, starts, tfinal, last)


def backward_np(means2d: np.ndarray, conics: np.ndarray, opac: np.ndarray, colors: np.ndarray, bg: np.ndarray,
                width: int, height: int, state: tuple, g_img: np.ndarray, g_alpha: np.ndarray,
                tile: int = TILE) -> np.ndarray:
    """Gradients ``(N, 6 + C)``: means2d (2), conics (3), opacity (1), colours (C)."""
    box, inst, starts, tfinal, last = state
    ginst = np.zeros((inst.shape[0], 6 + colors.shape[1]), colors.dtype)
    _backward(EXP_TABLE.astype(colors.dtype), means2d, conics, opac, colors, bg, box, inst, starts, width, height, tile, tfinal, last,
              g_img, g_alpha, ginst)
    out = np.zeros((means2d.shape[0], ginst.shape[1]), colors.dtype)
    _scatter(inst, ginst, out)
    return out


def _np(t: torch.Tensor, dtype: torch.dtype) -> np.ndarray:
    return np.ascontiguousarray(t.detach().to(dtype).cpu().numpy())


class _Rasterize2D(torch.autograd.Function):
    @staticmethod
    def forward(ctx, means2d, conics, opac, colors, depths, bg, width, height):  # noqa: ANN001
        dt = colors.dtype
        arrs = [_np(t, dt) for t in (means2d, conics, opac, colors, bg)]
        img, alpha, state = forward_np(*arrs[:4], _np(depths, dt), arrs[4], width, height)
        ctx.arrs, ctx.state, ctx.size = arrs, state, (width, height)
        ctx.nbg = bg.requires_grad
        return torch.from_numpy(img), torch.from_numpy(alpha)

    @staticmethod
    def backward(ctx, g_img, g_alpha):  # noqa: ANN001
        means2d, conics, opac, colors, bg = ctx.arrs
        width, height = ctx.size
        dt = colors.dtype
        gi = np.zeros((height, width, colors.shape[1]), dt) if g_img is None else _np(g_img, g_img.dtype).astype(dt)
        ga = np.zeros((height, width), dt) if g_alpha is None else _np(g_alpha, g_alpha.dtype).astype(dt)
        g = backward_np(means2d, conics, opac, colors, bg, width, height, ctx.state, gi, ga)
        g = torch.from_numpy(g)
        gbg = None
        if ctx.nbg:
            tf = torch.from_numpy(ctx.state[3])
            gbg = (torch.from_numpy(gi) * tf[..., None]).sum((0, 1))
        return g[:, 0:2], g[:, 2:5], g[:, 5], g[:, 6:], None, gbg, None, None


def rasterize_2d(means2d: torch.Tensor, conics: torch.Tensor, opacities: torch.Tensor, colors: torch.Tensor,
                 depths: torch.Tensor, bg: torch.Tensor, width: int, height: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Composite projected Gaussians: ``(H, W, C)`` image and ``(H, W)`` alpha, differentiable."""
    if means2d.shape[0] == 0:
        img = bg.reshape(1, 1, -1).expand(height, width, -1) + 0 * colors.sum()
        return img.contiguous(), torch.zeros(height, width, dtype=colors.dtype)
    return _Rasterize2D.apply(means2d, conics, opacities, colors, depths, bg, width, height)
