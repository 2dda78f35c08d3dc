"""ATE after Sim(3), relative rotation error, PSNR, SSIM against known answers."""

import numpy as np
import pytest

from shared.camera import look_at, qvec_to_rotmat
from shared.metrics import apply_sim3, ate, psnr, ssim, umeyama_sim3


def test_umeyama_recovers_similarity():
    rng = np.random.default_rng(3)
    src = rng.normal(size=(20, 3))
    r = qvec_to_rotmat(rng.normal(size=4))
    dst = 2.5 * src @ r.T + [1, -2, 3]
    s, r2, t = umeyama_sim3(src, dst)
    assert s == pytest.approx(2.5) and np.allclose(r2, r) and np.allclose(t, [1, -2, 3])


def test_ate_zero_under_similarity_and_positive_with_noise():
    gt = np.stack([look_at([np.cos(a) * 4, np.sin(a) * 4, 1], [0, 0, 0]) for a in np.linspace(0, 3, 12)])
    est = apply_sim3(gt, 0.3, qvec_to_rotmat([0.9, 0.1, 0.3, -0.2]), np.array([5.0, 0, 1]))
    m = ate(est, gt)
    assert m["ate"] < 1e-9 and m["rre_deg"] < 1e-6
    noisy = est.copy()
    noisy[:, :3, 3] += np.random.default_rng(0).normal(scale=0.01, size=(12, 3))
    assert 1e-4 < ate(noisy, gt)["ate"] < 0.05


def test_rre_is_the_mean_relative_rotation_error_over_every_pair():
    """The all-pairs formula against the definition, pair by pair, on random rotations (errors up to 180 deg)."""
    from shared.camera import rotation_angle_deg
    from shared.metrics import rre_deg

    rng = np.random.default_rng(5)
    est, gt = (np.tile(np.eye(4), (9, 1, 1)) for _ in range(2))
    for k in range(9):
        est[k, :3, :3], gt[k, :3, :3] = qvec_to_rotmat(rng.normal(size=4)), qvec_to_rotmat(rng.normal(size=4))
    errs = [rotation_angle_deg((est[i, :3, :3].T @ est[j, :3, :3]).T @ (gt[i, :3, :3].T @ gt[j, :3, :3]))
            for i in range(9) for j in range(i + 1, 9)]
    assert max(errs) > 120
    assert rre_deg(est, gt) == pytest.approx(np.mean(errs), rel=1e-9)


def test_psnr_and_ssim():
    rng = np.random.default_rng(4)
    a = rng.random((40, 50, 3))
    assert psnr(a, a) == float("inf")
    assert psnr(a, np.clip(a + 0.1, 0, 1)) < psnr(a, np.clip(a + 0.01, 0, 1))
    assert psnr(np.zeros((4, 4, 3)), np.full((4, 4, 3), 0.1)) == pytest.approx(20.0)
    assert ssim(a, a) == pytest.approx(1.0)
    assert ssim(a, rng.random(a.shape)) < 0.2
