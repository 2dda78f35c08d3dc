"""Rasterizer backends against the dense float64 reference and against finite differences."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from server.splat.rasterize import project, rasterize
from shared.errors import InputError

torch.set_num_threads(2)


def _scene(n: int, dtype: torch.dtype = torch.float64, seed: int = 1, sh_degree: int | None = None,
           width: int = 48, height: int = 32):
    g = torch.Generator().manual_seed(seed)
    means = (torch.rand(n, 3, generator=g) - 0.5) * torch.tensor([2.0, 1.5, 1.0]) + torch.tensor([0.0, 0.0, 4.0])
    quats = torch.randn(n, 4, generator=g)
    scales = torch.rand(n, 3, generator=g) * 0.2 + 0.05
    opac = torch.rand(n, generator=g) * 0.9 + 0.05
    if sh_degree is None:
        cols = torch.rand(n, 3, generator=g)
    else:
        cols = torch.randn(n, (sh_degree + 1) ** 2, 3, generator=g) * 0.3
    ang = 0.1
    view = torch.eye(4)
    view[:3, :3] = torch.tensor([[np.cos(ang), 0, np.sin(ang)], [0, 1, 0], [-np.sin(ang), 0, np.cos(ang)]])
    view[:3, 3] = torch.tensor([0.1, -0.05, 0.2])
    K = torch.tensor([[40.0, 0, width / 2 + 0.3], [0, 41.0, height / 2 - 0.2], [0, 0, 1]])
    params = [t.to(dtype).requires_grad_() for t in (means, quats, scales, opac, cols)]
    return params, view.to(dtype).requires_grad_(), K.to(dtype), width, height


def _render_and_grads(backend: str, sh_degree: int | None = None, dtype: torch.dtype = torch.float64,
                      n: int = 24, bg=(0.2, 0.1, 0.3)):
    params, view, K, w, h = _scene(n, dtype, sh_degree=sh_degree)
    bgt = torch.tensor(bg, dtype=dtype, requires_grad=True)
    r = rasterize(*params, view, K, w, h, sh_degree=sh_degree, background=bgt, backend=backend)
    wimg = torch.randn(h, w, 3, generator=torch.Generator().manual_seed(5), dtype=torch.float64).to(dtype)
    walpha = torch.randn(h, w, generator=torch.Generator().manual_seed(6), dtype=torch.float64).to(dtype)
    ((r.image * wimg).sum() + (r.alpha * walpha).sum()).backward()
    return r.image.detach(), r.alpha.detach(), [p.grad.clone() for p in params] + [view.grad.clone(), bgt.grad.clone()]


@pytest.mark.parametrize("backend", ["cpu", "torch"])
@pytest.mark.parametrize("sh_degree", [None, 2])
def test_backend_matches_reference(backend: str, sh_degree: int | None) -> None:
    img_r, a_r, g_r = _render_and_grads("reference", sh_degree)
    img_f, a_f, g_f = _render_and_grads(backend, sh_degree)
    assert float(a_r.max()) > 0.5  # the scene covers the image
    torch.testing.assert_close(img_f, img_r, rtol=1e-4, atol=1e-9)
    torch.testing.assert_close(a_f, a_r, rtol=1e-4, atol=1e-9)
    names = ["means", "quats", "scales", "opacities", "colors", "viewmat", "background"]
    for name, gf, gr in zip(names, g_f, g_r, strict=True):
        assert float(gr.abs().max()) > 0, name
        torch.testing.assert_close(gf, gr, rtol=1e-4, atol=1e-7 * float(gr.abs().max()), msg=name)


def test_float32_close_to_reference() -> None:
    img_r, _, g_r = _render_and_grads("reference")
    img_f, _, g_f = _render_and_grads("cpu", dtype=torch.float32)
    assert float((img_f.double() - img_r).abs().max()) < 1e-4
    for gf, gr in zip(g_f[:5], g_r[:5], strict=True):
        rel = float((gf.double() - gr).norm() / gr.norm())
        assert rel < 1e-3


def test_cpu_gradients_match_finite_differences() -> None:
    """Central differences of the fast backend's own forward (float64, tiny scene, smooth region)."""
    params, view, K, w, h = _scene(4, torch.float64, seed=3, width=14, height=10)
    K = K.clone()
    K[0, 0] = K[1, 1] = 12.0
    params[2] = (params[2].detach() * 2).requires_grad_()  # larger, smoother Gaussians
    params[3] = (params[3].detach() * 0.5 + 0.2).requires_grad_()
    wimg = torch.randn(h, w, 3, generator=torch.Generator().manual_seed(2), dtype=torch.float64)

    view = view.detach()

    def f(ps):
        with torch.no_grad():
            return float((rasterize(*ps, view, K, w, h, backend="cpu").image * wimg).sum())

    out = (rasterize(*params, view, K, w, h, backend="cpu").image * wimg).sum()
    out.backward()
    eps = 1e-6
    for k, p in enumerate(params):
        assert float(p.grad.abs().max()) > 1e-3, k
        for idx in list(np.ndindex(*p.shape))[:8]:
            plus = [q.detach().clone() for q in params]
            minus = [q.detach().clone() for q in params]
            plus[k][idx] += eps
            minus[k][idx] -= eps
            fd = (f(plus) - f(minus)) / (2 * eps)
            assert abs(fd - float(p.grad[idx])) < 1e-5 + 1e-4 * abs(fd), (k, idx, fd, float(p.grad[idx]))


def test_projection_matches_pinhole() -> None:
    means = torch.tensor([[0.3, -0.2, 2.0], [0.0, 0.0, 5.0]], dtype=torch.float64)
    K = torch.tensor([[100.0, 0, 32], [0, 110.0, 24], [0, 0, 1]], dtype=torch.float64)
    quats = torch.tensor([[1.0, 0, 0, 0]] * 2, dtype=torch.float64)
    scales = torch.full((2, 3), 0.01, dtype=torch.float64)
    m2d, conics, depth, _, valid = project(means, quats, scales, torch.eye(4, dtype=torch.float64), K, 64, 48)
    torch.testing.assert_close(m2d[0], torch.tensor([32 + 100 * 0.15, 24 - 110 * 0.1], dtype=torch.float64))
    torch.testing.assert_close(depth, torch.tensor([2.0, 5.0], dtype=torch.float64))
    # isotropic Gaussian at the centre: covariance (f s / z)^2 + 0.3 on the diagonal
    cov_xx = (100 * 0.01 / 5.0) ** 2 + 0.3
    assert abs(float(conics[1, 0]) - 1 / cov_xx) < 1e-9 and abs(float(conics[1, 1])) < 1e-12
    assert bool(valid.all())


def test_nothing_visible_gives_background() -> None:
    params, view, K, w, h = _scene(5, torch.float32)
    params[0] = (params[0].detach() * torch.tensor([1.0, 1.0, -1.0])).requires_grad_()  # behind the camera
    r = rasterize(*params, view.detach(), K, w, h, background=torch.tensor([0.5, 0.25, 1.0]), backend="cpu")
    assert torch.allclose(r.image, torch.tensor([0.5, 0.25, 1.0]).expand(h, w, 3))
    assert float(r.alpha.abs().max()) == 0.0


def test_bad_inputs_are_named() -> None:
    params, view, K, w, h = _scene(5, torch.float32)
    bad = params[0].detach().clone()
    bad[2, 1] = float("nan")
    with pytest.raises(InputError, match="means"):
        rasterize(bad, *params[1:], view, K, w, h, backend="cpu")
    with pytest.raises(InputError, match="quats"):
        rasterize(params[0], params[1][:3], *params[2:], view, K, w, h, backend="cpu")
    with pytest.raises(InputError, match="backend"):
        rasterize(*params, view, K, w, h, backend="vulkan")


@pytest.mark.parametrize("sh_degree", [None, 0, 1, 2, 3])
def test_fused_preparation_matches_torch_ops(sh_degree: int | None) -> None:
    """The numba preparation (projection, visibility, opacities, SH colours; one autograd node) against the same
    in torch ops with autograd: values and every gradient, the view matrix's included."""
    from server.splat.rasterize import prepare

    n = 30
    params, view, K, w, h = _scene(n, torch.float64, seed=4, sh_degree=sh_degree)
    params[0] = (params[0].detach() * torch.tensor([3.0, 3.0, 1.0], dtype=torch.float64))  # some off-screen
    gen = torch.Generator().manual_seed(1)
    outs, grads = [], []
    for fused in (False, True):
        ins = [t.detach().clone().requires_grad_() for t in (*params, view)]
        p = prepare(*ins[:5], ins[5], K, w, h, sh_degree, fused=fused)
        if not outs:
            ws = [torch.randn(p.means2d.shape, generator=gen, dtype=torch.float64) for _ in range(2)] + \
                 [torch.randn(p.opacities.shape, generator=gen, dtype=torch.float64),
                  torch.randn(p.colors.shape, generator=gen, dtype=torch.float64)]
            ws[1] = torch.randn(p.conics.shape, generator=gen, dtype=torch.float64)
        ((p.means2d * ws[0]).sum() + (p.conics * ws[1]).sum() + (p.opacities * ws[2]).sum()
         + (p.colors * ws[3]).sum()).backward()
        outs.append((p.ids, p.means2d.detach(), p.conics.detach(), p.depths.detach(), p.opacities.detach(),
                     p.colors.detach()))
        grads.append([t.grad for t in ins])
    assert torch.equal(outs[0][0], outs[1][0]) and 5 < len(outs[0][0]) < n
    for a, b in zip(outs[0][1:], outs[1][1:], strict=True):
        torch.testing.assert_close(b, a, rtol=1e-9, atol=1e-9)
    for name, a, b in zip(["means", "quats", "scales", "opacities", "colors", "viewmat"], *grads, strict=True):
        assert float(a.abs().max()) > 0, name
        torch.testing.assert_close(b, a, rtol=1e-7, atol=1e-9, msg=name)


def test_gsplat_backend_is_guarded() -> None:
    """Without CUDA (or gsplat) ``auto`` falls back to the CPU kernels and ``gsplat`` says what it needs."""
    from server.splat.rasterize import pick_backend

    params, view, K, w, h = _scene(3, torch.float32)
    if torch.cuda.is_available():
        pytest.skip("CUDA present: the guard is not reachable")
    assert pick_backend("auto") == "cpu"
    with pytest.raises(InputError, match="gsplat"):
        rasterize(*params, view, K, w, h, backend="gsplat")


def test_backend_reports_what_ran() -> None:
    """The CPU kernels composite RGB only: a 4-channel render runs in torch and says so (not "cpu")."""
    params, view, K, w, h = _scene(6, torch.float64)
    rgb = rasterize(*params, view.detach(), K, w, h, backend="cpu")
    assert rgb.info["backend"] == "cpu" and rgb.info["requested"] == "cpu"
    cols4 = torch.rand(6, 4, dtype=torch.float64)
    r4 = rasterize(*params[:4], cols4, view.detach(), K, w, h, backend="cpu")
    assert r4.info["backend"] == "torch" and r4.info["requested"] == "cpu"
    ref = rasterize(*params[:4], cols4, view.detach(), K, w, h, backend="reference")
    torch.testing.assert_close(r4.image, ref.image, rtol=1e-4, atol=1e-9)


def test_depth_order_is_a_stable_argsort() -> None:
    """The compositing order (a radix sort of the bits) equals numpy's stable argsort, ties and negatives too."""
    from server.splat.cpu import depth_order

    rng = np.random.default_rng(3)
    for dt in (np.float32, np.float64):
        for x in (rng.standard_normal(5000).astype(dt), np.round(rng.random(3000) * 20).astype(dt),
                  np.array([2.0, -1.0, np.inf, 0.5, -np.inf, 2.0], dt)):
            np.testing.assert_array_equal(depth_order(x), np.argsort(x, kind="stable"))
