"""The numba photometric loss (L1 + D-SSIM, gradient by hand) against the torch-ops reference and finite
differences."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from server.splat.loss import loss_and_grad, photometric_loss_fused
from server.splat.train import photometric_loss, photometric_loss_torch, ssim_torch

torch.set_num_threads(2)


def _pair(h: int, w: int, dtype: torch.dtype, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    b = torch.rand(h, w, 3, generator=g, dtype=torch.float64)
    a = (b + 0.2 * torch.randn(h, w, 3, generator=g, dtype=torch.float64)).clamp(0, 1)  # a render near its target
    return a.to(dtype), b.to(dtype)


@pytest.mark.parametrize("lam", [0.2, 0.7])
def test_fused_loss_matches_torch_float64(lam: float) -> None:
    a, b = _pair(23, 37, torch.float64)
    ref_in = a.clone().requires_grad_()
    ref = photometric_loss_torch(ref_in, b, lam)
    ref.backward()
    got_in = a.clone().requires_grad_()
    got = photometric_loss_fused(got_in, b, lam)
    (2.5 * got).backward()  # the upstream gradient is applied
    assert abs(float(got.detach()) - float(ref.detach())) < 1e-12
    assert float(ref_in.grad.abs().max()) > 0
    torch.testing.assert_close(got_in.grad, 2.5 * ref_in.grad, rtol=1e-9, atol=1e-13)
    _, _, ssim, _ = loss_and_grad(a.numpy(), b.numpy(), lam)
    assert abs(ssim - float(ssim_torch(a, b))) < 1e-12


def test_fused_loss_float32_close() -> None:
    a, b = _pair(64, 48, torch.float32, seed=3)
    ref_in = a.double().requires_grad_()
    photometric_loss_torch(ref_in, b.double()).backward()
    got_in = a.clone().requires_grad_()
    got = photometric_loss_fused(got_in, b)
    got.backward()
    assert got.dtype == torch.float32
    assert abs(float(got.detach()) - float(photometric_loss_torch(a.double(), b.double()))) < 1e-5
    rel = float((got_in.grad.double() - ref_in.grad).norm() / ref_in.grad.norm())
    assert rel < 1e-4


def test_fused_loss_finite_differences() -> None:
    a, b = _pair(12, 13, torch.float64, seed=5)
    _, _, _, grad = loss_and_grad(a.numpy(), b.numpy())
    rng = np.random.default_rng(0)
    eps = 1e-6
    for _ in range(12):
        y, x, c = rng.integers(12), rng.integers(13), rng.integers(3)
        plus, minus = a.numpy().copy(), a.numpy().copy()
        plus[y, x, c] += eps
        minus[y, x, c] -= eps
        fd = (loss_and_grad(plus, b.numpy())[0] - loss_and_grad(minus, b.numpy())[0]) / (2 * eps)
        assert abs(fd - grad[y, x, c]) < 1e-7 + 1e-5 * abs(fd), (y, x, c, fd, grad[y, x, c])


def test_cpu_training_uses_the_fused_loss() -> None:
    a, b = _pair(16, 20, torch.float32)
    fused = photometric_loss(a.clone().requires_grad_(), b)
    assert fused.grad_fn is not None and "PhotometricLoss" in type(fused.grad_fn).__name__
    assert float(photometric_loss(a, b, 0.0).detach()) == pytest.approx(float((a - b).abs().mean()))


def test_image_smaller_than_the_window_is_named() -> None:
    with pytest.raises(ValueError, match="11x11"):
        loss_and_grad(np.zeros((8, 20, 3)), np.zeros((8, 20, 3)))
