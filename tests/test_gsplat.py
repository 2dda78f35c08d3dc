"""The gsplat (CUDA) backend against the float64 reference, and the densification contract its render info
follows (``means2d`` the retained tensor, ``rows``/``ids`` the visible Gaussians). The CUDA cases skip, with the
reason, where gsplat or a GPU is missing."""

from __future__ import annotations

import pytest
import torch

from server.splat.gsplat_backend import available
from server.splat.model import Gaussians
from server.splat.rasterize import rasterize
from server.splat.train import DensifyStrategy
from tests.test_rasterize import _scene

WHY = available()
cuda = pytest.mark.skipif(WHY is not None, reason=f"gsplat backend unavailable: {WHY}")


def _gaussians(n: int) -> Gaussians:
    z = torch.zeros
    return Gaussians(means=z(n, 3), scales=z(n, 3), quats=z(n, 4), opacities=z(n), sh0=z(n, 1, 3), shN=z(n, 0, 3))


def test_densify_reads_the_retained_tensor_and_counts_only_visible_rows():
    """A gsplat-shaped info: means2d (1, N, 2) with its own gradient, rows = the visible Gaussians."""
    n = 5
    g = _gaussians(n)
    m2d = torch.zeros(1, n, 2, requires_grad=True)
    (m2d * torch.arange(1.0, 2 * n + 1).reshape(1, n, 2)).sum().backward()
    rows = torch.tensor([1, 3])
    st = DensifyStrategy(refine_start=10**6)
    st.step_post_backward(1, g, None, {"means2d": m2d, "rows": rows, "ids": rows}, 2, 2, 1.0, torch.Generator())
    assert st._count.tolist() == [0, 1, 0, 1, 0]
    want = [0.0, float(torch.tensor([3.0, 4.0]).norm()), 0.0, float(torch.tensor([7.0, 8.0]).norm()), 0.0]
    torch.testing.assert_close(st._grad, torch.tensor(want))


@cuda
@pytest.mark.parametrize("sh_degree", [None, 2])
def test_gsplat_matches_reference(sh_degree):
    params, view, K, w, h = _scene(24, torch.float64, sh_degree=sh_degree)
    bg = torch.tensor([0.2, 0.1, 0.3], dtype=torch.float64)
    ref = rasterize(*params, view.detach(), K, w, h, sh_degree=sh_degree, background=bg, backend="reference")
    dev = [p.detach().float().cuda().requires_grad_() for p in params]
    out = rasterize(*dev, view.detach().float().cuda(), K.float().cuda(), w, h, sh_degree=sh_degree,
                    background=bg.float().cuda(), backend="gsplat")
    assert out.info["backend"] == "gsplat" and out.image.is_cuda  # stays on the device
    torch.testing.assert_close(out.image.double().cpu(), ref.image.detach(), rtol=0, atol=2e-3)
    wimg = torch.randn(h, w, 3, generator=torch.Generator().manual_seed(5), dtype=torch.float64)
    (ref.image * wimg).sum().backward()
    (out.image * wimg.float().cuda()).sum().backward()
    for name, a, b in zip(["means", "quats", "scales", "opacities", "colors"], dev, params, strict=True):
        rel = float((a.grad.double().cpu() - b.grad).norm() / b.grad.norm())
        assert rel < 2e-2, (name, rel)
    m2d, rows = out.info["means2d"], out.info["rows"]
    assert m2d.grad is not None and m2d.grad.shape == (1, 24, 2) and 0 < len(rows) <= 24
    assert float(m2d.grad[0, rows].abs().sum()) > 0


@cuda
def test_gsplat_training_keeps_state_on_the_device():
    from server.splat.train import View, default_lrs, fit

    params, view, K, w, h = _scene(200, torch.float32, width=64, height=48)
    target = rasterize(*[p.detach() for p in params], view.detach(), K, w, h, backend="cpu").image.detach()
    g = Gaussians(means=params[0].detach() + 0.05, scales=torch.log(params[2].detach()), quats=params[1].detach(),
                  opacities=torch.logit(params[3].detach()), sh0=params[4].detach()[:, None] - 0.5,
                  shN=torch.zeros(200, 0, 3))
    c2w = torch.linalg.inv(view.detach().double())
    st = DensifyStrategy(refine_start=20, refine_every=20, refine_stop=60, grow_grad2d=1e-6, reset_every=0)
    res = fit(g, [View("v", target, K, c2w)], 80, default_lrs(1.0), 1.0, strategy=st, backend="gsplat",
              progress=False)
    assert not g.means.is_cuda and res["loss"][-1] < res["loss"][0]
    assert any(e.get("cloned", 0) + e.get("split", 0) > 0 for e in res["events"]), res["events"]  # it densifies
