"""Honest evaluation on held-out views: register each test view in the reconstruction's frame, optionally
refine its pose with the Gaussians frozen, render, and score PSNR / SSIM (LPIPS needs network weights that
cannot be fetched here, so it is left out).

Registration of a test view, in this order:
1. ``ALIGN_DIR`` registered it: use that pose (the aligner saw the image, the splat trainer did not).
2. The dataset has ground-truth poses: fit Sim(3) from ground truth to the reconstruction on the *training*
   views' camera centres (Umeyama) and map the ground-truth test pose through it.
3. Otherwise the view cannot be placed and is skipped (said in the notes).
Then, where the poses were estimated (not the dataset's own), the pose is refined on the test image with the
Gaussians frozen, as InstantSplat does; ``train.json`` records which views got which treatment.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from server.splat.train import View, refine_pose, render_view
from shared.images import save_image
from shared.metrics import psnr, ssim, umeyama_sim3


def sim3_gt_to_est(est_c2w: np.ndarray, gt_c2w: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """``s, R, t`` with ``est_centre ~ s R gt_centre + t`` (camera centres of the same views)."""
    return umeyama_sim3(gt_c2w[:, :3, 3], est_c2w[:, :3, 3])


def map_pose(gt_c2w: np.ndarray, s: float, r: np.ndarray, t: np.ndarray, est_train: np.ndarray,
             gt_train: np.ndarray) -> np.ndarray:
    """A ground-truth pose in the reconstruction frame: centre through the Sim(3); rotation through the mean
    rotation offset of the training views (``R_est = R_off R_gt``, chordal mean), robust to a bad ``R``."""
    offs = est_train[:, :3, :3] @ np.transpose(gt_train[:, :3, :3], (0, 2, 1))
    u, _, vt = np.linalg.svd(offs.sum(0))
    r_off = u @ np.diag([1, 1, np.sign(np.linalg.det(u @ vt))]) @ vt
    out = np.eye(4)
    out[:3, :3] = r_off @ gt_c2w[:3, :3]
    out[:3, 3] = s * r @ gt_c2w[:3, 3] + t
    return out


def stem_png(name: str) -> str:
    return Path(name).stem + ".png"


def evaluate_views(g, tests: list[View], out_dir: Path, refine: list[bool], refine_steps: int = 100,
                   background: torch.Tensor | None = None, backend: str = "auto", refine_patience: int = 0) -> dict:
    """Render every test view, write ``renders/test`` and ``renders/gt``, return mean and per-view scores
    (``refine_patience``: :func:`server.splat.train.refine_pose`'s early stop)."""
    out = Path(out_dir)
    per = []
    for v, do_refine in zip(tests, refine, strict=True):
        c2w, note = v.c2w, None
        if do_refine and refine_steps > 0:
            c2w, note = refine_pose(g, v, v.c2w, steps=refine_steps, background=background, backend=backend,
                                    patience=refine_patience)
        with torch.no_grad():
            img = render_view(g, v, c2w, None, background, backend).image.clamp(0, 1).numpy()
        gt = v.image.numpy()
        save_image(out / "renders" / "test" / stem_png(v.name), img)
        save_image(out / "renders" / "gt" / stem_png(v.name), gt)
        rec = {"name": v.name, "psnr": psnr(img, gt), "ssim": ssim(img, gt)}
        if note:
            rec["pose_refinement"] = note
        per.append(rec)
    return {"psnr": float(np.mean([p["psnr"] for p in per])) if per else None,
            "ssim": float(np.mean([p["ssim"] for p in per])) if per else None, "per_view": per}
