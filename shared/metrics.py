"""Metrics used by both sides: trajectory error (ATE after Sim(3)), rotation error, PSNR, SSIM."""

from __future__ import annotations

import numpy as np

from shared.errors import InputError


def umeyama_sim3(src: np.ndarray, dst: np.ndarray, with_scale: bool = True) -> tuple[float, np.ndarray,
                                                                                      np.ndarray]:
    """Least-squares ``s, R, t`` with ``dst ~ s R src + t`` (Umeyama 1991), for Nx3 point sets."""
    src, dst = np.asarray(src, np.float64), np.asarray(dst, np.float64)
    if src.shape != dst.shape or src.ndim != 2 or src.shape[1] != 3:
        raise InputError(f"umeyama: point sets must both be Nx3, got {src.shape} and {dst.shape}")
    if len(src) < 3:
        raise InputError(f"umeyama: need at least 3 points, got {len(src)}")
    mu_s, mu_d = src.mean(0), dst.mean(0)
    xs, xd = src - mu_s, dst - mu_d
    cov = xd.T @ xs / len(src)
    u, d, vt = np.linalg.svd(cov)
    s_fix = np.eye(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        s_fix[2, 2] = -1
    r = u @ s_fix @ vt
    var_s = (xs ** 2).sum() / len(src)
    scale = float(np.trace(np.diag(d) @ s_fix) / var_s) if with_scale and var_s > 0 else 1.0
    t = mu_d - scale * r @ mu_s
    return scale, r, t


def apply_sim3(c2w: np.ndarray, s: float, r: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Apply ``x -> s R x + t`` to Nx4x4 camera-to-world poses (rotation stays orthonormal)."""
    out = np.array(c2w, dtype=np.float64, copy=True)
    out[..., :3, :3] = r @ out[..., :3, :3]
    out[..., :3, 3] = (s * (r @ out[..., :3, 3].T)).T + t
    return out


def ate(est_c2w: np.ndarray, gt_c2w: np.ndarray) -> dict:
    """Camera-centre error after a Sim(3) fit: RMS in ground-truth units and as a share of the ground-truth
    camera-centre bounding-box diagonal (``ate``), plus mean relative rotation error in degrees."""
    est, gt = np.asarray(est_c2w, np.float64), np.asarray(gt_c2w, np.float64)
    if est.shape != gt.shape or est.ndim != 3:
        raise InputError(f"ate: pose arrays differ in shape: {est.shape} vs {gt.shape}")
    ce, cg = est[:, :3, 3], gt[:, :3, 3]
    s, r, t = umeyama_sim3(ce, cg)
    aligned = (s * (r @ ce.T)).T + t
    rms = float(np.sqrt(((aligned - cg) ** 2).sum(1).mean()))
    diag = float(np.linalg.norm(cg.max(0) - cg.min(0)))
    return {"ate_rms": rms, "ate": rms / diag if diag > 0 else float("nan"), "rre_deg": rre_deg(est, gt),
            "sim3": {"scale": s, "R": r.tolist(), "t": t.tolist()}}


def rre_deg(est_c2w: np.ndarray, gt_c2w: np.ndarray) -> float:
    """Mean relative rotation error (degrees) over all ordered view pairs (invariant to the gauge)."""
    est, gt = np.asarray(est_c2w, np.float64), np.asarray(gt_c2w, np.float64)
    n = len(est)
    if n < 2:
        return 0.0
    # the error of pair (i, j) is the angle of (Re_i^T Re_j)^T (Rg_i^T Rg_j), whose trace is that of
    # A_i A_j^T with A = Re Rg^T: the dot product of the two flattened A, so every pair at once (a mission's
    # 808 views: 326k pairs), in blocks of rows to bound the memory
    a = (est[:, :3, :3] @ np.transpose(gt[:, :3, :3], (0, 2, 1))).reshape(n, 9)
    total = 0.0
    for i0 in range(0, n - 1, 1024):
        tr = a[i0:i0 + 1024] @ a.T
        rows, cols = np.nonzero(np.arange(i0, i0 + len(tr))[:, None] < np.arange(n)[None, :])
        total += float(np.degrees(np.arccos(np.clip((tr[rows, cols] - 1.0) / 2.0, -1.0, 1.0))).sum())
    return total / (n * (n - 1) / 2)


def psnr(a: np.ndarray, b: np.ndarray, mask: np.ndarray | None = None) -> float:
    """PSNR in dB of two float images in [0, 1]."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    if a.shape != b.shape:
        raise InputError(f"psnr: image shapes differ: {a.shape} vs {b.shape}")
    d = (a - b) ** 2
    mse = float(d[mask].mean() if mask is not None else d.mean())
    return float("inf") if mse == 0 else float(-10.0 * np.log10(mse))


def ssim(a: np.ndarray, b: np.ndarray) -> float:
    """SSIM (Wang et al. 2004: 11x11 Gaussian window, sigma 1.5) of float RGB images in [0, 1], mean over
    channels."""
    import cv2

    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    if a.shape != b.shape:
        raise InputError(f"ssim: image shapes differ: {a.shape} vs {b.shape}")
    c1, c2 = 0.01 ** 2, 0.03 ** 2

    def blur(x: np.ndarray) -> np.ndarray:
        return cv2.GaussianBlur(x, (11, 11), 1.5, borderType=cv2.BORDER_REFLECT)

    mu_a, mu_b = blur(a), blur(b)
    saa = blur(a * a) - mu_a ** 2
    sbb = blur(b * b) - mu_b ** 2
    sab = blur(a * b) - mu_a * mu_b
    m = ((2 * mu_a * mu_b + c1) * (2 * sab + c2)) / ((mu_a ** 2 + mu_b ** 2 + c1) * (saa + sbb + c2))
    return float(m[5:-5, 5:-5].mean()) if min(a.shape[:2]) > 10 else float(m.mean())
