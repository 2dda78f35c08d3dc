"""Stand-in odometry for posed photo sets (fox, TUM) in benchmarks and tests: their poses with white noise plus a
random-walk drift (seeded), in a copy of the dataset whose true poses are kept as its ground truth.

The library never does this: ``--poses prior`` takes what the dataset (a drone's record) says. A simulated
mission already carries estimated odometry (``edge.sim.vehicle.OdometryConfig``) and ``ground_truth.json``.
"""

from __future__ import annotations

import copy

import numpy as np


def noisy_priors(gt_c2w: np.ndarray, config=None) -> np.ndarray:  # noqa: ANN001 - server.align.AlignConfig
    """Ground-truth poses with white noise plus a random-walk drift, seeded by ``config.priors.seed``.

    Noise and drift of the centres are shares of the ground-truth camera-centre bbox diagonal
    (``priors.noise_pos``, ``priors.drift_pos``: the drift's standard deviation at the end of the sequence);
    rotations likewise in degrees (``priors.noise_rot_deg``, ``priors.drift_rot_deg``)."""
    import cv2

    from server.align.config import AlignConfig

    cfg = config or AlignConfig()
    gt = np.asarray(gt_c2w, np.float64)
    n = len(gt)
    rng = np.random.default_rng(cfg.priors.seed)
    c = gt[:, :3, 3]
    diag = float(np.linalg.norm(c.max(0) - c.min(0))) or 1.0
    steps = rng.normal(0, cfg.priors.drift_pos * diag / np.sqrt(max(n, 1)), (n, 3))
    drift = np.cumsum(steps, 0)
    noise = rng.normal(0, cfg.priors.noise_pos * diag, (n, 3))
    rsteps = rng.normal(0, np.radians(cfg.priors.drift_rot_deg) / np.sqrt(max(n, 1)), (n, 3))
    rdrift = np.cumsum(rsteps, 0) + rng.normal(0, np.radians(cfg.priors.noise_rot_deg), (n, 3))
    out = gt.copy()
    for k in range(n):
        out[k, :3, :3] = cv2.Rodrigues(rdrift[k])[0] @ gt[k, :3, :3]
        out[k, :3, 3] = c[k] + drift[k] + noise[k]
    return out


def with_noisy_odometry(dataset, config=None):  # noqa: ANN001, ANN201 - shared.datasets.Dataset in and out
    """A copy of a posed dataset whose poses are :func:`noisy_priors` of its own, the originals kept as its ground
    truth (``Frame.c2w_true``), as a drone mission with odometry would be."""
    out = copy.copy(dataset)
    noisy = noisy_priors(dataset.true_poses(), config)
    out.frames = [copy.copy(f) for f in dataset.frames]
    for f, m in zip(out.frames, noisy, strict=True):
        f.c2w_true, f.c2w = f.c2w if f.c2w_true is None else f.c2w_true, m
    return out
