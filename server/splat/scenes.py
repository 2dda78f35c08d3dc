"""Scenes for tests and benchmarks: an ALIGN_DIR built from a dataset's known poses (SIFT matches between
neighbouring views triangulated with the ground-truth cameras), and a synthetic cloud of Gaussians."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from shared.camera import PIXEL_CENTRE, pixel_index
from shared.datasets import Dataset, write_colmap_text, write_points_ply, write_transforms
from shared.errors import InputError


def triangulate_known_poses(dataset: Dataset, indices: list[int], max_size: int = 640, neighbours: int = 2,
                            max_reproj: float = 1.5, progress: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Points and colours (float [0, 1]) from SIFT matches of each view with its ``neighbours`` next views
    (ratio test 0.75), triangulated with the dataset's poses and undistorted intrinsics, kept when in front
    of both cameras and reprojecting within ``max_reproj`` pixels in both."""
    import cv2

    if not dataset.has_poses:
        raise InputError(f"dataset {dataset.root} has no poses to triangulate with")
    sift = cv2.SIFT_create(nfeatures=3000)
    feats = {}
    for i in indices:
        img = dataset.image(i, max_size, undistort=True)
        gray = cv2.cvtColor((img * 255).astype(np.uint8), cv2.COLOR_RGB2GRAY)
        kp, desc = sift.detectAndCompute(gray, None)
        xy = np.array([k.pt for k in kp], np.float64).reshape(-1, 2) + PIXEL_CENTRE  # OpenCV's centres -> K's frame
        feats[i] = (xy, desc, img)
    matcher = cv2.BFMatcher(cv2.NORM_L2)
    pts_all, cols_all = [], []
    for a_pos, i in enumerate(indices):
        for j in indices[a_pos + 1:a_pos + 1 + neighbours]:
            (xa, da, ia), (xb, db, _) = feats[i], feats[j]
            if da is None or db is None or len(da) < 8 or len(db) < 8:
                continue
            m = [p[0] for p in matcher.knnMatch(da, db, k=2) if len(p) == 2 and p[0].distance < 0.75 * p[1].distance]
            if len(m) < 8:
                continue
            pa = xa[[x.queryIdx for x in m]]
            pb = xb[[x.trainIdx for x in m]]
            P = []
            for k in (i, j):
                K = dataset.camera(k, max_size).K
                w2c = np.linalg.inv(dataset.frames[k].c2w)
                P.append(K @ w2c[:3])
            X = cv2.triangulatePoints(P[0], P[1], pa.T, pb.T)
            X = (X[:3] / X[3]).T
            ok = np.isfinite(X).all(1)
            for Pk, pk in ((P[0], pa), (P[1], pb)):
                h = np.c_[X, np.ones(len(X))] @ Pk.T
                z = h[:, 2]
                err = np.linalg.norm(h[:, :2] / np.where(np.abs(z) < 1e-9, 1e-9, z)[:, None] - pk, axis=1)
                ok &= (z > 0) & (err < max_reproj)
            X, pa = X[ok], pa[ok]
            u = np.clip(pixel_index(pa), 0, [ia.shape[1] - 1, ia.shape[0] - 1])
            pts_all.append(X)
            cols_all.append(ia[u[:, 1], u[:, 0]])
    if not pts_all or not sum(len(p) for p in pts_all):
        raise InputError(f"dataset {dataset.root}: no points could be triangulated")
    return np.concatenate(pts_all), np.concatenate(cols_all).astype(np.float64)


def make_align_dir(dataset: Dataset, out_dir: Path, test_every: int = 8, max_size: int = 640,
                   register_test_views: bool = False) -> Path:
    """An ``exploregs align``-like folder from the dataset's own poses (``align.json`` says ``poses: given``):
    the cloud is triangulated from the training views only; test views are registered only on request."""
    out = Path(out_dir)
    n = len(dataset)
    train = [i for i in range(n) if not (test_every > 0 and i % test_every == 0)]
    pts, cols = triangulate_known_poses(dataset, train, max_size)
    reg = list(range(n)) if register_test_views else train
    cams = [dataset.camera(i, max_size).undistorted() for i in reg]
    names = [dataset.frames[i].name for i in reg]
    c2w = np.stack([dataset.frames[i].c2w for i in reg])
    write_points_ply(out / "points.ply", pts, cols)
    write_colmap_text(out / "sparse" / "0", names, c2w, cams, pts, cols)
    write_transforms(out / "transforms.json", names, c2w, cams, {"undistorted": True, "max_size": max_size})
    (out / "align.json").write_text(json.dumps({"n_views": n, "n_registered": len(reg), "poses": "given",
                                                "route": "triangulated ground truth", "points": len(pts)}))
    return out
