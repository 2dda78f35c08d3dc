"""Training: Adam with per-parameter learning rates, L1 + D-SSIM (lambda 0.2), an optional densify/prune
strategy (:class:`DensifyStrategy`), optional camera refinement, progress (:mod:`shared.progress`), and a seed
that makes runs repeatable (the CPU kernels are deterministic: each tile is summed by one thread, in a fixed order)."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import torch
import torch.nn.functional as F

from server.splat.model import Gaussians
from server.splat.rasterize import rasterize

# ------------------------------------------------------------------------------------------- losses


def _gauss_1d(size: int = 11, sigma: float = 1.5, dtype: torch.dtype = torch.float32,
              device: torch.device | None = None) -> torch.Tensor:
    x = torch.arange(size, dtype=dtype, device=device) - size // 2
    g = torch.exp(-x * x / (2 * sigma * sigma))
    return g / g.sum()


def ssim_torch(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """SSIM of two ``(H, W, C)`` images (11x11 Gaussian window, sigma 1.5, separable; 'valid' borders like the
    3DGS code's padding-free interior) as a differentiable scalar."""
    c = a.shape[-1]
    x = torch.stack([a, b, a * a, b * b, a * b]).permute(0, 3, 1, 2).reshape(1, 5 * c, *a.shape[:2])
    g = _gauss_1d(dtype=a.dtype, device=a.device)
    x = F.conv2d(x, g.reshape(1, 1, 1, -1).repeat(5 * c, 1, 1, 1), groups=5 * c)
    x = F.conv2d(x, g.reshape(1, 1, -1, 1).repeat(5 * c, 1, 1, 1), groups=5 * c)
    mu_a, mu_b, saa, sbb, sab = x.reshape(5, c, *x.shape[2:])
    saa, sbb, sab = saa - mu_a * mu_a, sbb - mu_b * mu_b, sab - mu_a * mu_b
    c1, c2 = 0.01 ** 2, 0.03 ** 2
    m = ((2 * mu_a * mu_b + c1) * (2 * sab + c2)) / ((mu_a * mu_a + mu_b * mu_b + c1) * (saa + sbb + c2))
    return m.mean()


def photometric_loss(render: torch.Tensor, target: torch.Tensor, ssim_lambda: float = 0.2) -> torch.Tensor:
    """``(1 - lambda) L1 + lambda (1 - SSIM)``, the 3DGS loss: on the CPU the numba kernels with the gradient by
    hand (:mod:`server.splat.loss`), elsewhere (CUDA) :func:`photometric_loss_torch`."""
    if render.device.type == "cpu" and ssim_lambda > 0:
        from server.splat.loss import photometric_loss_fused

        return photometric_loss_fused(render, target, ssim_lambda)
    return photometric_loss_torch(render, target, ssim_lambda)


def photometric_loss_torch(render: torch.Tensor, target: torch.Tensor, ssim_lambda: float = 0.2) -> torch.Tensor:
    """The same loss in torch ops with autograd (the reference of :mod:`server.splat.loss`, and the CUDA path)."""
    l1 = (render - target).abs().mean()
    if ssim_lambda <= 0:
        return l1
    return (1 - ssim_lambda) * l1 + ssim_lambda * (1 - ssim_torch(render, target))


# ------------------------------------------------------------------------------------------- poses


def so3_exp(w: torch.Tensor) -> torch.Tensor:
    """Rodrigues: axis-angle ``(3,)`` to a rotation (smooth at zero)."""
    theta2 = (w * w).sum()
    theta = torch.sqrt(theta2 + 1e-24)
    zero = torch.zeros((), dtype=w.dtype, device=w.device)
    W = torch.stack([torch.stack([zero, -w[2], w[1]]), torch.stack([w[2], zero, -w[0]]),
                     torch.stack([-w[1], w[0], zero])])
    small = theta2 < 1e-8
    a = torch.where(small, 1 - theta2 / 6, torch.sin(theta) / theta)
    b = torch.where(small, 0.5 - theta2 / 24, (1 - torch.cos(theta)) / (theta2 + 1e-24))
    return torch.eye(3, dtype=w.dtype, device=w.device) + a * W + b * (W @ W)


def refine_c2w(c2w: torch.Tensor, delta: torch.Tensor) -> torch.Tensor:
    """``c2w @ [exp(delta[:3]) | delta[3:]]``: a small correction in the camera's own frame."""
    upd = torch.eye(4, dtype=c2w.dtype, device=c2w.device)
    upd = torch.cat([torch.cat([so3_exp(delta[:3]), delta[3:, None]], 1), upd[3:]], 0)
    return c2w @ upd


def correct_c2w(c2w: torch.Tensor, delta: torch.Tensor) -> torch.Tensor:
    """A training pose's correction in the world frame: the rotation turned by ``exp(delta[:3])`` about the camera
    centre, the centre moved by ``delta[3:]`` (so corrections of cameras that face different ways interpolate)."""
    top = torch.cat([so3_exp(delta[:3]) @ c2w[:3, :3], (c2w[:3, 3] + delta[3:])[:, None]], 1)
    return torch.cat([top, c2w[3:]], 0)


def correction_knots(indices: list[int], span: int) -> np.ndarray:
    """Where the training poses' corrections live along the flight (dataset indices): one per training view
    (``span`` 0), else every ``span`` frames from the first training view past the last."""
    idx = np.asarray(indices)
    if len(idx) and idx.min() < 0:
        raise ValueError("camera refinement needs each view's dataset index")
    if span <= 0:
        return np.unique(idx)
    return np.arange(idx.min(), idx.max() + span, span)


def correction_at(knots: np.ndarray, deltas: torch.Tensor, index: int) -> torch.Tensor:
    """The correction at dataset ``index``: linear between its two neighbouring knots, the end knot's past the
    ends."""
    if len(knots) == 1:
        return deltas[0]
    k = int(np.clip(np.searchsorted(knots, index, side="right") - 1, 0, len(knots) - 2))
    w = float(np.clip((index - knots[k]) / (knots[k + 1] - knots[k]), 0.0, 1.0))
    return (1 - w) * deltas[k] + w * deltas[k + 1]


def viewmat_of(c2w: torch.Tensor) -> torch.Tensor:
    """World-to-camera of a rigid camera-to-world (differentiable)."""
    r, t = c2w[:3, :3], c2w[:3, 3]
    top = torch.cat([r.T, (-r.T @ t)[:, None]], 1)
    return torch.cat([top, torch.tensor([[0.0, 0.0, 0.0, 1.0]], dtype=c2w.dtype, device=c2w.device)], 0)


# --------------------------------------------------------------------------------------- optimiser


def make_optimizer(g: Gaussians, lrs: dict[str, float]) -> torch.optim.Adam:
    """Adam, one group per parameter; torch's fused kernel (one pass per tensor: 4.2 ms against 11.5 ms for the
    per-tensor loop at 50k Gaussians on 2 cores, CPU time)."""
    groups = [{"params": [p], "lr": lrs[k], "name": k} for k, p in g.params().items() if k in lrs and p.numel()]
    return torch.optim.Adam(groups, eps=1e-15, fused=True)


def _replace_params(g: Gaussians, opt: torch.optim.Adam, fn) -> None:
    """Apply ``fn(name, tensor, is_state) -> tensor`` to every parameter and its Adam moments."""
    for group in opt.param_groups:
        old = group["params"][0]
        name = group["name"]
        state = opt.state.pop(old, None)
        new = torch.nn.Parameter(fn(name, old.detach(), False), requires_grad=True)
        group["params"][0] = new
        if state:
            for k in ("exp_avg", "exp_avg_sq"):
                state[k] = fn(name, state[k], True)
            opt.state[new] = state
        setattr(g, name, new)
    for name, t in g.params().items():
        if not any(gr["name"] == name for gr in opt.param_groups):
            setattr(g, name, fn(name, t.detach(), False))


@dataclass
class DensifyStrategy:
    """3DGS adaptive density control, small: accumulate the screen-space gradient norm of each Gaussian's
    mean (pixels, scaled by half the image size as gsplat does); every ``refine_every`` steps between
    ``refine_start`` and ``refine_stop`` clone small and split large Gaussians whose mean norm exceeds
    ``grow_grad2d``, prune those with opacity under ``prune_opa`` (and, once an opacity reset has passed, those
    larger than ``prune_scale3d`` of the scene, as gsplat: before it, that rule would drop the coverage fill's
    deliberately large Gaussians), keep at most ``max_gaussians``; reset opacities every ``reset_every`` steps."""

    grow_grad2d: float = 0.0002
    grow_scale3d: float = 0.01
    prune_opa: float = 0.005
    prune_scale3d: float = 0.1
    refine_start: int = 100
    refine_stop: int = 10_000
    refine_every: int = 100
    reset_every: int = 3000
    max_gaussians: int = 200_000
    _grad: torch.Tensor | None = field(default=None, repr=False)
    _count: torch.Tensor | None = field(default=None, repr=False)

    def step_post_backward(self, step: int, g: Gaussians, opt: torch.optim.Adam, info: dict, width: int,
                           height: int, scene_scale: float, generator: torch.Generator) -> dict:
        n = len(g)
        dev = g.means.device
        if self._grad is None or len(self._grad) != n:
            self._grad, self._count = torch.zeros(n, device=dev), torch.zeros(n, device=dev)
        m2d = info.get("means2d")
        if m2d is not None and m2d.grad is not None and step < self.refine_stop:
            # the retained tensor's gradient (gsplat's has a camera axis and a row per Gaussian: "rows" picks the
            # visible ones, which "ids" names; the CPU backends hold the visible rows only)
            gr = m2d.grad.detach().reshape(-1, 2)
            if info.get("rows") is not None:
                gr = gr.index_select(0, info["rows"])
            gr = gr.clone()
            gr[:, 0] *= width / 2
            gr[:, 1] *= height / 2
            ids = info["ids"]
            self._grad.index_add_(0, ids, gr.norm(dim=-1).to(self._grad.dtype))
            self._count.index_add_(0, ids, torch.ones(len(ids), device=dev))
        out = {}
        if self.refine_start <= step < self.refine_stop and step % self.refine_every == 0 and step > 0:
            out = self._refine(g, opt, scene_scale, generator, step)
            self._grad = self._count = None
        if self.reset_every and step % self.reset_every == 0 and 0 < step < self.refine_stop:
            self._reset_opacity(g, opt)
        return out

    def _refine(self, g: Gaussians, opt: torch.optim.Adam, scene_scale: float, gen: torch.Generator,
                step: int) -> dict:
        avg = self._grad / self._count.clamp_min(1)
        high = avg > self.grow_grad2d
        smax = torch.exp(g.scales.detach()).max(-1).values
        small = smax <= self.grow_scale3d * scene_scale
        room = max(0, self.max_gaussians - len(g))
        clone = high & small
        split = high & ~small
        for mask in (clone, split):  # respect the budget: keep the strongest candidates
            if int(mask.sum()) > room:
                idx = torch.nonzero(mask).flatten()
                keep = idx[torch.argsort(avg[idx], descending=True)[:room]]
                mask.zero_()
                mask[keep] = True
            room -= int(mask.sum()) * (1 if mask is clone else 1)
        n_clone, n_split = int(clone.sum()), int(split.sum())
        if n_clone:
            sel = torch.nonzero(clone).flatten()
            _replace_params(g, opt, lambda k, t, st: torch.cat([t, torch.zeros_like(t[sel]) if st else t[sel]]))
        if n_split:
            sel = torch.nonzero(split).flatten()
            from server.splat.rasterize import quat_to_rotmat

            sc = torch.exp(g.scales.detach()[sel])
            rot = quat_to_rotmat(g.quats.detach()[sel])
            noise = torch.randn(2, len(sel), 3, generator=gen).to(sc.device)  # the seeded CPU generator
            samples = (rot @ (noise * sc)[..., None]).squeeze(-1)

            def grow(k: str, t: torch.Tensor, st: bool) -> torch.Tensor:
                if st:
                    return torch.cat([t, torch.zeros_like(t[sel])])
                if k == "means":
                    t = t.clone()
                    new = t[sel] + samples[1]
                    t[sel] = t[sel] + samples[0]
                    return torch.cat([t, new])
                if k == "scales":
                    t = t.clone()
                    t[sel] = torch.log(sc / 1.6)
                    return torch.cat([t, t[sel]])
                return torch.cat([t, t[sel]])

            _replace_params(g, opt, grow)
        opa = torch.sigmoid(g.opacities.detach())
        prune = opa < self.prune_opa
        if self.reset_every and step > self.reset_every:  # large ones only once a reset has let them fade
            prune |= torch.exp(g.scales.detach()).max(-1).values > self.prune_scale3d * scene_scale
        n_prune = int(prune.sum())
        if n_prune:
            keep = torch.nonzero(~prune).flatten()
            _replace_params(g, opt, lambda k, t, st: t[keep].clone())
        return {"cloned": n_clone, "split": n_split, "pruned": n_prune, "gaussians": len(g)}

    def _reset_opacity(self, g: Gaussians, opt: torch.optim.Adam) -> None:
        cap = float(math.log(0.01 / 0.99))

        def reset(k: str, t: torch.Tensor, st: bool) -> torch.Tensor:
            if k != "opacities":
                return t
            return torch.zeros_like(t) if st else torch.clamp_max(t, cap)

        _replace_params(g, opt, reset)


# ------------------------------------------------------------------------------------------ pruning


def contributions(g: Gaussians, views: list[View], c2ws: list[torch.Tensor | None] | None = None,
                  backend: str = "auto", gradient: bool = False) -> torch.Tensor:
    """Each Gaussian's blending weight ``alpha T`` summed over every pixel of ``views`` (the pixels' share of
    its colour, as in LightGaussian's global significance): the gradient of the rendered images' sum with
    respect to plain, constant per-Gaussian colours, one forward and backward pass per view; on the CPU backend the
    same sums from a forward-only kernel (:func:`server.splat.cpu.blend_weights`), unless ``gradient`` (the tests and
    ``benchmarks/contributions.py`` compare the two routes on the same kernels)."""
    from server.splat.rasterize import pick_backend, prepare

    means, quats, scales, opac, _ = (t.detach() for t in g.render_args(0))
    total = torch.zeros(len(g), dtype=torch.float64, device=means.device)
    fast = not gradient and pick_backend(backend) == "cpu" and means.dtype == torch.float32
    for k, v in enumerate(views):
        c2w = v.c2w if c2ws is None or c2ws[k] is None else c2ws[k]
        m = viewmat_of(c2w.to(torch.float64)).to(means.dtype)
        if fast:  # the CPU kernels' forward-only twin (tests compare the two)
            from server.splat.cpu import blend_weights

            with torch.no_grad():
                p = prepare(means, quats, scales, opac, torch.zeros(len(g), 3, dtype=means.dtype), m, v.K, v.width,
                            v.height, fused=True)
            w = blend_weights(*(t.numpy() for t in (p.means2d, p.conics, p.opacities, p.depths)), v.width, v.height)
            total.index_add_(0, p.ids, torch.from_numpy(w).to(torch.float64))
            continue
        ones = torch.ones(len(g), 3, dtype=means.dtype, device=means.device, requires_grad=True)
        res = rasterize(means, quats, scales, opac, ones, m, v.K, v.width, v.height, backend=backend)
        res.image[..., 0].sum().backward()
        total += ones.grad[:, 0].to(torch.float64)
    return total


def prune_to_mass(g: Gaussians, opt: torch.optim.Adam, weight: torch.Tensor, mass: float) -> dict:
    """Keep the fewest Gaussians whose ``weight`` (:func:`contributions`) adds up to ``mass`` of the total, the
    rest removed from ``g`` and from Adam's moments; returns the counts."""
    order = torch.argsort(weight, descending=True)
    csum = torch.cumsum(weight[order], 0)
    n = len(g)
    n_keep = n if float(csum[-1]) <= 0 else min(n, int(torch.searchsorted(csum, mass * csum[-1])) + 1)
    if n_keep < n:
        keep = torch.sort(order[:n_keep]).values
        _replace_params(g, opt, lambda k, t, st: t[keep].clone())
    return {"pruned": n - n_keep, "gaussians": n_keep, "mass": mass}


# ------------------------------------------------------------------------------------------ training


@dataclass
class View:
    """One posed image: OpenCV camera-to-world ``c2w`` (4x4 float64 tensor), intrinsics, target image."""

    name: str
    image: torch.Tensor  # (H, W, 3) float32
    K: torch.Tensor  # (3, 3) float32
    c2w: torch.Tensor  # (4, 4) float64
    index: int = -1  # position in the dataset

    @property
    def width(self) -> int:
        return int(self.image.shape[1])

    @property
    def height(self) -> int:
        return int(self.image.shape[0])


def render_view(g: Gaussians, view: View, c2w: torch.Tensor | None = None, degree: int | None = None,
                background: torch.Tensor | None = None, backend: str = "auto"):
    """Render ``g`` from ``view``'s camera (or ``c2w``); returns :class:`server.splat.rasterize.RenderResult`."""
    m = viewmat_of((view.c2w if c2w is None else c2w).to(torch.float64)).to(torch.float32)
    means, quats, scales, opac, sh = g.render_args(degree)
    return rasterize(means, quats, scales, opac, sh, m, view.K, view.width, view.height,
                     sh_degree=min(g.sh_degree, degree if degree is not None else g.sh_degree),
                     background=background, backend=backend)


def default_lrs(scene_scale: float) -> dict[str, float]:
    """gsplat's defaults (means scaled by the scene radius)."""
    return {"means": 1.6e-4 * scene_scale, "scales": 5e-3, "quats": 1e-3, "opacities": 5e-2, "sh0": 2.5e-3,
            "shN": 2.5e-3 / 20}


def fit(g: Gaussians, views: list[View], iterations: int, lrs: dict[str, float], scene_scale: float,
        seed: int = 0, ssim_lambda: float = 0.2, sh_degree: int | None = None, sh_every: int | None = None,
        strategy: DensifyStrategy | None = None, refine_cameras: bool = False, camera_lr: float = 1e-4,
        camera_span: int = 0, camera_rot_lr: float | None = None,
        means_lr_final: float = 0.01, lr_final: float = 1.0, background: torch.Tensor | None = None,
        backend: str = "auto", progress: bool = True, step0: int = 0, schedule: int | None = None,
        coarse_factor: int = 2, coarse_fraction: float = 0.0, prune_mass: float = 0.0,
        prune_at: float = 0.5) -> dict:
    """Optimise ``g`` in place on ``views``; returns curves, timings and (when refined) the camera corrections.

    ``refine_cameras``: the training poses are optimised too, at ``camera_lr`` (their rotations at
    ``camera_rot_lr``, default the same), as world-frame corrections
    (:func:`correct_c2w`) on knots along the flight (:func:`correction_knots`: one per view, or every
    ``camera_span`` frames with each view's interpolated between its two, so views seen once or never share their
    neighbours' steps); ``camera_knots`` and ``camera_deltas`` in the result.

    Learning rates decay exponentially over the run: the means' to ``means_lr_final`` of their start (as 3DGS),
    every other group's to ``lr_final`` of its start (1.0: constant, as 3DGS). A run that continues an earlier one
    (a warm start) runs ``iterations`` steps from step ``step0`` of a ``schedule``-step run (default
    ``step0 + iterations``): its learning rates and SH degree start where that run's would be at ``step0``.

    Coarse to fine: the first ``coarse_fraction`` of the run's steps render and compare the views box-filtered by
    ``coarse_factor`` (a quarter of the pixels at 2), the rest at full resolution; views under 16 pixels a side once
    filtered stay at full resolution.

    Pruning: with ``0 < prune_mass < 1``, at step ``prune_at`` of the schedule the Gaussians are ranked by their
    blending weight over the training views (:func:`contributions`, at the coarse steps' resolution) and only the
    fewest that carry ``prune_mass`` of it train on (:func:`prune_to_mass`); an event in ``events`` says how many.
    Where there are more training views than steps before ``prune_at`` (a mission, each view drawn about once) the
    pass over them would cost more than the pruning saves (warehouse:0: 22 s for 784 views, against 4.8 s saved):
    it is skipped, and the event says so; so is it where a continued run (``step0``) starts at or past it."""
    from shared.progress import progress as make_bar

    torch.manual_seed(seed)
    gen = torch.Generator().manual_seed(seed)
    rng = np.random.default_rng(seed)
    # gsplat trains on the GPU: parameters, Adam's moments, views and background live there for the whole run
    # (one copy in, one out), not copied per call
    dev = torch.device("cuda") if backend == "gsplat" else g.means.device
    host = g.means.device
    views = [View(v.name, v.image.to(dev), v.K.to(dev), v.c2w.to(dev), v.index) for v in views] \
        if dev != host else views
    if background is not None:
        background = background.to(dev)
    g.requires_grad_(True)
    for k in g.params():
        setattr(g, k, torch.nn.Parameter(getattr(g, k).detach().to(dev).clone()))
    opt = make_optimizer(g, lrs)
    knots = correction_knots([v.index for v in views], camera_span) if refine_cameras else np.zeros(1, int)
    rot = torch.zeros(len(knots), 3, dtype=torch.float64, requires_grad=True, device=dev)
    shift = torch.zeros(len(knots), 3, dtype=torch.float64, requires_grad=True, device=dev)
    cam_opt = torch.optim.Adam([{"params": [rot], "lr": camera_lr if camera_rot_lr is None else camera_rot_lr},
                                {"params": [shift], "lr": camera_lr}]) if refine_cameras else None
    max_deg = g.sh_degree if sh_degree is None else min(sh_degree, g.sh_degree)
    total = schedule or step0 + iterations
    sh_every = sh_every or max(1, total // (max_deg + 1))
    decay = means_lr_final ** (1.0 / max(1, total))
    decay_rest = lr_final ** (1.0 / max(1, total))
    for group in opt.param_groups:
        group["lr"] *= (decay if group["name"] == "means" else decay_rest) ** step0
    n_coarse, coarse_steps = (int(coarse_fraction * total) if coarse_factor > 1 else 0), 0
    # a continued run (warm start) prunes only where at least one of its own steps comes first: the Gaussians it
    # added to the warm model are weighed after they have trained, not as they were initialised
    prune_step = int(prune_at * total) if 0 < prune_mass < 1 and int(prune_at * total) > step0 else -1
    losses, psnrs, t_render, events = [], [], 0.0, []
    order: list[int] = []
    t0 = time.perf_counter()
    bar = make_bar(range(iterations), desc="train", unit="it", enabled=progress)
    for step in bar:
        if not order:
            order = list(rng.permutation(len(views)))
        if step0 + step == prune_step and len(views) > prune_step:
            events.append({"step": prune_step, "pruned": 0, "gaussians": len(g), "mass": prune_mass, "seconds": 0.0,
                           "skipped": f"{len(views)} training views, more than the {prune_step} steps before "
                                      "pruning: a pass over them would cost more than it saves"})
        elif step0 + step == prune_step:
            t1 = time.perf_counter()
            seen = [downscaled(u, coarse_factor) if min(u.width, u.height) >= 16 * coarse_factor else u
                    for u in views]
            c2ws = [correct_c2w(u.c2w, correction_at(knots, torch.cat([rot, shift], 1), u.index)).detach()
                    if refine_cameras else None for u in views]
            ev = prune_to_mass(g, opt, contributions(g, seen, c2ws, backend), prune_mass)
            events.append({"step": step0 + step, **ev, "seconds": time.perf_counter() - t1})
        v = views[order.pop()]
        if step0 + step < n_coarse and min(v.width, v.height) >= 16 * coarse_factor:
            v = downscaled(v, coarse_factor)  # per step, not kept: a mission's views would take a quarter more memory
            coarse_steps += 1
        deg = min(max_deg, (step0 + step) // sh_every)
        c2w = correct_c2w(v.c2w, correction_at(knots, torch.cat([rot, shift], 1), v.index)) if refine_cameras \
            else None
        t1 = time.perf_counter()
        res = render_view(g, v, c2w, deg, background, backend)
        loss = photometric_loss(res.image, v.image, ssim_lambda)
        opt.zero_grad(set_to_none=True)
        if cam_opt:
            cam_opt.zero_grad(set_to_none=True)
        loss.backward()
        t_render += time.perf_counter() - t1
        opt.step()
        if cam_opt:
            cam_opt.step()
        for group in opt.param_groups:
            group["lr"] *= decay if group["name"] == "means" else decay_rest
        if strategy is not None:
            ev = strategy.step_post_backward(step0 + step + 1, g, opt, res.info, v.width, v.height, scene_scale, gen)
            if ev:
                events.append({"step": step0 + step + 1, **ev})
        losses.append(float(loss.detach()))
        with torch.no_grad():  # the training view's PSNR at this step (before the update), for the curves
            mse = float(((res.image.clamp(0, 1) - v.image) ** 2).mean())
        psnrs.append(10 * math.log10(1 / max(mse, 1e-12)))
        if progress and step % 10 == 0:
            bar.set_postfix(loss=f"{np.mean(losses[-10:]):.4f}", n=len(g))
    bar.close()
    seconds = time.perf_counter() - t0
    g.requires_grad_(False)
    for k in g.params():
        setattr(g, k, getattr(g, k).detach().to(host))
    return {"loss": losses, "psnr": psnrs, "seconds": seconds, "render_seconds": t_render,
            "it_per_s": iterations / seconds if seconds > 0 else 0.0, "events": events,
            "coarse_steps": coarse_steps, "pruning": next((e for e in events if "mass" in e), None),
            "camera_deltas": torch.cat([rot, shift], 1).detach().cpu().numpy().tolist() if refine_cameras else None,
            "camera_knots": knots.tolist() if refine_cameras else None}


def downscaled(view: View, factor: int) -> View:
    """``view`` box-filtered by an integer ``factor``, its intrinsics scaled the way
    :meth:`shared.camera.Camera.scaled_to` scales them (pixel-edge origin: ``fx, cx`` times ``w' / w``)."""
    if factor <= 1:
        return view
    h, w = view.height // factor, view.width // factor
    img = F.avg_pool2d(view.image[: h * factor, : w * factor].permute(2, 0, 1)[None], factor)[0].permute(1, 2, 0)
    s = torch.tensor([w / view.width, h / view.height, 1.0], dtype=view.K.dtype, device=view.K.device)
    return View(view.name, img.contiguous(), view.K * s[:, None], view.c2w, view.index)


def refine_pose(g: Gaussians, view: View, c2w: torch.Tensor, steps: int = 100, lr: float = 2e-3,
                ssim_lambda: float = 0.2, degree: int | None = None, background: torch.Tensor | None = None,
                backend: str = "auto", coarse_factor: int = 2, coarse_fraction: float = 0.6, patience: int = 0
                ) -> tuple[torch.Tensor, dict]:
    """Test-time pose refinement with the Gaussians frozen (InstantSplat): Adam on an se(3) correction of
    ``c2w`` minimising the photometric loss against ``view.image``; returns the refined pose and a note.

    Coarse to fine: the first ``coarse_fraction`` of the steps run on the image box-filtered by
    ``coarse_factor`` (cheaper, and a wider basin), the rest at full resolution, where the best step is kept.
    ``patience`` > 0: a stage ends once that many steps in a row did not lower its loss below its best so far
    (the note's ``steps_run`` counts the steps taken)."""
    gf = g.detach()
    delta = torch.zeros(6, dtype=torch.float64, requires_grad=True)
    opt = torch.optim.Adam([delta], lr=lr)
    small = min(view.width, view.height) < 16 * coarse_factor
    n_coarse = 0 if coarse_factor <= 1 or small else int(steps * coarse_fraction)
    stages = [(downscaled(view, coarse_factor), n_coarse)] if n_coarse else []
    stages.append((view, max(1, steps - n_coarse)))
    best, best_loss, ran = delta.detach().clone(), float("inf"), 0
    for target, n in stages:
        stage_best, stale = float("inf"), 0
        for _ in range(n):
            res = render_view(gf, target, refine_c2w(c2w, delta), degree, background, backend)
            loss = photometric_loss(res.image, target.image, ssim_lambda)
            lv = float(loss.detach())
            ran += 1
            if target is view and lv < best_loss:  # the best full-resolution step is kept
                best, best_loss = delta.detach().clone(), lv
            stale = 0 if lv < stage_best else stale + 1
            stage_best = min(stage_best, lv)
            if patience > 0 and stale >= patience:
                break
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
    with torch.no_grad():  # the loss of the starting pose at full resolution, for the note
        before = float(photometric_loss(render_view(gf, view, c2w, degree, background, backend).image, view.image,
                                        ssim_lambda))
    if before <= best_loss:
        best, best_loss = torch.zeros(6, dtype=torch.float64), before
    out = refine_c2w(c2w, best).detach()
    moved = (out[:3, 3] - c2w[:3, 3]).norm().item()
    return out, {"steps": steps, "coarse_steps": n_coarse, "steps_run": ran, "loss_before": before,
                 "loss_after": best_loss, "moved": moved}
