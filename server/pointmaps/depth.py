"""RGB-D pointmaps: each view's depth back-projected; the pair's relative pose from SIFT matches lifted to 3D
by view i's depth and PnP (RANSAC) in view j. Metric units, so Eq. 10 pair scales come out near 1.
Confidence: 1 where depth is valid, 0 elsewhere (times the pair's inlier share)."""

from __future__ import annotations

import numpy as np

from server.pointmaps.base import PairPointmap, PointmapBackend, check_pair_views
from server.pointmaps.stereo import _sift
from shared.errors import InputError
from shared.images import to_gray_u8


def relative_pose_rgbd(vi, vj, feats: tuple, min_inliers: int = 30, ratio: float = 0.8,  # noqa: ANN001
                       px: float = 2.0) -> tuple[np.ndarray | None, int]:
    """Pose of camera j in camera i's frame (4x4) from matches, view i's depth and PnP; (None, n) on failure."""
    import cv2

    (pi, di), (pj, dj) = feats
    if len(pi) < 8 or len(pj) < 8:
        return None, 0
    knn = cv2.BFMatcher(cv2.NORM_L2).knnMatch(di, dj, k=2)
    good = [m[0] for m in knn if len(m) == 2 and m[0].distance < ratio * m[1].distance]
    a = pi[[m.queryIdx for m in good]].reshape(-1, 2)
    b = pj[[m.trainIdx for m in good]].reshape(-1, 2)
    ua = np.clip(np.round(a).astype(int), 0, [vi.camera.width - 1, vi.camera.height - 1])
    z = vi.depth[ua[:, 1], ua[:, 0]] if len(a) else np.zeros(0)
    ok = z > 0
    if ok.sum() < min_inliers:
        return None, int(ok.sum())
    rays = np.c_[(a[ok, 0] - vi.camera.cx) / vi.camera.fx, (a[ok, 1] - vi.camera.cy) / vi.camera.fy,
                 np.ones(ok.sum())]
    x = rays * z[ok, None]
    found, rvec, tvec, inl = cv2.solvePnPRansac(x, b[ok], vj.camera.K, None, reprojectionError=px,
                                                iterationsCount=200, flags=cv2.SOLVEPNP_EPNP)
    if not found or inl is None or len(inl) < min_inliers:
        return None, 0 if inl is None else len(inl)
    inl = inl.ravel()
    rvec, tvec = cv2.solvePnPRefineLM(x[inl], b[ok][inl], vj.camera.K, None, rvec, tvec)
    t_ji = np.eye(4)
    t_ji[:3, :3] = cv2.Rodrigues(rvec)[0]
    t_ji[:3, 3] = tvec.ravel()
    return np.linalg.inv(t_ji), len(inl)


class DepthBackend(PointmapBackend):
    """Back-projected depth maps (simulated or a depth camera)."""

    name = "depth"

    def __init__(self, n_features: int = 3000, min_inliers: int = 30) -> None:
        self.n_features = n_features
        self.min_inliers = min_inliers
        self._feat: dict[int, tuple] = {}

    def _features(self, v, idx: int) -> tuple:  # noqa: ANN001
        if idx not in self._feat:
            self._feat[idx] = _sift(to_gray_u8(v.image), self.n_features)
        return self._feat[idx]

    def infer(self, vi, vj, i: int, j: int) -> PairPointmap:  # noqa: ANN001
        check_pair_views(vi, vj)
        for v in (vi, vj):
            if v.depth is None:
                raise InputError(f"view {v.name!r} has no depth: the depth backend needs RGB-D frames")
            if v.depth.shape != v.image.shape[:2]:
                raise InputError(f"view {v.name!r}: depth {v.depth.shape} does not match image "
                                 f"{v.image.shape[:2]}")
        t_ij, n_in = relative_pose_rgbd(vi, vj, (self._features(vi, i), self._features(vj, j)), self.min_inliers)
        h, w = vi.image.shape[:2]
        if t_ij is None:
            z, zc = np.zeros((h, w, 3)), np.zeros((h, w))
            return PairPointmap(i, j, z, z.copy(), zc, zc.copy(), None, 0.0)
        pi = vi.camera.backproject(vi.depth)
        pj = vj.camera.backproject(vj.depth)
        pj = pj @ t_ij[:3, :3].T + t_ij[:3, 3]
        ci = (vi.depth > 0).astype(np.float64)
        cj = (vj.depth > 0).astype(np.float64)
        pi[ci == 0] = 0.0
        pj[cj == 0] = 0.0
        return PairPointmap(i, j, pi, pj, ci, cj, t_ij, float(n_in)).validate()
