"""Fused preparation for the CPU backend: EWA projection, visibility, the visible rows of the opacities and the
SH colours, forward and backward in numba kernels behind one autograd node (:func:`prepare_fused`; the gsplat
"fully fused projection" on the CPU), float64 inside, reading and writing the parameters' dtype without copies.
It computes exactly what :func:`server.splat.rasterize.prepare` computes with torch ops and autograd, which stays
beside it as the reference; tests compare values and gradients of the two. In training it replaced a few dozen
small torch ops over 50k Gaussians and their autograd nodes (castle, 512 px: the per-iteration time outside the
kernels 21 -> 12 ms, ``benchmarks/splat.py --train --phases``).

Backward, per Gaussian (``Q`` the conic, ``C`` the 2D covariance, ``T = J W`` with ``W`` the view rotation):
``dC = -Q dQ Q``; ``dSigma = T^T dC T``; ``dT = 2 dC T Sigma``; ``dJ = dT W^T``; ``dW += J^T dT + dp m^T``;
``dM = 2 dSigma M`` with ``M = R(q) diag(s)``; then the rotation-matrix derivative with respect to the unit
quaternion, and the normalisation's Jacobian. Colours: ``dL/dsh_j = basis_j(d) dL/dc`` where the colour is
not clamped, and the view direction ``d = (m - c) / |m - c|`` adds ``(I - d d^T) / |m - c| dL/dd`` to the mean's
gradient and its negative to the camera centre's ``c = -R^T t``.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import torch

from server.splat.rasterize import EPS2D, NEAR


@nb.njit(cache=True, fastmath=False)
def _project_fwd(means, quats, scales, view, intr, width, height, eps2d, near, m2d, conics, depths, valid):
    n = means.shape[0]
    fx, fy, cx, cy = intr[0], intr[1], intr[2], intr[3]
    tan_x, tan_y = 0.5 * width / fx, 0.5 * height / fy
    lxp, lxn = (width - cx) / fx + 0.3 * tan_x, cx / fx + 0.3 * tan_x
    lyp, lyn = (height - cy) / fy + 0.3 * tan_y, cy / fy + 0.3 * tan_y
    for i in range(n):
        mx, my, mz = float(means[i, 0]), float(means[i, 1]), float(means[i, 2])
        x = view[0, 0] * mx + view[0, 1] * my + view[0, 2] * mz + view[0, 3]
        y = view[1, 0] * mx + view[1, 1] * my + view[1, 2] * mz + view[1, 3]
        z = view[2, 0] * mx + view[2, 1] * my + view[2, 2] * mz + view[2, 3]
        depths[i] = z
        valid[i] = False
        if not (z > near):
            continue
        qw, qx, qy, qz = float(quats[i, 0]), float(quats[i, 1]), float(quats[i, 2]), float(quats[i, 3])
        qn = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        qn = max(qn, 1e-12)
        w, a, b, c = qw / qn, qx / qn, qy / qn, qz / qn
        r00, r01, r02 = 1 - 2 * (b * b + c * c), 2 * (a * b - w * c), 2 * (a * c + w * b)
        r10, r11, r12 = 2 * (a * b + w * c), 1 - 2 * (a * a + c * c), 2 * (b * c - w * a)
        r20, r21, r22 = 2 * (a * c - w * b), 2 * (b * c + w * a), 1 - 2 * (a * a + b * b)
        s0, s1, s2 = float(scales[i, 0]), float(scales[i, 1]), float(scales[i, 2])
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
        u, v = fx * x / z + cx, fy * y / z + cy
        m2d[i, 0], m2d[i, 1] = u, v
        mid = 0.5 * (ca + cc)
        rad = math.ceil(3.0 * math.sqrt(mid + math.sqrt(max(mid * mid - det, 0.1))))
        valid[i] = (u + rad > 0) and (u - rad < width) and (v + rad > 0) and (v - rad < height)


@nb.njit(cache=True, fastmath=False)
def _project_bwd(means, quats, scales, view, intr, width, height, eps2d, ids, g_m2d, g_conic,
                 g_means, g_quats, g_scales, g_view_rows, want_view):
    """Scalar code (the matrix products are written out by hand; no allocation per Gaussian); ``g_view_rows[k]``
    (the view matrix's gradient from Gaussian ``ids[k]``) only where ``want_view``."""
    fx, fy, cx, cy = intr[0], intr[1], intr[2], intr[3]
    tan_x, tan_y = 0.5 * width / fx, 0.5 * height / fy
    lxp, lxn = (width - cx) / fx + 0.3 * tan_x, cx / fx + 0.3 * tan_x
    lyp, lyn = (height - cy) / fy + 0.3 * tan_y, cy / fy + 0.3 * tan_y
    W = view
    w00, w01, w02 = W[0, 0], W[0, 1], W[0, 2]
    w10, w11, w12 = W[1, 0], W[1, 1], W[1, 2]
    w20, w21, w22 = W[2, 0], W[2, 1], W[2, 2]
    for k in range(ids.shape[0]):
        i = ids[k]
        mx, my, mz = float(means[i, 0]), float(means[i, 1]), float(means[i, 2])
        x = w00 * mx + w01 * my + w02 * mz + W[0, 3]
        y = w10 * mx + w11 * my + w12 * mz + W[1, 3]
        z = w20 * mx + w21 * my + w22 * mz + W[2, 3]
        qw, qx, qy, qz = float(quats[i, 0]), float(quats[i, 1]), float(quats[i, 2]), float(quats[i, 3])
        qn = max(math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz), 1e-12)
        w, a, b, c = qw / qn, qx / qn, qy / qn, qz / qn
        R00, R01, R02 = 1 - 2 * (b * b + c * c), 2 * (a * b - w * c), 2 * (a * c + w * b)
        R10, R11, R12 = 2 * (a * b + w * c), 1 - 2 * (a * a + c * c), 2 * (b * c - w * a)
        R20, R21, R22 = 2 * (a * c - w * b), 2 * (b * c + w * a), 1 - 2 * (a * a + b * b)
        s0, s1, s2 = float(scales[i, 0]), float(scales[i, 1]), float(scales[i, 2])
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
        if want_view:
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


# ------------------------------------------------------------------------ colours, and the whole preparation


@nb.njit(cache=True, inline="always")
def _sh_basis(degree, x, y, z, out):
    """The real SH basis at the unit direction ``(x, y, z)`` (3DGS's sign conventions), ``(degree + 1)^2`` values."""
    out[0] = 0.28209479177387814
    if degree < 1:
        return
    c1 = 0.4886025119029199
    out[1], out[2], out[3] = -c1 * y, c1 * z, -c1 * x
    if degree < 2:
        return
    xx, yy, zz = x * x, y * y, z * z
    out[4] = 1.0925484305920792 * x * y
    out[5] = -1.0925484305920792 * y * z
    out[6] = 0.31539156525252005 * (2 * zz - xx - yy)
    out[7] = -1.0925484305920792 * x * z
    out[8] = 0.5462742152960396 * (xx - yy)
    if degree < 3:
        return
    out[9] = -0.5900435899266435 * y * (3 * xx - yy)
    out[10] = 2.890611442640554 * x * y * z
    out[11] = -0.4570457994644658 * y * (4 * zz - xx - yy)
    out[12] = 0.3731763325901154 * z * (2 * zz - 3 * xx - 3 * yy)
    out[13] = -0.4570457994644658 * x * (4 * zz - xx - yy)
    out[14] = 1.445305721320277 * z * (xx - yy)
    out[15] = -0.5900435899266435 * x * (xx - 3 * yy)


@nb.njit(cache=True, inline="always")
def _sh_basis_grad(degree, x, y, z, gx, gy, gz):
    """``d basis_j / d (x, y, z)`` into ``gx, gy, gz`` (the same layout as :func:`_sh_basis`)."""
    gx[0] = gy[0] = gz[0] = 0.0
    if degree < 1:
        return
    c1 = 0.4886025119029199
    gx[1], gy[1], gz[1] = 0.0, -c1, 0.0
    gx[2], gy[2], gz[2] = 0.0, 0.0, c1
    gx[3], gy[3], gz[3] = -c1, 0.0, 0.0
    if degree < 2:
        return
    xx, yy, zz = x * x, y * y, z * z
    k0, k1, k2, k3, k4 = 1.0925484305920792, -1.0925484305920792, 0.31539156525252005, -1.0925484305920792, \
        0.5462742152960396
    gx[4], gy[4], gz[4] = k0 * y, k0 * x, 0.0
    gx[5], gy[5], gz[5] = 0.0, k1 * z, k1 * y
    gx[6], gy[6], gz[6] = -2 * k2 * x, -2 * k2 * y, 4 * k2 * z
    gx[7], gy[7], gz[7] = k3 * z, 0.0, k3 * x
    gx[8], gy[8], gz[8] = 2 * k4 * x, -2 * k4 * y, 0.0
    if degree < 3:
        return
    c0, c1_, c2, c3, c4, c5, c6 = (-0.5900435899266435, 2.890611442640554, -0.4570457994644658, 0.3731763325901154,
                                   -0.4570457994644658, 1.445305721320277, -0.5900435899266435)
    gx[9], gy[9], gz[9] = c0 * 6 * x * y, c0 * (3 * xx - 3 * yy), 0.0
    gx[10], gy[10], gz[10] = c1_ * y * z, c1_ * x * z, c1_ * x * y
    gx[11], gy[11], gz[11] = c2 * -2 * x * y, c2 * (4 * zz - xx - 3 * yy), c2 * 8 * y * z
    gx[12], gy[12], gz[12] = c3 * -6 * x * z, c3 * -6 * y * z, c3 * (6 * zz - 3 * xx - 3 * yy)
    gx[13], gy[13], gz[13] = c4 * (4 * zz - 3 * xx - yy), c4 * -2 * x * y, c4 * 8 * x * z
    gx[14], gy[14], gz[14] = c5 * 2 * x * z, c5 * -2 * y * z, c5 * (xx - yy)
    gx[15], gy[15], gz[15] = c6 * (3 * xx - 3 * yy), c6 * -6 * x * y, 0.0


@nb.njit(cache=True)
def _gather_fwd(ids, m2d, conics, depths, opac, o_m2d, o_conics, o_depths, o_opac):
    """The visible rows ``ids`` of the projection and of the opacities."""
    for k in range(ids.shape[0]):
        i = ids[k]
        o_m2d[k, 0], o_m2d[k, 1] = m2d[i, 0], m2d[i, 1]
        o_conics[k, 0], o_conics[k, 1], o_conics[k, 2] = conics[i, 0], conics[i, 1], conics[i, 2]
        o_depths[k] = depths[i]
        o_opac[k] = opac[i]


# Every kernel in this module is serial: on 2 shared cores their parallel versions (50k Gaussians, a millisecond or
# two of work) waited for the second thread's time slice: the colours took 17-30 ms against 1-8 ms serial (load 7),
# the projection 7.6-11 ms against 2.8-3.1 ms (load 2.7). The colour kernels' scratch is allocated once a block of
# Gaussians (one allocation a Gaussian cost more than the arithmetic).
_BLOCK = 1024


@nb.njit(cache=True)
def _colors_fwd(ids, colors, degree, means, campos, out):
    """3DGS colours of the visible ``ids``: the SH of ``degree`` at the view direction (camera centre to mean)
    plus 0.5, clamped at 0 (float64 inside)."""
    nc = out.shape[1]
    m = ids.shape[0]
    for blk in range((m + _BLOCK - 1) // _BLOCK):
        basis = np.empty(16)
        for k in range(blk * _BLOCK, min(m, (blk + 1) * _BLOCK)):
            i = ids[k]
            dx = float(means[i, 0]) - campos[0]
            dy = float(means[i, 1]) - campos[1]
            dz = float(means[i, 2]) - campos[2]
            nrm = max(math.sqrt(dx * dx + dy * dy + dz * dz), 1e-12)
            _sh_basis(degree, dx / nrm, dy / nrm, dz / nrm, basis)
            for c in range(nc):
                s = 0.5
                for j in range((degree + 1) * (degree + 1)):
                    s += basis[j] * float(colors[i, j, c])
                out[k, c] = max(s, 0.0)


@nb.njit(cache=True)
def _colors_bwd(ids, colors, degree, means, campos, g_col, g_colors, g_means, g_dir):
    """SH colours backward: ``g_colors[i, j, c]`` for the visible ``i = ids[k]``, and the view direction's part of
    ``d loss / d means[i]``, added to ``g_means[i]`` and kept in ``g_dir[k]`` (the camera centre gets its
    negative)."""
    nc = g_col.shape[1]
    nb_ = (degree + 1) * (degree + 1)
    m = ids.shape[0]
    for blk in range((m + _BLOCK - 1) // _BLOCK):
        basis = np.empty(16)
        bx, by, bz = np.empty(16), np.empty(16), np.empty(16)
        for k in range(blk * _BLOCK, min(m, (blk + 1) * _BLOCK)):
            i = ids[k]
            vx = float(means[i, 0]) - campos[0]
            vy = float(means[i, 1]) - campos[1]
            vz = float(means[i, 2]) - campos[2]
            nrm = math.sqrt(vx * vx + vy * vy + vz * vz)
            cl = max(nrm, 1e-12)
            x, y, z = vx / cl, vy / cl, vz / cl
            _sh_basis(degree, x, y, z, basis)
            _sh_basis_grad(degree, x, y, z, bx, by, bz)
            ddx = ddy = ddz = 0.0
            for c in range(nc):
                s = 0.5
                for j in range(nb_):
                    s += basis[j] * float(colors[i, j, c])
                gc = float(g_col[k, c]) if s > 0 else 0.0
                for j in range(nb_):
                    g_colors[i, j, c] = basis[j] * gc
                    sj = float(colors[i, j, c]) * gc
                    ddx += bx[j] * sj
                    ddy += by[j] * sj
                    ddz += bz[j] * sj
            if nrm > 1e-12:  # d (v / |v|) / dv = (I - d d^T) / |v|
                dot = x * ddx + y * ddy + z * ddz
                gx, gy, gz = (ddx - x * dot) / nrm, (ddy - y * dot) / nrm, (ddz - z * dot) / nrm
            else:
                gx = gy = gz = 0.0
            g_means[i, 0] += gx
            g_means[i, 1] += gy
            g_means[i, 2] += gz
            g_dir[k, 0], g_dir[k, 1], g_dir[k, 2] = gx, gy, gz


class _Prepare(torch.autograd.Function):
    """Projection, visibility, opacity and colour gathering, and SH colours in numba, forward and backward."""

    @staticmethod
    def forward(ctx, means, quats, scales, opacities, colors, viewmat, K, width, height, degree):  # noqa: ANN001
        f = [t.detach().contiguous().numpy() for t in (means, quats, scales, opacities, colors)]
        dt = f[0].dtype
        view = np.ascontiguousarray(viewmat.detach().to(torch.float64).numpy())
        k = K.detach().to(torch.float64).numpy()
        intr = np.array([k[0, 0], k[1, 1], k[0, 2], k[1, 2]])
        n = f[0].shape[0]
        m2d, conics, depths = np.zeros((n, 2), dt), np.zeros((n, 3), dt), np.zeros(n, dt)
        valid = np.zeros(n, np.bool_)
        _project_fwd(f[0], f[1], f[2], view, intr, float(width), float(height), EPS2D, NEAR, m2d, conics, depths,
                     valid)
        ids = np.flatnonzero(valid)
        m = ids.shape[0]
        campos = -view[:3, :3].T @ view[:3, 3]
        outs = (np.empty((m, 2), dt), np.empty((m, 3), dt), np.empty(m, dt), np.empty(m, dt))
        _gather_fwd(ids, m2d, conics, depths, f[3], *outs)
        if degree < 0:
            col = f[4][ids]
        else:
            col = np.empty((m, f[4].shape[2]), f[4].dtype)
            _colors_fwd(ids, f[4], degree, f[0], campos, col)
        ctx.saved = (f, view, intr, width, height, degree, ids, campos)
        ctx.dtypes = (means.dtype, viewmat.dtype)
        ids_t = torch.from_numpy(ids)
        ctx.mark_non_differentiable(ids_t, d := torch.from_numpy(outs[2]))
        return ids_t, torch.from_numpy(outs[0]), torch.from_numpy(outs[1]), d, torch.from_numpy(outs[3]), \
            torch.from_numpy(col)

    @staticmethod
    def backward(ctx, _g_ids, g_m2d, g_conics, _g_depths, g_opac, g_col):  # noqa: ANN001
        (means, quats, scales, opac, colors), view, intr, width, height, degree, ids, campos = ctx.saved
        n, m = means.shape[0], ids.shape[0]
        dt, vdt = ctx.dtypes

        def arr(g, shape):
            return np.zeros(shape) if g is None else np.ascontiguousarray(g.detach().to(torch.float64).numpy())

        need_view = ctx.needs_input_grad[5]
        g_means, g_quats, g_scales = np.zeros((n, 3)), np.zeros((n, 4)), np.zeros((n, 3))
        rows = np.zeros((m if need_view else 0, 16))
        _project_bwd(means, quats, scales, view, intr, float(width), float(height), EPS2D, ids, arr(g_m2d, (m, 2)),
                     arr(g_conics, (m, 3)), g_means, g_quats, g_scales, rows, need_view)
        g_opa = np.zeros(n, opac.dtype)
        if g_opac is not None:
            g_opa[ids] = g_opac.detach().numpy()
        g_colors = np.zeros(colors.shape, colors.dtype)
        g_dir = np.zeros((m, 3))
        if g_col is not None:
            gc = np.ascontiguousarray(g_col.detach().numpy())
            if degree < 0:
                g_colors[ids] = gc
            else:
                _colors_bwd(ids, colors, degree, means, campos, gc, g_colors, g_means, g_dir)
        g_view = None
        if need_view:
            gv = rows.sum(0).reshape(4, 4)
            # the camera centre c = -R^T t moves every view direction by -dc: dL/dc = -sum_k g_dir[k]
            gcam = -g_dir.sum(0)
            gv[:3, :3] -= np.outer(view[:3, 3], gcam)
            gv[:3, 3] -= view[:3, :3] @ gcam
            g_view = torch.from_numpy(gv).to(vdt)
        tt = torch.from_numpy
        return (tt(g_means).to(dt), tt(g_quats).to(dt), tt(g_scales).to(dt), tt(g_opa), tt(g_colors), g_view,
                None, None, None, None)


def prepare_fused(means: torch.Tensor, quats: torch.Tensor, scales: torch.Tensor, opacities: torch.Tensor,
                  colors: torch.Tensor, viewmat: torch.Tensor, K: torch.Tensor, width: int, height: int,
                  sh_degree: int | None) -> tuple[torch.Tensor, ...]:
    """``ids, means2d, conics, depths, opacities, colors`` of the visible Gaussians, as
    :func:`server.splat.rasterize.prepare` computes them with torch ops, in one autograd node (numba kernels)."""
    deg = -1 if sh_degree is None else int(sh_degree)
    return _Prepare.apply(means, quats, scales, opacities, colors, viewmat, K, width, height, deg)
