"""Fast CPU backend: tile-based compositing of projected 2D Gaussians, forward and backward, in numba.

The image is cut into 8x8 tiles. Each Gaussian is binned into the tiles its *exact* footprint touches: the box of
the ellipse ``sigma <= ln(255 o)`` (outside it ``alpha < 1/255`` and the Gaussian is skipped anyway), so the result
equals dense per-pixel compositing (:mod:`server.splat.reference`). Tiles are the parallel unit (``numba.prange``);
inside a tile Gaussians are visited front to back and only the rows of their box are touched, as one flat branch-
free loop over those rows' pixels that LLVM turns into SIMD code (``exp`` is a polynomial, :func:`_exp_neg`, since
a libm call would stop the vectoriser). A tile's per-pixel state lives in one array (planes at constant offsets, so
LLVM proves they do not alias and drops its run-time alias checks), every lane value is in the kernel's dtype (an
int64 counter or index would halve the vector width), and the loop index is unsigned (numba's negative-index
wraparound would stop the vectoriser). This replaced 16x16 tiles with a 16-lane loop per row and rows skipped by a
per-row float64 ellipse test, whose scalar work cost more than the 13 % of rows it skipped on a castle view
(``benchmarks/splat.py --train --phases`` prints the kernels' milliseconds per iteration beside the previous
revision's). The backward pass walks each tile back to front, recovering the transmittance by division (as 3DGS
does), writes one gradient column per (tile, Gaussian) instance, and a pass parallel over the nine gradient
components sums the columns per Gaussian. Memory is linear in the number of instances (about the Gaussian count
times the tiles each covers). The kernels are compiled for float32 and float64 alike; tests run them in float64
against the reference.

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

TILE = 8
_ALPHA_MIN = 1.0 / 255.0
_ALPHA_MAX = 0.99
_T_MIN = 1e-4


def set_threads(n: int | None = None) -> int:
    """Threads for the numba kernels (default: the cores torch uses); returns the number set."""
    n = n or torch.get_num_threads() or os.cpu_count() or 1
    n = max(1, min(int(n), nb.config.NUMBA_NUM_THREADS))
    nb.set_num_threads(n)
    return n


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


@nb.njit(cache=True)
def _depth_order(bits):
    """Stable ascending order of floats given as their unsigned bit patterns (``uint32`` or ``uint64``): an LSD
    radix sort, 8 bits a pass, of the order-preserving keys (sign bit flipped; all bits flipped if negative)."""
    n = bits.shape[0]
    nbits = bits.itemsize * 8
    top = bits.dtype.type(1) << bits.dtype.type(nbits - 1)
    keys = np.empty_like(bits)
    for i in range(n):
        b = bits[i]
        keys[i] = ~b if b & top else b | top
    idx = np.arange(n)
    tmp = np.empty(n, np.int64)
    cnt = np.empty(257, np.int64)
    for p in range(nbits // 8):
        sh = bits.dtype.type(8 * p)
        cnt[:] = 0
        for i in range(n):
            cnt[((keys[idx[i]] >> sh) & bits.dtype.type(255)) + 1] += 1
        for d in range(256):
            cnt[d + 1] += cnt[d]
        for i in range(n):
            j = idx[i]
            d = (keys[j] >> sh) & bits.dtype.type(255)
            tmp[cnt[d]] = j
            cnt[d] += 1
        idx, tmp = tmp, idx
    return idx


def depth_order(depths: np.ndarray) -> np.ndarray:
    """``np.argsort(depths, kind="stable")`` (the compositing order), by radix sort (a comparison sort took
    2-6 ms of a 512 px castle view's 27k visible Gaussians)."""
    return _depth_order(depths.view(np.uint32 if depths.dtype.itemsize == 4 else np.uint64))


_F32 = np.float32
_U = nb.types.uint64  # an unsigned loop index: numba adds no negative-index wraparound, which stops SIMD


@nb.njit(cache=True, inline="always", fastmath=True)
def _exp_neg(s, one):
    """``exp(-s)`` for ``0 <= s <= 6`` without a libm call, so the pixel loops vectorise: ``exp(-s/8)^8`` with a
    degree-9 Taylor polynomial (relative error below 2e-7 on that range; the same function in both passes)."""
    u = s * (one * _F32(0.125))
    q = one * _F32(1.0 / 362880.0)
    q = one * _F32(1.0 / 40320.0) - u * q
    q = one * _F32(1.0 / 5040.0) - u * q
    q = one * _F32(1.0 / 720.0) - u * q
    q = one * _F32(1.0 / 120.0) - u * q
    q = one * _F32(1.0 / 24.0) - u * q
    q = one * _F32(1.0 / 6.0) - u * q
    q = one * _F32(0.5) - u * q
    q = one - u * q
    q = one - u * q
    q = q * q
    q = q * q
    return q * q


@nb.njit(cache=True, inline="always", fastmath=True)
def _blend(sigma, tp, o, lo, zero, one, amax, tmin, smax):
    """One pixel's compositing step of a Gaussian (the INRIA rules, shared by :func:`_forward` and
    :func:`_weights`): ``(weight alpha T, the pixel's new T, whether it contributes, whether it stops here)``; a
    stopped pixel's T is kept negative, its magnitude unchanged."""
    al = min(amax, o * _exp_neg(min(max(sigma, zero), smax), one))
    nt = tp * (one - al)
    live = (sigma <= lo) & (tp > zero)
    use = live & (nt >= tmin)
    stop = live & (nt < tmin)
    return (al * tp if use else zero), (nt if use else (-tp if stop else tp)), use, stop


@nb.njit(parallel=True, cache=True, fastmath=True)
def _forward(means2d, conics, opac, logo, colors, bg, box, inst, starts, width, height, img, tfinal, last):
    """Front to back per tile; a Gaussian's rows of the tile are one flat branch-free lane loop (SIMD)."""
    tw = (width + TILE - 1) // TILE
    th = (height + TILE - 1) // TILE
    dt = colors.dtype
    for t in nb.prange(tw * th):
        px0 = (t % tw) * TILE
        py0 = (t // tw) * TILE
        zero = colors[0, 0] * _F32(0.0)  # the kernel dtype (an int literal would promote float32 to float64)
        one, half = zero + _F32(1.0), zero + _F32(0.5)
        amax, tmin, smax = zero + _F32(_ALPHA_MAX), zero + _F32(_T_MIN), zero + _F32(6.0)
        # the tile's per-pixel state in one array, pixel i = ly * TILE + lx (planes at constant offsets: the
        # compiler sees they do not alias and vectorises the lane loop without run-time checks): T (negative once
        # the pixel has stopped, its magnitude kept), the colour so far (3), 1 + the last contributor's place in
        # the tile's list (0: none), the pixel centre x, y (in the kernel's dtype: int + float32 would promote)
        S = np.zeros((7, TILE * TILE), dt)
        for i in range(TILE * TILE):
            S[0, i] = one
            S[5, i] = px0 + i % TILE + half
            S[6, i] = py0 + i // TILE + half
        ndone = zero  # counts in the kernel dtype: an int64 lane would halve the SIMD width
        for k in range(starts[t], starts[t + 1]):
            g = inst[k]
            by0, by1 = max(box[g, 2], py0), min(box[g, 3], py0 + TILE - 1)
            mx, my = means2d[g, 0], means2d[g, 1]
            a, b, c, o = half * conics[g, 0], conics[g, 1], half * conics[g, 2], opac[g]
            cr, cg, cb = colors[g, 0], colors[g, 1], colors[g, 2]
            lo = logo[g]  # alpha >= 1/255  <=>  sigma <= ln(255 o)
            kk = zero + _F32(k - starts[t] + 1)
            nd = zero
            # the box's rows of this tile as one loop; an unsigned index, so numba adds no negative-index
            # wraparound (which stops the vectoriser), and no per-row work at all
            for i in range(_U((by0 - py0) * TILE), _U((by1 - py0 + 1) * TILE)):
                dx = mx - S[5, i]
                dy = my - S[6, i]
                sigma = (a * dx + b * dy) * dx + c * dy * dy
                wt, S[0, i], use, stop = _blend(sigma, S[0, i], o, lo, zero, one, amax, tmin, smax)
                S[1, i] += wt * cr
                S[2, i] += wt * cg
                S[3, i] += wt * cb
                S[4, i] = kk if use else S[4, i]
                nd += one if stop else zero
            ndone += nd
            if ndone >= TILE * TILE:
                break
        for ly in range(min(TILE, height - py0)):
            for lx in range(min(TILE, width - px0)):
                y, x, i = py0 + ly, px0 + lx, ly * TILE + lx
                tt = abs(S[0, i])
                img[y, x, 0] = S[1, i] + tt * bg[0]
                img[y, x, 1] = S[2, i] + tt * bg[1]
                img[y, x, 2] = S[3, i] + tt * bg[2]
                tfinal[y, x] = tt
                last[y, x] = S[4, i]


@nb.njit(parallel=True, cache=True, fastmath=True)
def _weights(means2d, conics, opac, logo, box, inst, starts, width, height, winst):
    """:func:`_forward`'s compositing without colours: ``winst[k]`` is instance ``k``'s blending weight
    ``alpha T`` summed over its tile's pixels (the same rules, so the same weights the colours get)."""
    tw = (width + TILE - 1) // TILE
    th = (height + TILE - 1) // TILE
    dt = opac.dtype
    for t in nb.prange(tw * th):
        px0 = (t % tw) * TILE
        py0 = (t // tw) * TILE
        zero = opac[0] * _F32(0.0)
        one, half = zero + _F32(1.0), zero + _F32(0.5)
        amax, tmin, smax = zero + _F32(_ALPHA_MAX), zero + _F32(_T_MIN), zero + _F32(6.0)
        S = np.zeros((3, TILE * TILE), dt)  # T (negative once stopped), the pixel centre x, y
        for i in range(TILE * TILE):
            S[0, i] = one
            S[1, i] = px0 + i % TILE + half
            S[2, i] = py0 + i // TILE + half
        ndone = zero
        for k in range(starts[t], starts[t + 1]):
            g = inst[k]
            by0, by1 = max(box[g, 2], py0), min(box[g, 3], py0 + TILE - 1)
            mx, my = means2d[g, 0], means2d[g, 1]
            a, b, c, o = half * conics[g, 0], conics[g, 1], half * conics[g, 2], opac[g]
            lo = logo[g]
            ws = zero
            nd = zero
            for i in range(_U((by0 - py0) * TILE), _U((by1 - py0 + 1) * TILE)):
                dx = mx - S[1, i]
                dy = my - S[2, i]
                sigma = (a * dx + b * dy) * dx + c * dy * dy
                wt, S[0, i], _, stop = _blend(sigma, S[0, i], o, lo, zero, one, amax, tmin, smax)
                ws += wt
                nd += one if stop else zero
            winst[k] = ws
            ndone += nd
            if ndone >= TILE * TILE:
                break


@nb.njit(parallel=True, cache=True, fastmath=True)
def _backward(means2d, conics, opac, logo, colors, bg, box, inst, starts, width, height, tfinal, last, g_img, g_alpha,
              ginst):
    """Back to front per tile (one flat lane loop per Gaussian as in :func:`_forward`); writes
    ``ginst[:, k] = (d mx, d my, d a, d b, d c, d o, d r, d g, d b)`` for every instance ``k`` (zeros where the
    tile's pixels stopped before it)."""
    tw = (width + TILE - 1) // TILE
    th = (height + TILE - 1) // TILE
    dt = colors.dtype
    for t in nb.prange(tw * th):
        px0 = (t % tw) * TILE
        py0 = (t // tw) * TILE
        zero = colors[0, 0] * _F32(0.0)  # the kernel dtype (an int literal would promote float32 to float64)
        one, half = zero + _F32(1.0), zero + _F32(0.5)
        amax, smax = zero + _F32(_ALPHA_MAX), zero + _F32(6.0)
        # the tile's per-pixel state in one array, pixel i = ly * TILE + lx (planes at constant offsets, so the
        # compiler sees that they do not alias): T, the colour behind (3), d loss / d colour (3), d loss / d
        # alpha_out * T_final, the place of the last contributor, the pixel centre x, y
        S = np.zeros((11, TILE * TILE), dt)
        for i in range(TILE * TILE):
            S[9, i] = px0 + i % TILE + half
            S[10, i] = py0 + i // TILE + half
        nmax = 0
        for ly in range(min(TILE, height - py0)):
            for lx in range(min(TILE, width - px0)):
                y, x, i = py0 + ly, px0 + lx, ly * TILE + lx
                S[0, i] = tfinal[y, x]
                S[1, i], S[2, i], S[3, i] = bg[0], bg[1], bg[2]
                S[4, i], S[5, i], S[6, i] = g_img[y, x, 0], g_img[y, x, 1], g_img[y, x, 2]
                S[7, i] = g_alpha[y, x] * tfinal[y, x]
                S[8, i] = last[y, x]
                nmax = max(nmax, int(last[y, x]))
        for k in range(starts[t] + nmax, starts[t + 1]):  # behind every pixel's last contributor: no gradient
            for j in range(9):
                ginst[j, k] = zero
        for k in range(starts[t] + nmax - 1, starts[t] - 1, -1):
            g = inst[k]
            kf = zero + _F32(k - starts[t])
            by0, by1 = max(box[g, 2], py0), min(box[g, 3], py0 + TILE - 1)
            mx, my = means2d[g, 0], means2d[g, 1]
            a, b, c, o = conics[g, 0], conics[g, 1], conics[g, 2], opac[g]
            ha, hc = half * a, half * c
            cr, cg, cb = colors[g, 0], colors[g, 1], colors[g, 2]
            lo = logo[g]
            sdx = sdy = sxx = sxy = syy = go = dr = dg = db = zero
            for i in range(_U((by0 - py0) * TILE), _U((by1 - py0 + 1) * TILE)):  # unsigned: see _forward
                dx = mx - S[9, i]
                dy = my - S[10, i]
                sigma = (ha * dx + b * dy) * dx + hc * dy * dy
                act = (sigma <= lo) & (kf < S[8, i])
                G = _exp_neg(min(max(sigma, zero), smax), one)
                al_raw = o * G
                al = min(amax, al_raw)
                inv = one / (one - al)
                tp = S[0, i] * inv
                w = al * tp
                rr, rg, rb = S[1, i], S[2, i], S[3, i]
                gr, gg, gb = S[4, i], S[5, i], S[6, i]
                dal = tp * ((cr - rr) * gr + (cg - rg) * gg + (cb - rb) * gb) + S[7, i] * inv
                dr += w * gr if act else zero
                dg += w * gg if act else zero
                db += w * gb if act else zero
                S[1, i] = al * cr + (one - al) * rr if act else rr
                S[2, i] = al * cg + (one - al) * rg if act else rg
                S[3, i] = al * cb + (one - al) * rb if act else rb
                S[0, i] = tp if act else S[0, i]
                shp = act & (al_raw <= amax)
                go += G * dal if shp else zero
                dsig = -al * dal if shp else zero
                sdx += dsig * dx
                sdy += dsig * dy
                sxx += dsig * dx * dx
                sxy += dsig * dx * dy
                syy += dsig * dy * dy
            ginst[0, k] = a * sdx + b * sdy
            ginst[1, k] = b * sdx + c * sdy
            ginst[2, k] = half * sxx
            ginst[3, k] = sxy
            ginst[4, k] = half * syy
            ginst[5, k] = go
            ginst[6, k] = dr
            ginst[7, k] = dg
            ginst[8, k] = db


@nb.njit(parallel=True, cache=True)
def _scatter(inst, ginst, out):
    """``out[j, g] += ginst[j, k]`` over the instances ``k`` of Gaussian ``g = inst[k]``: one gradient column per
    thread (no two threads write the same element)."""
    for j in nb.prange(ginst.shape[0]):
        o, src = out[j], ginst[j]
        for k in range(inst.shape[0]):
            o[inst[k]] += src[k]


def _logo(opac: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore"):
        return np.log(255 * np.maximum(opac, 0)).astype(opac.dtype)


def forward_np(means2d: np.ndarray, conics: np.ndarray, opac: np.ndarray, colors: np.ndarray,
               depths: np.ndarray, bg: np.ndarray, width: int, height: int) -> tuple:
    """Forward pass on numpy arrays (RGB); returns ``(image, alpha, state)``, state feeding :func:`backward_np`."""
    dt = colors.dtype
    order = depth_order(depths)
    box, inst, starts = _bin(means2d, conics, opac, order, width, height, TILE)
    img = np.empty((height, width, 3), dt)
    tfinal = np.empty((height, width), dt)
    last = np.empty((height, width), dt)
    _forward(means2d, conics, opac, _logo(opac), colors, bg, box, inst, starts, width, height, img, tfinal, last)
    return img, 1 - tfinal, (box, inst, starts, tfinal, last)


def backward_np(means2d: np.ndarray, conics: np.ndarray, opac: np.ndarray, colors: np.ndarray, bg: np.ndarray,
                width: int, height: int, state: tuple, g_img: np.ndarray, g_alpha: np.ndarray) -> np.ndarray:
    """Gradients ``(N, 9)``: means2d (2), conics (3), opacity (1), colours (3)."""
    box, inst, starts, tfinal, last = state
    ginst = np.empty((9, inst.shape[0]), colors.dtype)  # every instance's column written by the kernel
    _backward(means2d, conics, opac, _logo(opac), colors, bg, box, inst, starts, width, height, tfinal, last, g_img,
              g_alpha, ginst)
    out = np.zeros((9, means2d.shape[0]), colors.dtype)
    _scatter(inst, ginst, out)
    return out.T


def blend_weights(means2d: np.ndarray, conics: np.ndarray, opac: np.ndarray, depths: np.ndarray, width: int,
                  height: int) -> np.ndarray:
    """Each projected Gaussian's blending weight ``alpha T`` summed over the image's pixels, forward only (what
    :func:`server.splat.train.contributions` gets from the gradient route on any backend, in about a third of
    the time)."""
    if means2d.shape[0] == 0:
        return np.zeros(0, opac.dtype)
    box, inst, starts = _bin(means2d, conics, opac, depth_order(depths), width, height, TILE)
    winst = np.zeros((1, inst.shape[0]), opac.dtype)  # a tile that stops early leaves its later instances at 0
    _weights(means2d, conics, opac, _logo(opac), box, inst, starts, width, height, winst[0])
    out = np.zeros((1, means2d.shape[0]), opac.dtype)
    _scatter(inst, winst, out)
    return out[0]


def _view(t: torch.Tensor, dtype: np.dtype) -> np.ndarray:
    """``t`` as a numpy array of ``dtype``, its strides kept (a copy only to change the dtype)."""
    a = t.detach().cpu().numpy()
    return a if a.dtype == dtype else a.astype(dtype)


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
        # the incoming gradients made C-contiguous (the loss's is a channel-last view of planar storage): one
        # specialisation of the kernel, the one warm_up compiles. With both layouts a run that compiled the strided
        # one mid-training and a run that loaded it from numba's cache ended at different PSNRs (castle: 24.27
        # against 24.02 dB) and the first paid the compile inside its timed training (README, "Numba's cache")
        gi = np.zeros((height, width, colors.shape[1]), dt) if g_img is None else \
            np.ascontiguousarray(_view(g_img, dt))
        ga = np.zeros((height, width), dt) if g_alpha is None else np.ascontiguousarray(_view(g_alpha, dt))
        g = backward_np(means2d, conics, opac, colors, bg, width, height, ctx.state, gi, ga)
        g = torch.from_numpy(g)
        gbg = None
        if ctx.nbg:
            tf = torch.from_numpy(ctx.state[3])
            gbg = (torch.from_numpy(gi) * tf[..., None]).sum((0, 1))
        return g[:, 0:2], g[:, 2:5], g[:, 5], g[:, 6:], None, gbg, None, None


def kernel_for(channels: int) -> str:
    """The backend that composites ``channels`` colour channels: the kernels are written for RGB, other channel
    counts go to the plain torch implementation (callers report this name, not "cpu")."""
    return "cpu" if channels == 3 else "torch"


def rasterize_2d(means2d: torch.Tensor, conics: torch.Tensor, opacities: torch.Tensor, colors: torch.Tensor,
                 depths: torch.Tensor, bg: torch.Tensor, width: int, height: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Composite projected Gaussians: ``(H, W, C)`` image and ``(H, W)`` alpha, differentiable; channel counts
    other than 3 run in torch (:func:`kernel_for`)."""
    if kernel_for(colors.shape[1]) != "cpu":
        from server.splat.torch_backend import rasterize_2d as torch_rasterize_2d

        return torch_rasterize_2d(means2d, conics, opacities, colors, depths, bg, width, height)
    if means2d.shape[0] == 0:
        img = bg.reshape(1, 1, -1).expand(height, width, -1) + 0 * colors.sum()
        return img.contiguous(), torch.zeros(height, width, dtype=colors.dtype)
    return _Rasterize2D.apply(means2d, conics, opacities, colors, depths, bg, width, height)


def warm_up(dtypes: tuple[torch.dtype, ...] = (torch.float32,)) -> float:
    """Compile the CPU backend's kernels (projection, compositing and the loss, forward and backward, and the pruning
    pass's blending weights) for ``dtypes`` with one tiny render, or load them from numba's on-disk cache (every
    kernel is ``cache=True``: compiled once per checkout, in ``__pycache__``); returns the seconds it took.
    ``make setup`` runs it, so that a fresh checkout's first training step does not compile
    (``benchmarks/numba_cache.py`` measures both)."""
    import time

    from server.splat.rasterize import prepare, rasterize
    from server.splat.train import photometric_loss

    t0 = time.perf_counter()
    for dt in dtypes:
        g = torch.Generator().manual_seed(0)
        n = 8
        means = ((torch.rand(n, 3, generator=g) - 0.5) + torch.tensor([0.0, 0.0, 3.0])).to(dt).requires_grad_()
        params = [means] + [t.to(dt).requires_grad_() for t in (torch.randn(n, 4, generator=g),
                                                                torch.full((n, 3), 0.1), torch.full((n,), 0.5),
                                                                torch.rand(n, 3, generator=g))]
        K = torch.tensor([[20.0, 0, 16], [0, 20.0, 16], [0, 0, 1]], dtype=dt)
        r = rasterize(*params, torch.eye(4, dtype=dt), K, 32, 32, backend="cpu")
        (photometric_loss(r.image, torch.zeros_like(r.image)) + r.alpha.sum()).backward()
        with torch.no_grad():  # the pruning pass's kernel (server.splat.train.contributions)
            p = prepare(*(t.detach() for t in params), torch.eye(4, dtype=dt), K, 32, 32, fused=True)
        blend_weights(*(t.numpy() for t in (p.means2d, p.conics, p.opacities, p.depths)), 32, 32)
    return time.perf_counter() - t0
