"""Ground-truth covisibility of image pairs, and the measures of a selected pair graph against it.

Two sources of truth, one per kind of dataset:

- **SIFT + epipolar check** (posed real images, :func:`sift_covisibility`): images are undistorted and resized
  (long side ``max_size``, 512 by default), SIFT keypoints are matched (mutual nearest neighbours that pass
  Lowe's ratio test), and the *strength* of a pair is the number of matches whose Sampson distance to the
  ground-truth epipolar geometry is at most ``sampson_px`` (2 px at the evaluated size). A pair is
  covisible when the strength is at least ``min_matches`` (30).
- **Depth reprojection** (simulated flights with depth, :func:`depth_covisibility`): pixels of image i with
  valid depth are back-projected, moved into camera j and kept when they land inside j in front of it with a
  depth that agrees with j's own depth (relative difference ``<= rel_tol``). The share of i's valid pixels
  that survive is ``share(i -> j)``; the strength of the pair is ``min(share(i -> j), share(j -> i))``
  (the stricter direction, so a close-up seen whole from afar still needs the far view to be seen back),
  covisible when at least ``min_share`` (0.3).

:func:`evaluate_pairs` gives precision, neighbour recall (for each keyframe, the share of its 2 strongest
covisible keyframes that are among its pairs), connectivity and pairs per keyframe.
Results are cached in memory per run and, when ``cache_dir`` is given, as ``.npz`` files there.
"""

from __future__ import annotations

import hashlib
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from shared.camera import PIXEL_CENTRE, Camera, invert_pose, pixel_index
from shared.errors import InputError
from shared.pairs import pair_components

_MEMO: dict[str, Covisibility] = {}


@dataclass
class Covisibility:
    """Symmetric pair strengths between the frames ``names`` of a dataset (diagonal 0)."""

    names: list[str]
    strength: np.ndarray
    threshold: float
    kind: str  # "sift" (matches) or "depth" (share of pixels)
    params: dict

    @property
    def covisible(self) -> np.ndarray:
        return self.strength >= self.threshold

    def index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise InputError(f"keyframe {name!r} is not a frame of the ground-truth dataset") from None


# ------------------------------------------------------------------------------------------- geometry


def skew(t: np.ndarray) -> np.ndarray:
    x, y, z = np.asarray(t, np.float64)
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def fundamental_from_poses(cam_i: Camera, c2w_i: np.ndarray, cam_j: Camera, c2w_j: np.ndarray) -> np.ndarray:
    """F with ``x_j^T F x_i = 0`` for undistorted pixels of two OpenCV camera-to-world poses."""
    rel = invert_pose(c2w_j) @ np.asarray(c2w_i, np.float64)  # camera i -> camera j
    e = skew(rel[:3, 3]) @ rel[:3, :3]
    return np.linalg.inv(cam_j.K).T @ e @ np.linalg.inv(cam_i.K)


def sampson_distance(f: np.ndarray, xi: np.ndarray, xj: np.ndarray) -> np.ndarray:
    """Sampson distance (pixels) of Nx2 correspondences ``xi <-> xj`` to the epipolar geometry ``F``."""
    hi = np.c_[xi, np.ones(len(xi))]
    hj = np.c_[xj, np.ones(len(xj))]
    fx = hi @ f.T  # F x_i, per row
    ftx = hj @ f  # F^T x_j
    num = np.einsum("ij,ij->i", hj, fx) ** 2
    den = fx[:, 0] ** 2 + fx[:, 1] ** 2 + ftx[:, 0] ** 2 + ftx[:, 1] ** 2
    return np.sqrt(num / np.maximum(den, 1e-30))


# ------------------------------------------------------------------------------------------- SIFT


def _key(kind: str, dataset, params: dict) -> str:
    names = [f.name for f in dataset.frames]
    h = hashlib.sha1()
    for i, f in enumerate(dataset.frames):  # poses and cameras are part of the truth: a changed pose is another answer
        m = dataset.true_pose(i)
        h.update(np.asarray(m if m is not None else np.zeros(0), np.float64).tobytes())
        h.update(repr(f.camera).encode())
    blob = json.dumps({"kind": kind, "root": str(Path(dataset.root).resolve()), "names": names,
                       "geometry": h.hexdigest(), **params}, sort_keys=True)
    return hashlib.sha1(blob.encode()).hexdigest()[:16]


def _cached(kind: str, dataset, params: dict, cache_dir: str | Path | None, threshold: float,
            compute) -> Covisibility:
    key = _key(kind, dataset, params)
    if key in _MEMO:
        return _MEMO[key]
    path = Path(cache_dir) / f"covis_{kind}_{key}.npz" if cache_dir else None
    names = [f.name for f in dataset.frames]
    if path is not None and path.is_file():
        with np.load(path) as z:
            strength = z["strength"]
    else:
        strength = compute()
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            np.savez_compressed(path, strength=strength)
    cov = Covisibility(names, strength, threshold, kind, params)
    _MEMO[key] = cov
    return cov


def _progress(msg: str, progress: bool) -> None:
    if progress:
        print(msg, file=sys.stderr, flush=True)


def sift_features(dataset, i: int, max_size: int, n_features: int = 2000) -> tuple[np.ndarray, np.ndarray]:
    """SIFT keypoints (Nx2, undistorted pixels at ``max_size``) and descriptors of frame ``i``."""
    import cv2

    img = dataset.image(i, max_size, undistort=True)
    gray = cv2.cvtColor((np.clip(img, 0, 1) * 255 + 0.5).astype(np.uint8), cv2.COLOR_RGB2GRAY)
    sift = cv2.SIFT_create(nfeatures=n_features)
    kps, desc = sift.detectAndCompute(gray, None)
    if desc is None:
        return np.zeros((0, 2)), np.zeros((0, 128), np.float32)
    return np.array([k.pt for k in kps], np.float64).reshape(-1, 2) + PIXEL_CENTRE, desc  # OpenCV's -> ours


def mutual_ratio_matches(da: np.ndarray, db: np.ndarray, ratio: float = 0.8) -> np.ndarray:
    """Mx2 index pairs: mutual nearest neighbours (L2) where a's match passes the ratio test."""
    import cv2

    if len(da) < 2 or len(db) < 2:
        return np.zeros((0, 2), int)
    bf = cv2.BFMatcher(cv2.NORM_L2)
    ab = bf.knnMatch(da, db, k=2)
    ba = bf.match(db, da)
    back = np.full(len(db), -1)
    for m in ba:
        back[m.queryIdx] = m.trainIdx
    out = [(m[0].queryIdx, m[0].trainIdx) for m in ab
           if len(m) == 2 and m[0].distance < ratio * m[1].distance and back[m[0].trainIdx] == m[0].queryIdx]
    return np.array(out, int).reshape(-1, 2)


def sift_pair_strength(xy_i: np.ndarray, d_i: np.ndarray, xy_j: np.ndarray, d_j: np.ndarray, f: np.ndarray,
                       ratio: float = 0.8, sampson_px: float = 2.0) -> int:
    """Number of SIFT matches between two frames that agree with ``F`` (Sampson <= ``sampson_px``)."""
    m = mutual_ratio_matches(d_i, d_j, ratio)
    if not len(m):
        return 0
    return int((sampson_distance(f, xy_i[m[:, 0]], xy_j[m[:, 1]]) <= sampson_px).sum())


def sift_covisibility(dataset, max_size: int = 512, ratio: float = 0.8, sampson_px: float = 2.0,
                      min_matches: int = 30, n_features: int = 2000, cache_dir: str | Path | None = None,
                      progress: bool = True) -> Covisibility:
    """Ground-truth covisibility of every pair of a posed dataset from SIFT matches and its poses."""
    if not dataset.has_poses:
        raise InputError(f"dataset {dataset.root}: SIFT covisibility needs ground-truth poses")
    params = {"max_size": max_size, "ratio": ratio, "sampson_px": sampson_px, "n_features": n_features}

    def compute() -> np.ndarray:
        n = len(dataset)
        t0 = time.perf_counter()
        feats = [sift_features(dataset, i, max_size, n_features) for i in range(n)]
        cams = [dataset.camera(i, max_size).undistorted() for i in range(n)]
        poses = dataset.true_poses()
        s = np.zeros((n, n))
        done, total = 0, n * (n - 1) // 2
        for i in range(n):
            for j in range(i + 1, n):
                f = fundamental_from_poses(cams[i], poses[i], cams[j], poses[j])
                s[i, j] = s[j, i] = sift_pair_strength(*feats[i], *feats[j], f, ratio, sampson_px)
                done += 1
            if i % 10 == 0:
                _progress(f"covisibility: {done}/{total} pairs, {time.perf_counter() - t0:.0f} s", progress)
        return s

    return _cached("sift", dataset, params, cache_dir, float(min_matches), compute)


# ------------------------------------------------------------------------------------------- depth


def depth_share(depth_i: np.ndarray, cam_i: Camera, c2w_i: np.ndarray, depth_j: np.ndarray, cam_j: Camera,
                c2w_j: np.ndarray, rel_tol: float = 0.05, stride: int = 1) -> float:
    """Share of frame i's valid-depth pixels (every ``stride``-th) that reproject into frame j with
    consistent depth (z-depth in metres, 0 = invalid; undistorted pinhole cameras)."""
    di = np.asarray(depth_i, np.float64)[::stride, ::stride]
    u, v = np.meshgrid(np.arange(0, cam_i.width, stride, dtype=np.float64) + PIXEL_CENTRE,
                       np.arange(0, cam_i.height, stride, dtype=np.float64) + PIXEL_CENTRE)
    ok = np.isfinite(di) & (di > 0)
    if not ok.any():
        return 0.0
    z = di[ok]
    pc = np.stack([(u[ok] - cam_i.cx) / cam_i.fx * z, (v[ok] - cam_i.cy) / cam_i.fy * z, z], axis=1)
    rel = invert_pose(c2w_j) @ np.asarray(c2w_i, np.float64)
    pj = pc @ rel[:3, :3].T + rel[:3, 3]
    zj = pj[:, 2]
    front = zj > 1e-9
    uj = np.full(len(pj), -1.0)
    vj = np.full(len(pj), -1.0)
    uj[front] = cam_j.fx * pj[front, 0] / zj[front] + cam_j.cx
    vj[front] = cam_j.fy * pj[front, 1] / zj[front] + cam_j.cy
    ui, vi = pixel_index(uj), pixel_index(vj)
    inside = front & (ui >= 0) & (ui < cam_j.width) & (vi >= 0) & (vi < cam_j.height)
    dj = np.asarray(depth_j, np.float64)
    good = np.zeros(len(pj), bool)
    dd = dj[vi[inside], ui[inside]]
    good[inside] = (dd > 0) & (np.abs(dd - zj[inside]) <= rel_tol * dd)
    return float(good.sum() / len(pj))


def depth_share_row(depths: list[np.ndarray], cams: list[Camera], c2w: np.ndarray, i: int, rel_tol: float = 0.05,
                    stride: int = 1, chunk: int = 64) -> np.ndarray:
    """:func:`depth_share` of frame ``i`` against every frame at once (``share[i] = 0``), vectorised over the other
    frames in chunks of ``chunk`` (a 700-frame mission's covisibility in seconds, not an hour); frames whose camera
    differs in size from the others fall back to :func:`depth_share`."""
    n = len(depths)
    out = np.zeros(n)
    cam_i = cams[i]
    di = np.asarray(depths[i], np.float64)[::stride, ::stride]
    u, v = np.meshgrid(np.arange(0, cam_i.width, stride, dtype=np.float64) + PIXEL_CENTRE,
                       np.arange(0, cam_i.height, stride, dtype=np.float64) + PIXEL_CENTRE)
    ok = np.isfinite(di) & (di > 0)
    if not ok.any():
        return out
    z = di[ok]
    pc = np.stack([(u[ok] - cam_i.cx) / cam_i.fx * z, (v[ok] - cam_i.cy) / cam_i.fy * z, z], axis=1)
    pw = pc @ np.asarray(c2w[i], np.float64)[:3, :3].T + np.asarray(c2w[i], np.float64)[:3, 3]
    same = [j for j in range(n) if j != i and depths[j].shape == depths[i].shape
            and (cams[j].width, cams[j].height, cams[j].fx, cams[j].fy, cams[j].cx, cams[j].cy)
            == (cams[i].width, cams[i].height, cams[i].fx, cams[i].fy, cams[i].cx, cams[i].cy)]
    for j in set(range(n)) - set(same) - {i}:
        out[j] = depth_share(depths[i], cam_i, c2w[i], depths[j], cams[j], c2w[j], rel_tol, stride)
    h, w = depths[i].shape
    for k in range(0, len(same), chunk):
        js = np.array(same[k:k + chunk])
        w2c = np.stack([invert_pose(c2w[j]) for j in js])  # (c, 4, 4)
        pj = np.matmul(pw[None], np.transpose(w2c[:, :3, :3], (0, 2, 1))) + w2c[:, None, :3, 3]  # (c, m, 3)
        zj = pj[..., 2]
        front = zj > 1e-9
        zs = np.where(front, zj, 1.0)
        uj = np.where(front, cam_i.fx * pj[..., 0] / zs + cam_i.cx, -1.0)
        vj = np.where(front, cam_i.fy * pj[..., 1] / zs + cam_i.cy, -1.0)
        ui, vi = pixel_index(uj), pixel_index(vj)
        inside = front & (ui >= 0) & (ui < w) & (vi >= 0) & (vi < h)
        flat = np.concatenate([np.asarray(depths[j], np.float64).ravel() for j in js])
        dd = flat[(np.arange(len(js))[:, None] * (h * w) + np.clip(vi, 0, h - 1) * w + np.clip(ui, 0, w - 1))]
        good = inside & (dd > 0) & (np.abs(dd - zj) <= rel_tol * dd)
        out[js] = good.sum(1) / len(pw)
    return out


def depth_covisibility(dataset, max_size: int | None = 160, rel_tol: float = 0.05, min_share: float = 0.3,
                       stride: int = 1, cache_dir: str | Path | None = None,
                       progress: bool = True) -> Covisibility:
    """Ground-truth covisibility of a posed dataset with depth (see the module docstring)."""
    if not dataset.has_poses or not dataset.has_depth:
        raise InputError(f"dataset {dataset.root}: depth covisibility needs poses and depth for every frame")
    params = {"max_size": max_size, "rel_tol": rel_tol, "stride": stride}

    def compute() -> np.ndarray:
        n = len(dataset)
        cams = [dataset.camera(i, max_size) for i in range(n)]
        if any(c.has_distortion for c in cams):
            raise InputError(f"dataset {dataset.root}: depth covisibility expects undistorted cameras")
        depths = [dataset.depth(i, max_size) for i in range(n)]
        poses = dataset.true_poses()
        share = np.zeros((n, n))
        for i in range(n):
            share[i] = depth_share_row(depths, cams, poses, i, rel_tol, stride)
            if i % 10 == 0:
                _progress(f"depth covisibility: frame {i + 1}/{n}", progress)
        return np.minimum(share, share.T)

    return _cached("depth", dataset, params, cache_dir, float(min_share), compute)


def ground_truth(dataset, cache_dir: str | Path | None = None, progress: bool = True) -> Covisibility:
    """Depth covisibility where the dataset has depth, SIFT covisibility where it has poses only."""
    if dataset.has_depth and dataset.has_poses:
        return depth_covisibility(dataset, cache_dir=cache_dir, progress=progress)
    return sift_covisibility(dataset, cache_dir=cache_dir, progress=progress)


# ------------------------------------------------------------------------------------------- measures


def evaluate_pairs(keyframes: list[str], pairs: list[tuple[int, int]], cov: Covisibility,
                   top: int = 2) -> dict:
    """Precision, neighbour recall (top-``top`` covisible partners), connectivity and pairs per keyframe of a
    pair graph over ``keyframes`` (names of frames of ``cov``)."""
    idx = np.array([cov.index(n) for n in keyframes], int)
    n = len(idx)
    s = cov.strength[np.ix_(idx, idx)]
    vis = s >= cov.threshold
    np.fill_diagonal(vis, False)
    adj = [set() for _ in range(n)]
    for i, j in pairs:
        adj[i].add(j)
        adj[j].add(i)
    good = sum(bool(vis[i, j]) for i, j in pairs)
    recalls = []
    for k in range(n):
        cand = [j for j in np.argsort(-s[k], kind="stable") if j != k and vis[k, j]][:top]
        if cand:
            recalls.append(sum(j in adj[k] for j in cand) / len(cand))
    comps = len(pair_components(n, pairs))
    return {
        "keyframes": n,
        "pairs": len(pairs),
        "pairs_per_keyframe": len(pairs) / n if n else 0.0,
        "precision": good / len(pairs) if pairs else float("nan"),
        "neighbour_recall": float(np.mean(recalls)) if recalls else float("nan"),
        "connected": comps == 1,
        "components": comps,
        "covisible_pairs_among_keyframes": int(np.triu(vis, 1).sum()),
    }
