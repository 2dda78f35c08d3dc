"""The Gaussian splat model and its initialisation from a fused point cloud.

Parameters follow gsplat / INRIA 3DGS: ``means`` (N, 3), ``scales`` as **log** standard deviations (N, 3),
``quats`` ``(w, x, y, z)`` unnormalised (N, 4), ``opacities`` as **logits** (N,), ``sh0`` (N, 1, 3) and
``shN`` (N, (d+1)^2 - 1, 3) spherical-harmonic coefficients.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from shared.errors import InputError

SH_C0 = 0.28209479177387814
PARAM_NAMES = ("means", "scales", "quats", "opacities", "sh0", "shN")


def rgb_to_sh(rgb: np.ndarray | torch.Tensor) -> np.ndarray | torch.Tensor:
    """Colour to the DC coefficient (so that ``SH_C0 * sh0 + 0.5 = rgb``)."""
    return (rgb - 0.5) / SH_C0


def sh_to_rgb(sh: np.ndarray | torch.Tensor) -> np.ndarray | torch.Tensor:
    return sh * SH_C0 + 0.5


@dataclass
class Gaussians:
    """A set of 3D Gaussians; every field is a leaf tensor that may require grad."""

    means: torch.Tensor
    scales: torch.Tensor
    quats: torch.Tensor
    opacities: torch.Tensor
    sh0: torch.Tensor
    shN: torch.Tensor

    def __len__(self) -> int:
        return int(self.means.shape[0])

    @property
    def sh_degree(self) -> int:
        """Largest SH degree the coefficients hold."""
        return int(round((self.shN.shape[1] + 1) ** 0.5)) - 1

    def params(self) -> dict[str, torch.Tensor]:
        return {k: getattr(self, k) for k in PARAM_NAMES}

    def requires_grad_(self, flag: bool = True) -> Gaussians:
        for t in self.params().values():
            t.requires_grad_(flag)
        return self

    def detach(self) -> Gaussians:
        return Gaussians(**{k: v.detach().clone() for k, v in self.params().items()})

    def subset(self, keep: torch.Tensor) -> Gaussians:
        return Gaussians(**{k: v.detach()[keep].clone() for k, v in self.params().items()})

    def render_args(self, degree: int | None = None) -> tuple[torch.Tensor, ...]:
        """``means, quats, scales, opacities, sh`` as :func:`server.splat.rasterize.rasterize` takes them."""
        d = self.sh_degree if degree is None else min(degree, self.sh_degree)
        sh = torch.cat([self.sh0, self.shN[:, :(d + 1) ** 2 - 1]], 1)
        return self.means, self.quats, torch.exp(self.scales), torch.sigmoid(self.opacities), sh

    def check(self, name: str = "gaussians") -> None:
        n = len(self)
        shapes = {"means": (n, 3), "scales": (n, 3), "quats": (n, 4), "opacities": (n,), "sh0": (n, 1, 3)}
        for k, shape in shapes.items():
            if tuple(getattr(self, k).shape) != shape:
                raise InputError(f"{name}: {k} has shape {tuple(getattr(self, k).shape)}, expected {shape}")
        if self.shN.ndim != 3 or self.shN.shape[0] != n or self.shN.shape[2] != 3:
            raise InputError(f"{name}: shN has shape {tuple(self.shN.shape)}, expected ({n}, K, 3)")
        for k, v in self.params().items():
            if not bool(torch.isfinite(v).all()):
                raise InputError(f"{name}: {k} contains NaN or infinite values")


def downsample(points: np.ndarray, budget: int, confidence: np.ndarray | None = None, seed: int = 0,
               spacing: np.ndarray | None = None) -> np.ndarray:
    """Indices of at most ``budget`` points: a voxel grid keeps the most confident point per cell (so the cloud
    stays spread out), the cell size found by bisection; ties and the last few are settled by confidence.

    ``spacing`` (one positive value per point, e.g. its distance to the nearest camera): cells grow with it, in
    octaves (a point whose spacing is twice another's sits in a grid of cells twice as wide), so the points keep the
    density the views see them at rather than one density in the world."""
    n = len(points)
    if n <= budget:
        return np.arange(n)
    conf = np.ones(n) if confidence is None else np.asarray(confidence, np.float64)
    rng = np.random.default_rng(seed)
    conf = conf + 1e-9 * rng.random(n)
    by_conf = np.argsort(-conf, kind="stable")
    pts = np.asarray(points, np.float64)[by_conf]
    if spacing is None:
        level = np.zeros(len(pts), np.int64)
    else:
        sp = np.asarray(spacing, np.float64).reshape(-1)
        if len(sp) != n or not np.all(np.isfinite(sp)) or not np.all(sp > 0):
            raise InputError("downsample: spacing must be finite, positive, one per point")
        level = np.round(np.log2(sp[by_conf] / np.median(sp))).astype(np.int64)
        level -= level.min()
    unit = np.exp2(level)[:, None]
    lo_, hi_ = pts.min(0), pts.max(0)
    lo, hi = 0.0, float(np.max(hi_ - lo_)) + 1e-9
    best = by_conf[:budget]
    for _ in range(30):
        size = 0.5 * (lo + hi)
        cells = np.floor((pts - lo_) / (size * unit)).astype(np.int64)
        dims = cells.max(0) + 1
        key = ((level * dims[0] + cells[:, 0]) * dims[1] + cells[:, 1]) * dims[2] + cells[:, 2]
        _, first = np.unique(key, return_index=True)
        kept = by_conf[np.sort(first)]  # most confident per cell, ordered by confidence
        if len(kept) >= budget:
            best = kept[:budget]
            lo = size
        else:
            hi = size
        if hi - lo < 1e-3 * hi:
            break
    return np.sort(best)


def init_from_points(points: np.ndarray, colors: np.ndarray | None = None, confidence: np.ndarray | None = None,
                     max_gaussians: int = 100_000, sh_degree: int = 3, init_opacity: float = 0.1,
                     seed: int = 0, name: str = "points", sizes: np.ndarray | None = None,
                     spacing: np.ndarray | None = None) -> Gaussians:
    """Gaussians at the points of a fused cloud: colours from the points, isotropic scales from the mean distance
    to the 3 nearest neighbours (or ``sizes``, one standard deviation per point), identity rotations, opacity
    ``init_opacity``; down-sampled to ``max_gaussians`` with :func:`downsample` (confidence-aware; ``spacing``
    scales its cells per point)."""
    from scipy.spatial import cKDTree

    pts = np.asarray(points, np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise InputError(f"{name}: expected Nx3 points, got shape {pts.shape}")
    if len(pts) == 0:
        raise InputError(f"{name}: the point cloud is empty")
    if not np.all(np.isfinite(pts)):
        raise InputError(f"{name}: {int((~np.isfinite(pts)).any(1).sum())} points contain NaN or infinite values")
    cols = np.full((len(pts), 3), 0.5) if colors is None else np.asarray(colors, np.float64)
    if cols.shape != pts.shape or not np.all(np.isfinite(cols)):
        raise InputError(f"{name}: colours must be finite and Nx3 like the points, got shape {cols.shape}")
    if cols.max(initial=0) > 1.0:
        cols = cols / 255.0
    if confidence is not None:
        confidence = np.asarray(confidence, np.float64).reshape(-1)
        if len(confidence) != len(pts) or not np.all(np.isfinite(confidence)):
            raise InputError(f"{name}: confidence must be finite with one value per point")
    if max_gaussians < 1:
        raise InputError(f"max_gaussians must be positive, got {max_gaussians}")
    if sizes is not None:
        sizes = np.asarray(sizes, np.float64).reshape(-1)
        if len(sizes) != len(pts) or not np.all(np.isfinite(sizes)) or not np.all(sizes > 0):
            raise InputError(f"{name}: sizes must be finite, positive, one per point")
    keep = downsample(pts, max_gaussians, confidence, seed, spacing)
    pts, cols = pts[keep], cols[keep]
    if sizes is not None:
        nn = sizes[keep]
    elif len(pts) > 1:
        k = min(4, len(pts))
        d, _ = cKDTree(pts).query(pts, k=k)
        nn = np.sqrt((d[:, 1:] ** 2).mean(1))
        pos = nn[nn > 0]
        nn = np.maximum(nn, pos.min() if len(pos) else 1e-3)
    else:
        nn = np.full(1, 0.01)
    n = len(pts)
    f32 = torch.float32
    n_rest = (sh_degree + 1) ** 2 - 1
    logit = float(np.log(init_opacity / (1 - init_opacity)))
    return Gaussians(
        means=torch.tensor(pts, dtype=f32),
        scales=torch.tensor(np.log(np.repeat(nn[:, None], 3, 1)), dtype=f32),
        quats=torch.tensor(np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)), dtype=f32),
        opacities=torch.full((n,), logit, dtype=f32),
        sh0=torch.tensor(rgb_to_sh(cols)[:, None, :], dtype=f32),
        shN=torch.zeros((n, n_rest, 3), dtype=f32),
    )
