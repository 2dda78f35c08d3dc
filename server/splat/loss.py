"""The 3DGS photometric loss ``(1 - lambda) L1 + lambda (1 - SSIM)`` with its gradient by hand, in numba.

SSIM as :func:`server.splat.train.ssim_torch` computes it (the reference, torch ops and autograd): an 11-tap
Gaussian window (sigma 1.5), separable, 'valid' borders, the mean over channels and positions. One pass computes
the five local moments (``mu_a, mu_b, E[a^2], E[b^2], E[ab]``, two 1D convolutions each), the SSIM map and its
derivatives with respect to ``mu_a, E[a^2], E[ab]`` (the target ``b`` is a constant); the gradient with respect
to the render is then the adjoint of the window applied to those three maps, which for a symmetric window is
the same valid convolution of the maps padded by the window's radius:

``dL/da = W^T d_mu + 2 a W^T d_aa + b W^T d_ab``

Planar float32 (or float64) buffers, rows in parallel (``numba.prange``), each row's inner loop over ``x``
contiguous (SIMD). The gradient is computed with the value (training always takes it).
"""

from __future__ import annotations

import numba as nb
import numpy as np
import torch

WINDOW = 11
SIGMA = 1.5
C1 = 0.01 ** 2
C2 = 0.03 ** 2
_F32 = np.float32


def gauss_window(size: int = WINDOW, sigma: float = SIGMA) -> np.ndarray:
    """The normalised 1D Gaussian window of the SSIM (float64)."""
    x = np.arange(size, dtype=np.float64) - size // 2
    g = np.exp(-x * x / (2 * sigma * sigma))
    return g / g.sum()


@nb.njit(parallel=True, cache=True, fastmath=True)
def _vertical(src, g, out):
    """The window down the rows, 'valid': ``out[k, c, y] = sum_t g[t] src[k, c, y + t]`` (planar K, C, H, W); the
    taps are a compile-time count (``WINDOW``), so they unroll and each ``x`` sums in a register (SIMD over ``x``)."""
    nk, nc, ho, w = out.shape
    for row in nb.prange(nk * nc * ho):
        k, rest = row // (nc * ho), row % (nc * ho)
        c, y = rest // ho, rest % ho
        o = out[k, c, y]
        s = src[k, c]
        for x in range(w):
            acc = g[0] * s[y, x]
            for t in range(1, WINDOW):
                acc += g[t] * s[y + t, x]
            o[x] = acc


@nb.njit(parallel=True, cache=True, fastmath=True)
def _moments(a, b, g, mom):
    """``mom[k, c]`` (valid size) for the five moments of channel ``c`` of planar ``a, b`` (C, H, W): the window
    along each row, then down the rows."""
    nc, h, w = a.shape
    wv = w - WINDOW + 1
    tmp = np.empty((5, nc, h, wv), a.dtype)
    for row in nb.prange(nc * h):
        c, y = row // h, row % h
        ar, br = a[c, y], b[c, y]
        t0, t1, t2, t3, t4 = tmp[0, c, y], tmp[1, c, y], tmp[2, c, y], tmp[3, c, y], tmp[4, c, y]
        t0[:] = 0
        t1[:] = 0
        t2[:] = 0
        t3[:] = 0
        t4[:] = 0
        for t in range(WINDOW):
            gt = g[t]
            for x in range(wv):
                u, v = ar[x + t], br[x + t]
                t0[x] += gt * u
                t1[x] += gt * v
                t2[x] += gt * u * u
                t3[x] += gt * v * v
                t4[x] += gt * u * v
    _vertical(tmp, g, mom)


@nb.njit(parallel=True, cache=True, fastmath=True)
def _ssim_map(mom, c1, c2, pad, dmaps, rowsum):
    """SSIM per position (summed per row into ``rowsum``) and, into the zero-padded ``dmaps`` (3, C, Hv + 2 pad,
    Wv + 2 pad), its derivatives with respect to ``mu_a``, ``E[a^2]`` and ``E[ab]``."""
    _, nc, hv, wv = mom.shape
    zero = mom[0, 0, 0, 0] * _F32(0.0)  # the kernel dtype (a float64 literal would promote float32)
    one, two = zero + _F32(1.0), zero + _F32(2.0)
    for row in nb.prange(nc * hv):
        c, y = row // hv, row % hv
        ma, mb, eaa, ebb, eab = mom[0, c, y], mom[1, c, y], mom[2, c, y], mom[3, c, y], mom[4, c, y]
        dmu, daa, dab = dmaps[0, c, y + pad], dmaps[1, c, y + pad], dmaps[2, c, y + pad]
        s = zero
        for x in range(wv):
            mua, mub = ma[x], mb[x]
            a1 = two * mua * mub + c1
            a2 = two * (eab[x] - mua * mub) + c2
            b1 = mua * mua + mub * mub + c1
            b2 = eaa[x] - mua * mua + ebb[x] - mub * mub + c2
            inv = one / (b1 * b2)
            m = a1 * a2 * inv
            s += m
            g_a1, g_a2 = a2 * inv, a1 * inv
            g_b1, g_b2 = -m / b1, -m / b2
            dmu[x + pad] = two * mub * (g_a1 - g_a2) + two * mua * (g_b1 - g_b2)
            daa[x + pad] = g_b2
            dab[x + pad] = two * g_a2
        rowsum[row] = s


@nb.njit(parallel=True, cache=True, fastmath=True)
def _adjoint(dmaps, g, a, b, scale_ssim, scale_l1, grad, l1rows):
    """``grad (C, H, W) = scale_l1 sign(a - b) + scale_ssim (W^T d_mu + 2 a W^T d_aa + b W^T d_ab)``, planar like
    the inputs (a channel-last store has stride 3 and stops the vectoriser); ``l1rows`` gets each row's sum of
    ``|a - b|`` (float64)."""
    _, nc, hp, wp = dmaps.shape
    h, w = hp - WINDOW + 1, wp - WINDOW + 1
    tmp = np.empty((3, nc, h, wp), a.dtype)
    _vertical(dmaps, g, tmp)
    zero = a[0, 0, 0] * _F32(0.0)
    two = zero + _F32(2.0)
    for row in nb.prange(nc * h):
        c, y = row // h, row % h
        u0, u1, u2 = tmp[0, c, y], tmp[1, c, y], tmp[2, c, y]
        ar, br = a[c, y], b[c, y]
        l1 = 0.0
        for x in range(w):
            g0 = g[0]
            acc0, acc1, acc2 = g0 * u0[x], g0 * u1[x], g0 * u2[x]
            for t in range(1, WINDOW):
                gt = g[t]
                acc0 += gt * u0[x + t]
                acc1 += gt * u1[x + t]
                acc2 += gt * u2[x + t]
            d = ar[x] - br[x]
            l1 += abs(d)
            sgn = scale_l1 if d > zero else (-scale_l1 if d < zero else zero)
            grad[c, y, x] = sgn + scale_ssim * (acc0 + two * ar[x] * acc1 + br[x] * acc2)
        l1rows[row] = l1


def loss_and_grad(render: np.ndarray, target: np.ndarray, ssim_lambda: float = 0.2) -> tuple[float, float, float,
                                                                                               np.ndarray]:
    """``(loss, l1, ssim, d loss / d render)`` of ``(H, W, C)`` arrays (both of the render's dtype)."""
    dt = render.dtype
    h, w, nc = render.shape
    r = WINDOW
    if h < r or w < r:
        raise ValueError(f"SSIM needs an image of at least {r}x{r} pixels, got {w}x{h}")
    a = np.ascontiguousarray(render.transpose(2, 0, 1))
    b = np.ascontiguousarray(target.astype(dt, copy=False).transpose(2, 0, 1))
    g = gauss_window().astype(dt)
    hv, wv = h - r + 1, w - r + 1
    mom = np.empty((5, nc, hv, wv), dt)
    _moments(a, b, g, mom)
    pad = r - 1
    dmaps = np.zeros((3, nc, hv + 2 * pad, wv + 2 * pad), dt)
    rowsum = np.empty(nc * hv, np.float64)
    _ssim_map(mom, dt.type(C1), dt.type(C2), pad, dmaps, rowsum)
    ssim = float(rowsum.sum()) / (nc * hv * wv)
    grad = np.empty((nc, h, w), dt)
    l1rows = np.empty(nc * h, np.float64)
    _adjoint(dmaps, g, a, b, dt.type(-ssim_lambda / (nc * hv * wv)), dt.type((1 - ssim_lambda) / (nc * h * w)), grad,
             l1rows)
    l1 = float(l1rows.sum()) / (nc * h * w)
    loss = (1 - ssim_lambda) * l1 + ssim_lambda * (1 - ssim)
    return loss, l1, ssim, grad.transpose(1, 2, 0)


class _PhotometricLoss(torch.autograd.Function):
    @staticmethod
    def forward(ctx, render, target, ssim_lambda):  # noqa: ANN001
        r = render.detach().cpu().numpy()
        loss, _, _, grad = loss_and_grad(r, target.detach().cpu().numpy(), ssim_lambda)
        ctx.grad = torch.from_numpy(grad).to(render.device)
        return torch.tensor(loss, dtype=render.dtype, device=render.device)

    @staticmethod
    def backward(ctx, g):  # noqa: ANN001
        if g.numel() == 1 and float(g) == 1.0:  # the loss itself is differentiated: no pass over the image
            return ctx.grad, None, None
        return ctx.grad * g, None, None


def photometric_loss_fused(render: torch.Tensor, target: torch.Tensor, ssim_lambda: float = 0.2) -> torch.Tensor:
    """``(1 - lambda) L1 + lambda (1 - SSIM)`` of ``(H, W, C)`` images, differentiable with respect to ``render``
    (the target is a constant): the numba kernels above, the value and gradient of
    :func:`server.splat.train.photometric_loss` with torch ops."""
    return _PhotometricLoss.apply(render, target, float(ssim_lambda))
