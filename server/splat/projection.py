"""Fused EWA projection for the CPU backend: one numba pass per Gaussian forward, and a hand-derived backward
(the gsplat "fully fused projection" on the CPU). It computes exactly what
:func:`server.splat.rasterize.project` computes with torch ops and autograd, which stays beside it as the
reference; tests compare values and gradients of the two.

Backward, per Gaussian (``Q`` the conic, ``C`` the 2D covariance, ``T = J W`` with ``W`` the view rotation):
``dC = -Q dQ Q``; ``dSigma = T^T dC T``; ``dT = 2 dC T Sigma``; ``dJ = dT W^T``; ``dW += J^T dT + dp m^T``;
``dM = 2 dSigma M`` with ``M = R(q) diag(s)``; then the rotation-matrix derivative with respect to the unit
quaternion, and the normalisation's Jacobian.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import torch

from server.splat.rasterize import EPS2D, NEAR


@nb.njit(parallel=True, cache=True, fastmath=False)
def _project_fwd(means, quats, scales, view, intr, width, height, eps2d, near, m2d, conics, depths, valid):
    n = means.shape[0]
    fx, fy, cx, cy = intr[0], intr[1], intr[2], intr[3]
    tan_x, tan_y = 0.5 * width / fx, 0.5 * height / fy
    lxp, lxn = (width - cx) / fx + 0.3 * tan_x, cx / fx + 0.3 * tan_x
    lyp, lyn = (height - cy) / fy + 0.3 * tan_y, cy / fy + 0.3 * tan_y
    for i in nb.prange(n):
        mx, my, mz = means[i, 0], means[i, 1], means[i, 2]
        x = view[0, 0] * mx + view[0, 1] * my + view[0, 2] * mz + view[0, 3]
        y = view[1, 0] * mx + view[1, 1] * my + view[1, 2] * mz + view[1, 3]
        z = view[2, 0] * mx + view[2, 1] * my + view[2, 2] * mz + view[2, 3]
        depths[i] = z
        valid[i] = False
        if not (z > near):
            continue
        qw, qx, qy, qz = quats[i, 0], quats[i, 1], quats[i, 2], quats[i, 3]
        qn = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        qn = max(qn, 1e-12)
        w, a, b, c = qw / qn, qx / qn, qy / qn, qz / qn
        r00, r01, r02 = 1 - 2 * (b * b + c * c), 2 * (a * b - w * c), 2 * (a * c + w * b)
        r10, r11, r12 = 2 * (a * b + w * c), 1 - 2 * (a * a + c * c), 2 * (b * c - w * a)
        r20, r21, r22 = 2 * (a * c - w * b), 2 * (b * c + w * a), 1 - 2 * (a * a + b * b)
        s0, s1, s2 = scales[i, 0], scales[i, 1], scales[i, 2]
        m00, m01, m02 = r00 * s0, r01 * s1, r02 * s2
        m10, m11, m12 = r10 * s0, r11 * s1, r12 * s2
        m20, m21, m22 = r20 * s0, r21 * s1, r22 * s2
        S00 = m00 * m00 + m01 * m01 + m02 * m02
        S01 = m00 * m10 + m01 * m11 + m02 * m12
        S02 = m00 * m20 + m01 * m21 + m02 * m22
        S11 = m10 * m10 + m11 * m11 + m12 * m12
        S12 = m10 * m20 + m11 * m21 + m12 * m22
        S22 = m20 * m20 + m21 * m21 + m22 * m22
        tx = z * min(max(x / z, -lxn), lxp)
        ty = z * min(max(y / z, -lyn), lyp)
        j00, j02 = fx / z, -fx * tx / (z * z)
        j11, j12 = fy / z, -fy * ty / (z * z)
        # T = J W (2x3)
        t00 = j00 * view[0, 0] + j02 * view[2, 0]
        t01 = j00 * view[0, 1] + j02 * view[2, 1]
        t02 = j00 * view[0, 2] + j02 * view[2, 2]
        t10 = j11 * view[1, 0] + j12 * view[2, 0]
        t11 = j11 * view[1, 1] + j12 * view[2, 1]
        t12 = j11 * view[1, 2] + j12 * view[2, 2]
        # T Sigma
        u00 = t00 * S00 + t01 * S01 + t02 * S02
        u01 = t00 * S01 + t01 * S11 + t02 * S12
        u02 = t00 * S02 + t01 * S12 + t02 * S22
        u10 = t10 * S00 + t11 * S01 + t12 * S02
        u11 = t10 * S01 + t11 * S11 + t12 * S12
        u12 = t10 * S02 + t11 * S12 + t12 * S22
        ca = u00 * t00 + u01 * t01 + u02 * t02 + eps2d
        cb = u00 * t10 + u01 * t11 + u02 * t12
        cc = u10 * t10 + u11 * t11 + u12 * t12 + eps2d
        det = ca * cc - cb * cb
        if not (det > 0):
            continue
        conics[i, 0], conics[i, 1], conics[i, 2] = cc / det, -cb / det, ca / det
        m2d[i, 0] = fx * x / z + cx
        m2d[i, 1] = fy * y / z + cy
        mid = 0.5 * (ca + cc)
        rad = math.ceil(3.0 * math.sqrt(mid + math.sqrt(max(mid * mid - det, 0.1))))
        u, v = m2d[i, 0], m2d[i, 1]
        valid[i] = (u + rad > 0) and (u - rad < width) and (v + rad > 0) and (v - rad < height)


@nb.njit(parallel=True, cache=True, fastmath=False)
def _project_bwd(means, quats, scales, view, intr, width, height, eps2d, ids, g_m2d, g_conic,
                 g_means, g_quats, g_scales, g_view_rows):
    """Scalar code (the matrix products are written out by hand; no allocation per Gaussian)."""
    fx, fy, cx, cy = intr[0], intr[1], intr[2], intr[3]
    tan_x, tan_y = 0.5 * width / fx, 0.5 * height / fy
    lxp, lxn = (width - cx) / fx + 0.3 * tan_x, cx / fx + 0.3 * tan_x
    lyp, lyn = (height - cy) / fy + 0.3 * tan_y, cy / fy + 0.3 * tan_y
    W = view
    w00, w01, w02 = W[0, 0], W[0, 1], W[0, 2]
    w10, w11, w12 = W[1, 0], W[1, 1], W[1, 2]
    w20, w21, w22 = W[2, 0], W[2, 1], W[2, 2]
    for k in nb.prange(ids.shape[0]):
        i = ids[k]
        mx, my, mz = means[i, 0], means[i, 1], means[i, 2]
        x = w00 * mx + w01 * my + w02 * mz + W[0, 3]
        y = w10 * mx + w11 * my + w12 * mz + W[1, 3]
        z = w20 * mx + w21 * my + w22 * mz + W[2, 3]
        qw, qx, qy, qz = quats[i, 0], quats[i, 1], quats[i, 2], quats[i, 3]
        qn = max(math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz), 1e-12)
        w, a, b, c = qw / qn, qx / qn, qy / qn, qz / qn
        R00, R01, R02 = 1 - 2 * (b * b + c * c), 2 * (a * b - w * c), 2 * (a * c + w * b)
        R10, R11, R12 = 2 * (a * b + w * c), 1 - 2 * (a * a + c * c), 2 * (b * c - w * a)
        R20, R21, R22 = 2 * (a * c - w * b), 2 * (b * c + w * a), 1 - 2 * (a * a + b * b)
        s0, s1, s2 = scales[i, 0], scales[i, 1], scales[i, 2]
        M00, M01, M02 = R00 * s0, R01 * s1, R02 * s2
        M10, M11, M12 = R10 * s0, R11 * s1, R12 * s2
        M20, M21, M22 = R20 * s0, R21 * s1, R22 * s2
        rx, ry = x / z, y / z
        cl_x = rx < -lxn or rx > lxp
        cl_y = ry < -lyn or ry > lyp
        tx = z * min(max(rx, -lxn), lxp)
        ty = z * min(max(ry, -lyn), lyp)
        j00, j02 = fx / z, -fx * tx / (z * z)
        j11, j12 = fy / z, -fy * ty / (z * z)
        S00 = M00 * M00 + M01 * M01 + M02 * M02
        S01 = M00 * M10 + M01 * M11 + M02 * M12
        S02 = M00 * M20 + M01 * M21 + M02 * M22
        S10 = M10 * M00 + M11 * M01 + M12 * M02
        S11 = M10 * M10 + M11 * M11 + M12 * M12
        S12 = M10 * M20 + M11 * M21 + M12 * M22
        S20 = M20 * M00 + M21 * M01 + M22 * M02
        S21 = M20 * M10 + M21 * M11 + M22 * M12
        S22 = M20 * M20 + M21 * M21 + M22 * M22
        t00 = j00 * w00 + j02 * w20
        t01 = j00 * w01 + j02 * w21
        t02 = j00 * w02 + j02 * w22
        t10 = j11 * w10 + j12 * w20
        t11 = j11 * w11 + j12 * w21
        t12 = j11 * w12 + j12 * w22
        u00 = t00 * S00 + t01 * S10 + t02 * S20
        u01 = t00 * S01 + t01 * S11 + t02 * S21
        u02 = t00 * S02 + t01 * S12 + t02 * S22
        u10 = t10 * S00 + t11 * S10 + t12 * S20
        u11 = t10 * S01 + t11 * S11 + t12 * S21
        u12 = t10 * S02 + t11 * S12 + t12 * S22
        C00 = u00 * t00 + u01 * t01 + u02 * t02
        C01 = u00 * t10 + u01 * t11 + u02 * t12
        C11 = u10 * t10 + u11 * t11 + u12 * t12
        ca, cb, cc = C00 + eps2d, C01, C11 + eps2d
        det = ca * cc - cb * cb
        Q00, Q01, Q10, Q11 = cc / det, -cb / det, -cb / det, ca / det
        G00, G11 = g_conic[k, 0], g_conic[k, 2]
        G01 = G10 = 0.5 * g_conic[k, 1]
        a00 = Q00 * G00 + Q01 * G10
        a01 = Q00 * G01 + Q01 * G11
        a10 = Q10 * G00 + Q11 * G10
        a11 = Q10 * G01 + Q11 * G11
        e00 = -(a00 * Q00 + a01 * Q10)
        e01 = -(a00 * Q01 + a01 * Q11)
        e10 = -(a10 * Q00 + a11 * Q10)
        e11 = -(a10 * Q01 + a11 * Q11)
        v00 = e00 * t00 + e01 * t10
        v01 = e00 * t01 + e01 * t11
        v02 = e00 * t02 + e01 * t12
        v10 = e10 * t00 + e11 * t10
        v11 = e10 * t01 + e11 * t11
        v12 = e10 * t02 + e11 * t12
        h00 = t00 * v00 + t10 * v10
        h01 = t00 * v01 + t10 * v11
        h02 = t00 * v02 + t10 * v12
        h10 = t01 * v00 + t11 * v10
        h11 = t01 * v01 + t11 * v11
        h12 = t01 * v02 + t11 * v12
        h20 = t02 * v00 + t12 * v10
        h21 = t02 * v01 + t12 * v11
        h22 = t02 * v02 + t12 * v12
        dt00 = 2.0 * (v00 * S00 + v01 * S10 + v02 * S20)
        dt01 = 2.0 * (v00 * S01 + v01 * S11 + v02 * S21)
        dt02 = 2.0 * (v00 * S02 + v01 * S12 + v02 * S22)
        dt10 = 2.0 * (v10 * S00 + v11 * S10 + v12 * S20)
        dt11 = 2.0 * (v10 * S01 + v11 * S11 + v12 * S21)
        dt12 = 2.0 * (v10 * S02 + v11 * S12 + v12 * S22)
        dj00 = dt00 * w00 + dt01 * w01 + dt02 * w02
        dj02 = dt00 * w20 + dt01 * w21 + dt02 * w22
        dj11 = dt10 * w10 + dt11 * w11 + dt12 * w12
        dj12 = dt10 * w20 + dt11 * w21 + dt12 * w22
        dw00 = j00 * dt00
        dw01 = j00 * dt01
        dw02 = j00 * dt02
        dw10 = j11 * dt10
        dw11 = j11 * dt11
        dw12 = j11 * dt12
        dw20 = j02 * dt00 + j12 * dt10
        dw21 = j02 * dt01 + j12 * dt11
        dw22 = j02 * dt02 + j12 * dt12
        dm00 = 2.0 * (h00 * M00 + h01 * M10 + h02 * M20)
        dm01 = 2.0 * (h00 * M01 + h01 * M11 + h02 * M21)
        dm02 = 2.0 * (h00 * M02 + h01 * M12 + h02 * M22)
        dm10 = 2.0 * (h10 * M00 + h11 * M10 + h12 * M20)
        dm11 = 2.0 * (h10 * M01 + h11 * M11 + h12 * M21)
        dm12 = 2.0 * (h10 * M02 + h11 * M12 + h12 * M22)
        dm20 = 2.0 * (h20 * M00 + h21 * M10 + h22 * M20)
        dm21 = 2.0 * (h20 * M01 + h21 * M11 + h22 * M21)
        dm22 = 2.0 * (h20 * M02 + h21 * M12 + h22 * M22)
        # means2d = (fx x / z + cx, fy y / z + cy), and J's dependence on the camera-frame point
        gu, gv = g_m2d[k, 0], g_m2d[k, 1]
        gx = gu * fx / z
        gy = gv * fy / z
        gz = -gu * fx * x / (z * z) - gv * fy * y / (z * z)
        gz += dj00 * (-fx / (z * z)) + dj11 * (-fy / (z * z))
        if cl_x:
            gz += dj02 * fx * (tx / z) / (z * z)  # clamped: J02 = -fx L / z, so d/dz = fx L / z^2
        else:
            gx += dj02 * (-fx / (z * z))
            gz += dj02 * (2.0 * fx * x / (z * z * z))
        if cl_y:
            gz += dj12 * fy * (ty / z) / (z * z)
        else:
            gy += dj12 * (-fy / (z * z))
            gz += dj12 * (2.0 * fy * y / (z * z * z))
        # p = W m + t
        g_means[i, 0] = w00 * gx + w10 * gy + w20 * gz
        g_means[i, 1] = w01 * gx + w11 * gy + w21 * gz
        g_means[i, 2] = w02 * gx + w12 * gy + w22 * gz
        row = g_view_rows[k]
        row[0], row[1], row[2], row[3] = dw00 + gx * mx, dw01 + gx * my, dw02 + gx * mz, gx
        row[4], row[5], row[6], row[7] = dw10 + gy * mx, dw11 + gy * my, dw12 + gy * mz, gy
        row[8], row[9], row[10], row[11] = dw20 + gz * mx, dw21 + gz * my, dw22 + gz * mz, gz
        # Sigma = M M^T, M = R diag(s)
        g_scales[i, 0] = dm00 * R00 + dm10 * R10 + dm20 * R20
        g_scales[i, 1] = dm01 * R01 + dm11 * R11 + dm21 * R21
        g_scales[i, 2] = dm02 * R02 + dm12 * R12 + dm22 * R22
        d00, d01, d02 = dm00 * s0, dm01 * s1, dm02 * s2
        d10, d11, d12 = dm10 * s0, dm11 * s1, dm12 * s2
        d20, d21, d22 = dm20 * s0, dm21 * s1, dm22 * s2
        gw = 2 * (-c * d01 + b * d02 + c * d10 - a * d12 - b * d20 + a * d21)
        ga = 2 * (b * d01 + c * d02 + b * d10 - 2 * a * d11 - w * d12 + c * d20 + w * d21 - 2 * a * d22)
        gb = 2 * (-2 * b * d00 + a * d01 + w * d02 + a * d10 + c * d12 - w * d20 + c * d21 - 2 * b * d22)
        gc = 2 * (-2 * c * d00 - w * d01 + a * d02 + w * d10 - 2 * c * d11 + b * d12 + a * d20 + b * d21)
        dot = w * gw + a * ga + b * gb + c * gc
        g_quats[i, 0] = (gw - w * dot) / qn
        g_quats[i, 1] = (ga - a * dot) / qn
        g_quats[i, 2] = (gb - b * dot) / qn
        g_quats[i, 3] = (gc - c * dot) / qn


class _Project(torch.autograd.Function):
    @staticmethod
    def forward(ctx, means, quats, scales, viewmat, K, width, height):  # noqa: ANN001
        dt = torch.float64
        f = [np.ascontiguousarray(t.detach().to(dt).numpy()) for t in (means, quats, scales, viewmat)]
        k = K.detach().to(dt)
        intr = np.array([float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2])])
        n = f[0].shape[0]
        m2d = np.zeros((n, 2))
        conics = np.zeros((n, 3))
        depths = np.zeros(n)
        valid = np.zeros(n, np.bool_)
        _project_fwd(f[0], f[1], f[2], f[3], intr, float(width), float(height), EPS2D, NEAR, m2d, conics, depths,
                     valid)
        ctx.saved = (f, intr, width, height, means.dtype)
        ctx.mark_non_differentiable(*(out := (torch.from_numpy(depths).to(means.dtype), torch.from_numpy(valid))))
        return (torch.from_numpy(m2d).to(means.dtype), torch.from_numpy(conics).to(means.dtype), *out)

    @staticmethod
    def backward(ctx, g_m2d, g_conics, _g_depths, _g_valid):  # noqa: ANN001
        (means, quats, scales, view), intr, width, height, dt = ctx.saved
        n = means.shape[0]
        gm = np.zeros((n, 2)) if g_m2d is None else g_m2d.detach().to(torch.float64).numpy()
        gc = np.zeros((n, 3)) if g_conics is None else g_conics.detach().to(torch.float64).numpy()
        ids = np.nonzero(np.any(gm != 0, 1) | np.any(gc != 0, 1))[0]
        g_means, g_quats, g_scales = np.zeros((n, 3)), np.zeros((n, 4)), np.zeros((n, 3))
        rows = np.zeros((len(ids), 16))
        _project_bwd(means, quats, scales, view, intr, float(width), float(height), EPS2D, ids,
                     np.ascontiguousarray(gm[ids]), np.ascontiguousarray(gc[ids]), g_means, g_quats, g_scales, rows)
        g_view = torch.from_numpy(rows.sum(0).reshape(4, 4)).to(dt) if ctx.needs_input_grad[3] else None
        return (torch.from_numpy(g_means).to(dt), torch.from_numpy(g_quats).to(dt),
                torch.from_numpy(g_scales).to(dt), g_view, None, None, None)


def project_fused(means: torch.Tensor, quats: torch.Tensor, scales: torch.Tensor, viewmat: torch.Tensor,
                  K: torch.Tensor, width: int, height: int) -> tuple[torch.Tensor, ...]:
    """``means2d, conics, depths, valid`` like :func:`server.splat.rasterize.project` (float64 inside)."""
    return _Project.apply(means, quats, scales, viewmat, K, width, height)
