"""One entry, :func:`rasterize`, that renders 3D Gaussians with a chosen backend.

Conventions (the same for every backend, and the same as gsplat's ``rasterization``):

- ``viewmat`` is **world-to-camera** 4x4 in OpenCV axes (x right, y down, z forward); ``K`` is 3x3.
- A pixel ``(x, y)`` has its centre at ``(x + 0.5, y + 0.5)`` in the frame of ``K`` (COLMAP / gsplat).
- ``scales`` are standard deviations (not logs), ``quats`` are ``(w, x, y, z)`` (normalised here),
  ``opacities`` are in ``[0, 1]``. ``colors`` are RGB ``(N, 3)`` or, with ``sh_degree``, spherical harmonics
  ``(N, (d+1)^2, 3)`` whose value plus 0.5 (clamped at 0) is the colour, as in 3DGS.
- EWA splatting: the 2D covariance is ``J W S S^T W^T J^T + eps2d I`` (``eps2d = 0.3``, the 3DGS low-pass),
  with ``J`` evaluated at the mean clamped to 1.3x the field of view, as in 3DGS and gsplat.
- Compositing front to back in ascending camera depth: ``alpha = min(0.99, o exp(-sigma))``, Gaussians with
  ``alpha < 1/255`` are skipped, and a pixel stops before the Gaussian that would take its transmittance
  below ``1e-4`` (the INRIA rules). The background is added with the final transmittance.

Backends: ``"cpu"`` (tile-based numba kernels, :mod:`server.splat.cpu`), ``"torch"`` (plain vectorised torch
with autograd, :mod:`server.splat.torch_backend`, the comparison baseline), ``"reference"`` (dense, per pixel,
float64, :mod:`server.splat.reference`), ``"gsplat"`` (CUDA only, :mod:`server.splat.gsplat_backend`);
``"auto"`` picks gsplat when CUDA and gsplat are present, else ``"cpu"``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch

from shared.errors import InputError

ALPHA_MIN = 1.0 / 255.0
ALPHA_MAX = 0.99
T_MIN = 1e-4
EPS2D = 0.3
NEAR = 0.01
BACKENDS = ("auto", "cpu", "torch", "reference", "gsplat")

SH_C0 = 0.28209479177387814
SH_C1 = 0.4886025119029199
SH_C2 = (1.0925484305920792, -1.0925484305920792, 0.31539156525252005, -1.0925484305920792, 0.5462742152960396)
SH_C3 = (-0.5900435899266435, 2.890611442640554, -0.4570457994644658, 0.3731763325901154, -0.4570457994644658,
         1.445305721320277, -0.5900435899266435)


@dataclass
class Projected:
    """Gaussians projected to the image: only the visible ones (``ids`` into the input)."""

    ids: torch.Tensor  # (M,) long
    means2d: torch.Tensor  # (M, 2) pixels
    conics: torch.Tensor  # (M, 3) upper triangle (a, b, c) of the inverse 2D covariance
    depths: torch.Tensor  # (M,) camera z
    opacities: torch.Tensor  # (M,)
    colors: torch.Tensor  # (M, C)


@dataclass
class RenderResult:
    image: torch.Tensor  # (H, W, C)
    alpha: torch.Tensor  # (H, W)
    info: dict = field(default_factory=dict)  # "means2d" (visible, with grad), "ids", "backend"


def quat_to_rotmat(quats: torch.Tensor) -> torch.Tensor:
    """``(N, 4)`` quaternions ``(w, x, y, z)`` (any norm) to ``(N, 3, 3)`` rotations."""
    q = quats / quats.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    w, x, y, z = q.unbind(-1)
    return torch.stack([
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
    ], dim=-1).reshape(-1, 3, 3)


def eval_sh(degree: int, sh: torch.Tensor, dirs: torch.Tensor) -> torch.Tensor:
    """Real spherical harmonics of ``degree`` (0..3) with coefficients ``(N, K, C)`` at unit ``dirs`` (N, 3)."""
    out = SH_C0 * sh[:, 0]
    if degree < 1:
        return out
    x, y, z = (dirs[:, i:i + 1] for i in range(3))
    out = out - SH_C1 * y * sh[:, 1] + SH_C1 * z * sh[:, 2] - SH_C1 * x * sh[:, 3]
    if degree < 2:
        return out
    xx, yy, zz, xy, yz, xz = x * x, y * y, z * z, x * y, y * z, x * z
    out = (out + SH_C2[0] * xy * sh[:, 4] + SH_C2[1] * yz * sh[:, 5] + SH_C2[2] * (2 * zz - xx - yy) * sh[:, 6]
           + SH_C2[3] * xz * sh[:, 7] + SH_C2[4] * (xx - yy) * sh[:, 8])
    if degree < 3:
        return out
    return (out + SH_C3[0] * y * (3 * xx - yy) * sh[:, 9] + SH_C3[1] * xy * z * sh[:, 10]
            + SH_C3[2] * y * (4 * zz - xx - yy) * sh[:, 11] + SH_C3[3] * z * (2 * zz - 3 * xx - 3 * yy) * sh[:, 12]
            + SH_C3[4] * x * (4 * zz - xx - yy) * sh[:, 13] + SH_C3[5] * z * (xx - yy) * sh[:, 14]
            + SH_C3[6] * x * (xx - 3 * yy) * sh[:, 15])


def colors_from_sh(means: torch.Tensor, sh: torch.Tensor, degree: int, viewmat: torch.Tensor) -> torch.Tensor:
    """3DGS colour: SH at the view direction (camera centre to mean), plus 0.5, clamped at 0."""
    rot, trans = viewmat[:3, :3], viewmat[:3, 3]
    campos = -rot.T @ trans
    dirs = means - campos
    dirs = dirs / dirs.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    return torch.clamp_min(eval_sh(degree, sh, dirs) + 0.5, 0.0)


def project(means: torch.Tensor, quats: torch.Tensor, scales: torch.Tensor, viewmat: torch.Tensor,
            K: torch.Tensor, width: int, height: int, eps2d: float = EPS2D,
            near: float = NEAR) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """EWA projection (vectorised, differentiable): ``means2d, conics, depths, radii, valid`` for all N.

    ``radii`` is the 3-sigma radius in pixels; ``valid`` drops Gaussians behind the near plane, with a
    degenerate 2D covariance, or whose 3-sigma box misses the image."""
    rot, trans = viewmat[:3, :3], viewmat[:3, 3]
    pc = means @ rot.T + trans
    x, y, z = pc.unbind(-1)
    zs = torch.where(z > near, z, torch.ones_like(z))
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    tan_x, tan_y = 0.5 * width / fx, 0.5 * height / fy
    lim_xp, lim_xn = (width - cx) / fx + 0.3 * tan_x, cx / fx + 0.3 * tan_x
    lim_yp, lim_yn = (height - cy) / fy + 0.3 * tan_y, cy / fy + 0.3 * tan_y
    tx = zs * torch.minimum(torch.maximum(x / zs, -lim_xn), lim_xp)
    ty = zs * torch.minimum(torch.maximum(y / zs, -lim_yn), lim_yp)
    zero = torch.zeros_like(zs)
    J = torch.stack([fx / zs, zero, -fx * tx / (zs * zs), zero, fy / zs, -fy * ty / (zs * zs)], -1).reshape(-1, 2, 3)
    R = quat_to_rotmat(quats)
    M = R * scales[:, None, :]
    cov3d = M @ M.transpose(1, 2)
    T = J @ rot
    cov2d = T @ cov3d @ T.transpose(1, 2)
    a = cov2d[:, 0, 0] + eps2d
    b = cov2d[:, 0, 1]
    c = cov2d[:, 1, 1] + eps2d
    det = a * c - b * b
    dets = torch.where(det > 0, det, torch.ones_like(det))
    conics = torch.stack([c / dets, -b / dets, a / dets], -1)
    means2d = torch.stack([fx * x / zs + cx, fy * y / zs + cy], -1)
    mid = 0.5 * (a + c)
    lam = mid + torch.sqrt(torch.clamp_min(mid * mid - det, 0.1))
    radii = torch.ceil(3.0 * torch.sqrt(lam)).detach()
    mx, my = means2d[:, 0].detach(), means2d[:, 1].detach()
    valid = ((z > near) & (det > 0) & (mx + radii > 0) & (mx - radii < width) & (my + radii > 0)
             & (my - radii < height))
    return means2d, conics, z, radii, valid.detach()


def check_inputs(means: torch.Tensor, quats: torch.Tensor, scales: torch.Tensor, opacities: torch.Tensor,
                 colors: torch.Tensor, viewmat: torch.Tensor, K: torch.Tensor, width: int, height: int,
                 sh_degree: int | None) -> None:
    """Shapes and finiteness of the inputs (raises :class:`InputError` naming the bad one)."""
    n = means.shape[0] if means.ndim == 2 else -1
    checks = [("means", means, (n, 3)), ("quats", quats, (n, 4)), ("scales", scales, (n, 3)),
              ("opacities", opacities, (n,)), ("viewmat", viewmat, (4, 4)), ("K", K, (3, 3))]
    for name, t, shape in checks:
        if tuple(t.shape) != shape or n < 0:
            raise InputError(f"rasterize: {name} has shape {tuple(t.shape)}, expected {shape}")
    if sh_degree is None:
        if colors.ndim != 2 or colors.shape[0] != n:
            raise InputError(f"rasterize: colors has shape {tuple(colors.shape)}, expected ({n}, C)")
    elif colors.shape != (n, (sh_degree + 1) ** 2, 3) and not (
            colors.ndim == 3 and colors.shape[0] == n and colors.shape[1] >= (sh_degree + 1) ** 2):
        raise InputError(f"rasterize: SH colors have shape {tuple(colors.shape)}, expected ({n}, "
                         f"{(sh_degree + 1) ** 2}, 3) for sh_degree {sh_degree}")
    if width <= 0 or height <= 0:
        raise InputError(f"rasterize: image size must be positive, got {width}x{height}")
    for name, t in (("means", means), ("viewmat", viewmat), ("K", K)):
        if not bool(torch.isfinite(t).all()):
            raise InputError(f"rasterize: {name} contains NaN or infinite values")


def pick_backend(backend: str) -> str:
    """Resolve ``"auto"``: gsplat when CUDA and gsplat are present, else the CPU kernels."""
    if backend not in BACKENDS:
        raise InputError(f"unknown rasterizer backend {backend!r} (one of {', '.join(BACKENDS)})")
    if backend != "auto":
        return backend
    if torch.cuda.is_available():
        try:
            import gsplat  # noqa: F401

            return "gsplat"
        except ImportError:
            pass
    return "cpu"


def prepare(means: torch.Tensor, quats: torch.Tensor, scales: torch.Tensor, opacities: torch.Tensor,
            colors: torch.Tensor, viewmat: torch.Tensor, K: torch.Tensor, width: int, height: int,
            sh_degree: int | None = None, fused: bool = False) -> Projected:
    """Project and colour the Gaussians, keeping only the visible ones (differentiable). ``fused``: the same in
    numba kernels, one autograd node (:func:`server.splat.projection.prepare_fused`), instead of torch ops."""
    if fused:
        from server.splat.projection import prepare_fused

        return Projected(*prepare_fused(means, quats, scales, opacities, colors, viewmat, K, width, height,
                                        sh_degree))
    means2d, conics, depths, _, valid = project(means, quats, scales, viewmat, K, width, height)
    ids = torch.nonzero(valid).flatten()
    m = means.index_select(0, ids)
    if sh_degree is None:
        col = colors.index_select(0, ids)
    else:
        col = colors_from_sh(m, colors.index_select(0, ids), sh_degree, viewmat)
    return Projected(ids, means2d.index_select(0, ids), conics.index_select(0, ids), depths.index_select(0, ids),
                     opacities.index_select(0, ids), col)


def rasterize(means: torch.Tensor, quats: torch.Tensor, scales: torch.Tensor, opacities: torch.Tensor,
              colors: torch.Tensor, viewmat: torch.Tensor, K: torch.Tensor, width: int, height: int,
              sh_degree: int | None = None, background: torch.Tensor | None = None,
              backend: str = "auto") -> RenderResult:
    """Render one view; differentiable with respect to every tensor input (see the module docstring)."""
    check_inputs(means, quats, scales, opacities, colors, viewmat, K, width, height, sh_degree)
    name = pick_backend(backend)
    nch = 3 if sh_degree is not None else colors.shape[1]
    bg = background if background is not None else torch.zeros(nch, dtype=means.dtype, device=means.device)
    if name == "gsplat":
        from server.splat.gsplat_backend import render as gs_render

        return gs_render(means, quats, scales, opacities, colors, viewmat, K, width, height, sh_degree, bg)
    if name == "reference":
        from server.splat.reference import render as ref_render

        img, alpha = ref_render(means, quats, scales, opacities, colors, viewmat, K, width, height, sh_degree, bg)
        return RenderResult(img, alpha, {"backend": "reference"})
    p = prepare(means, quats, scales, opacities, colors, viewmat, K, width, height, sh_degree, fused=name == "cpu")
    if p.means2d.requires_grad:
        p.means2d.retain_grad()
    ran = name
    if name == "cpu":
        from server.splat.cpu import kernel_for, rasterize_2d

        ran = kernel_for(p.colors.shape[1])  # what composited (the projection was the numba one either way)
    else:
        from server.splat.torch_backend import rasterize_2d
    img, alpha = rasterize_2d(p.means2d, p.conics, p.opacities, p.colors, p.depths, bg.to(p.colors.dtype),
                              width, height)
    return RenderResult(img, alpha, {"backend": ran, "requested": name, "means2d": p.means2d, "ids": p.ids})

