"""RGB-D pointmaps: each view's depth back-projected; the pair's relative pose from SIFT matches lifted to 3D
by one view's depth and PnP (RANSAC) in the other, both ways, keeping the way with more inliers. Metric units,
so Eq. 10 pair scales come out near 1. Confidence: 1 where depth is valid, 0 elsewhere.

Settings measured on a simulated warehouse flight (``exploregs simulate --world warehouse --max-time 60``, 96
keyframes, 149 selector pairs, 320x240, depth invalid beyond 8 m so far walls give no 3-D points): i->j only,
30 inliers, SIFT contrast 0.04 posed 44 pairs; both ways, 20 inliers, contrast 0.02 pose 84, median rotation error
0.49 deg against the simulator's poses (0.41 before).

Where SIFT + PnP fail (a white wall, a floor, a fast turn) and the run has odometry priors, the ICP starts from the
odometry's relative pose instead (``seed_max_baseline``: cameras at most that far apart, where the drift between
them is small against the ICP's reach; ``seeded`` in the pair's file, counted by the aligner). On the demo flight's
19 pairs that matching lost: odometry 0.8 cm median error, ICP from it 0.2 cm (worst 0.6 cm, fitness 0.29-0.92);
on 150 of warehouse:0's: 1.8 -> 0.2 cm, but 12-21 cm left on revisits 6-10 m apart, where the odometry had
drifted 22-24 cm. Each seeded ICP costs ~0.1 s: at 3 m warehouse:0 seeded 494 of its 1594 pairs and its
pointmaps took 252 s instead of 150 s (2.01x the flight in all); the default 1 m keeps the neighbours in time.
Planar depth (which ICP slides along) is refused, not kept at the seed. (Those costs were open3d's ICP; the
projective ICP of :mod:`server.pointmaps.icp`, the default since, costs a quarter to a third of them.)

``seed_first`` (off): where the seed is given and within ``seed_max_baseline``, the seeded ICP runs first and
SIFT + PnP only where it fails (fitness under ``min_fitness``, planar depth). With the odometry's seed on every pair
(``benchmarks/pairs.py MISSION --seeds --variant default --variant seed_first=true``): the demo's 86 pairs 0.022
against 0.031 s a pair, warehouse:0's first 400 0.024 against 0.037 s, the same pairs posed (83, 325) at the same
errors (median 0.4 / 0.5 mm, 0.007 deg). But on the whole of warehouse:0 the alignment's relative rotation error
rose from 0.103 to 0.155 deg and held-out PSNR fell 22.85 -> 22.21 dB: a seeded pair scores ``min_inliers``, and
with 1132 of 1593 pairs seeded the matched revisits outweigh them in each camera's rotation mean and the spanning
tree. Off until seeded pairs get a weight of their own (README, "The odometry first")."""

from __future__ import annotations

import math
import time
from typing import Literal

import numpy as np

from server.pointmaps.base import DepthPairPointmap, PairPointmap, PointmapBackend, ViewCache, check_pair_views
from server.pointmaps.stereo import _sift
from shared.camera import pixel_index
from shared.errors import InputError
from shared.images import to_gray_u8


def _pnp_from_depth(va, vb, a: np.ndarray, b: np.ndarray, px: float) -> tuple[np.ndarray | None, int]:  # noqa: ANN001
    """Pose of camera b in camera a's frame from pixels ``a`` lifted by view a's depth and seen at ``b``."""
    import cv2

    ua = np.clip(pixel_index(a), 0, [va.camera.width - 1, va.camera.height - 1])
    z = va.depth[ua[:, 1], ua[:, 0]] if len(a) else np.zeros(0)
    ok = z > 0
    if ok.sum() < 6:
        return None, int(ok.sum())
    rays = np.c_[(a[ok, 0] - va.camera.cx) / va.camera.fx, (a[ok, 1] - va.camera.cy) / va.camera.fy,
                 np.ones(ok.sum())]
    x = rays * z[ok, None]
    found, rvec, tvec, inl = cv2.solvePnPRansac(x, b[ok], vb.camera.K, None, reprojectionError=px,
                                                iterationsCount=200, flags=cv2.SOLVEPNP_EPNP)
    if not found or inl is None or len(inl) < 6:
        return None, 0 if inl is None else len(inl)
    inl = inl.ravel()
    rvec, tvec = cv2.solvePnPRefineLM(x[inl], b[ok][inl], vb.camera.K, None, rvec, tvec)
    t_ba = np.eye(4)
    t_ba[:3, :3] = cv2.Rodrigues(rvec)[0]
    t_ba[:3, 3] = tvec.ravel()
    return np.linalg.inv(t_ba), len(inl)


def relative_pose_rgbd(vi, vj, feats: tuple, min_inliers: int = 20, ratio: float = 0.8,  # noqa: ANN001
                       px: float = 2.0) -> tuple[np.ndarray | None, int]:
    """Pose of camera j in camera i's frame (4x4) from matches and PnP, with view i's depth (i -> j) and with
    view j's depth (j -> i), whichever has more inliers; (None, n) when fewer than ``min_inliers``."""
    import cv2

    (pi, di), (pj, dj) = feats
    if len(pi) < 8 or len(pj) < 8:
        return None, 0
    knn = cv2.BFMatcher(cv2.NORM_L2).knnMatch(di, dj, k=2)
    good = [m[0] for m in knn if len(m) == 2 and m[0].distance < ratio * m[1].distance]
    a = pi[[m.queryIdx for m in good]].reshape(-1, 2)
    b = pj[[m.trainIdx for m in good]].reshape(-1, 2)
    if len(a) < min_inliers:
        return None, len(a)
    t_ij, n = _pnp_from_depth(vi, vj, a, b, px)
    t_ji, n_back = _pnp_from_depth(vj, vi, b, a, px)
    if t_ji is not None and n_back > n:
        t_ij, n = np.linalg.inv(t_ji), n_back
    if t_ij is None or n < min_inliers:
        return None, n
    return t_ij, n


class DepthBackend(PointmapBackend):
    """Back-projected depth maps (simulated or a depth camera)."""

    name = "depth"
    uses_seed = True

    def __init__(self, n_features: int = 3000, min_inliers: int = 20, contrast: float = 0.02,
                 icp: Literal["projective", "open3d", "off"] = "projective", icp_voxel: float = 0.02,
                 min_fitness: float = 0.15, icp_iterations: int = 20, icp_coarse: bool = True,
                 icp_tolerance: float = 1e-4, icp_stride: int = 4, seed_max_baseline: float = 1.0,
                 seed_first: bool = False) -> None:
        if icp not in ("projective", "open3d", "off"):
            raise InputError(f"depth backend: icp must be projective, open3d or off, got {icp!r}")
        self.n_features = n_features
        self.min_inliers = min_inliers
        self.contrast = contrast  # SIFT contrast threshold (OpenCV's default 0.04 finds too few on renders)
        # refine the PnP pose by point-to-plane ICP of the two depth maps: projective (server.pointmaps.icp, numpy)
        # or open3d's nearest-neighbour ICP on voxel clouds (the reference it was measured against); off: PnP's
        self.icp = icp
        self.icp_stride = icp_stride  # projective ICP: every icp_stride-th pixel of view j's depth is a source point
        self.icp_voxel = icp_voxel  # ICP voxel as a share of view i's median depth
        self.min_fitness = min_fitness  # ICP overlap below this drops the pair
        self.icp_iterations = icp_iterations  # most ICP iterations per stage
        self.icp_coarse = icp_coarse  # a coarse stage (3 voxels' reach) before the fine one (1 voxel)
        # relative change of fitness and RMSE that ends a stage early (Open3D's default 1e-6 before): 1e-4 cut the
        # ICP time by 22-48% on four datasets' pairs with the same pose errors (README, "Whole missions")
        self.icp_tolerance = icp_tolerance
        self.seed_max_baseline = seed_max_baseline  # metres; 0: never start the ICP from the odometry (module docs)
        # start from the odometry (within seed_max_baseline) before matching, SIFT + PnP only where that ICP fails
        # (module docs)
        self.seed_first = seed_first
        self._cache = ViewCache()  # per view: SIFT features and the ICP cloud, reused across its pairs
        # wall seconds spent so far per phase (features: SIFT, cache misses only; match: matching and PnP;
        # icp: clouds and ICP; maps: the pair's pointmaps)
        self.seconds = dict.fromkeys(("features", "match", "icp", "maps"), 0.0)

    def _features(self, v, idx: int) -> tuple:  # noqa: ANN001
        return self._cache.get(("sift", v.name), lambda: _sift(to_gray_u8(v.image), self.n_features, self.contrast))

    def _cloud(self, v, voxel: float, normals: bool):  # noqa: ANN001, ANN202
        """View ``v``'s depth cloud downsampled to ``voxel``, with normals when ``normals`` (only an ICP target
        needs them): each made once per view and voxel and kept for the view's other pairs."""
        import open3d as o3d

        def make():  # noqa: ANN202
            pts = v.camera.backproject(v.depth)[v.depth > 0]
            return o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts.astype(np.float64))).voxel_down_sample(voxel)

        pc = self._cache.get(("cloud", v.name, voxel), make)
        if not normals:
            return pc

        def with_normals():  # noqa: ANN202
            pn = o3d.geometry.PointCloud(pc)
            pn.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=3 * voxel, max_nn=20))
            return pn

        return self._cache.get(("cloud+normals", v.name, voxel), with_normals)

    def voxel(self, v) -> float:  # noqa: ANN001
        """The ICP voxel of a pair whose target is view ``v``: ``icp_voxel`` times its median depth, rounded to a
        quarter octave (within 9 %), so neighbouring views share one size and each view's cloud is made once for
        its pairs (the exact size made 131 clouds for the demo's 50 views, a third of its pointmaps' time)."""
        z = v.depth[v.depth > 0]
        if not z.size:
            return 0.05
        return float(2.0 ** (round(4 * math.log2(self.icp_voxel * float(np.median(z)))) / 4))

    def refine(self, vi, vj, i: int, j: int, t_ij: np.ndarray, seeded: bool = False  # noqa: ANN001
               ) -> tuple[np.ndarray, float]:
        """Point-to-plane ICP (Tukey loss, coarse then fine, reaches of 3 voxels then 1) of view j's depth onto
        view i's, from ``t_ij``; returns (pose of j in i, share of j's points with a partner). ``icp``
        projective: :meth:`_refine_projective`; open3d: nearest neighbours between voxel clouds (on a 30 s
        warehouse flight it took PnP's median translation error from 16 mm to 1.3 mm; projective ICP 0.3 mm on the
        demo's pairs in a third of the time, README "Whole missions"). On (near-)planar depth PnP's pose is kept
        (fitness 1), an odometry seed (``seeded``) refused (fitness 0)."""
        voxel = self.voxel(vi)
        if self.icp == "projective":
            return self._refine_projective(vi, vj, voxel, t_ij, seeded)
        from open3d.pipelines import registration as reg

        ci, cj = self._cloud(vi, voxel, normals=True), self._cloud(vj, voxel, normals=False)
        if len(ci.points) < 10 or len(cj.points) < 10:
            return t_ij, 0.0
        nrm = np.asarray(ci.normals)
        if np.linalg.eigvalsh(nrm.T @ nrm / len(nrm))[0] < 0.02:
            # (near-)planar scene: point-to-plane ICP would slide along it; keep PnP's pose, refuse a seed
            return t_ij, 0.0 if seeded else 1.0
        stop = reg.ICPConvergenceCriteria(relative_fitness=self.icp_tolerance, relative_rmse=self.icp_tolerance,
                                          max_iteration=self.icp_iterations)
        t = t_ij
        if self.icp_coarse:
            t = reg.registration_icp(cj, ci, 3 * voxel, t, reg.TransformationEstimationPointToPlane(
                reg.TukeyLoss(k=voxel)), stop).transformation
        r = reg.registration_icp(cj, ci, voxel, t, reg.TransformationEstimationPointToPlane(
            reg.TukeyLoss(k=voxel / 2)), stop)
        return np.asarray(r.transformation), float(r.fitness)

    def _refine_projective(self, vi, vj, voxel: float, t_ij: np.ndarray, seeded: bool  # noqa: ANN001
                           ) -> tuple[np.ndarray, float]:
        """:meth:`refine` by projective ICP (:mod:`server.pointmaps.icp`) on view i's full depth map, from every
        ``icp_stride``-th pixel of view j's, with the same reaches, Tukey widths and planarity test."""
        from server.pointmaps.icp import depth_source, depth_target, projective_icp

        target = self._cache.get(("target", vi.name), lambda: depth_target(vi.camera, vi.depth))
        source = self._cache.get(("source", vj.name, self.icp_stride),
                                 lambda: depth_source(vj.camera, vj.depth, self.icp_stride))
        if target.valid.sum() < 10 or len(source) < 10:
            return t_ij, 0.0
        if target.planarity() < 0.015:  # per-pixel normals: 0.015 agreed with the voxel clouds' 0.02 on 402 of
            return t_ij, 0.0 if seeded else 1.0  # warehouse:0's 404 views (README, "Projective ICP")
        t = t_ij
        if self.icp_coarse:
            t = projective_icp(source, target, 3 * voxel, voxel, t, self.icp_iterations,
                               self.icp_tolerance).transformation
        r = projective_icp(source, target, voxel, voxel / 2, t, self.icp_iterations, self.icp_tolerance)
        return r.transformation, r.fitness

    def infer(self, vi, vj, i: int, j: int, seed: np.ndarray | None = None) -> PairPointmap:  # noqa: ANN001
        check_pair_views(vi, vj)
        for v in (vi, vj):
            if v.depth is None:
                raise InputError(f"view {v.name!r} has no depth: the depth backend needs RGB-D frames")
            if v.depth.shape != v.image.shape[:2]:
                raise InputError(f"view {v.name!r}: depth {v.depth.shape} does not match image "
                                 f"{v.image.shape[:2]}")
        near = seed is not None and self.icp != "off" and self.seed_max_baseline > 0 and \
            np.linalg.norm(np.asarray(seed)[:3, 3]) <= self.seed_max_baseline
        t_ij, n_in, seeded = None, 0, False

        def from_seed() -> tuple[np.ndarray | None, bool]:
            t, fitness = self.refine(vi, vj, i, j, np.asarray(seed, np.float64), seeded=True)
            return (t, True) if fitness >= self.min_fitness else (None, False)

        t0 = time.perf_counter()
        if self.seed_first and near:
            t_ij, seeded = from_seed()
        t1 = t2 = t_seed = time.perf_counter()
        if t_ij is None:
            feats = (self._features(vi, i), self._features(vj, j))
            t1 = time.perf_counter()
            t_ij, n_in = relative_pose_rgbd(vi, vj, feats, self.min_inliers)
            t2 = time.perf_counter()
            if t_ij is not None and self.icp != "off":
                t_ij, fitness = self.refine(vi, vj, i, j, t_ij)
                if fitness < self.min_fitness:
                    t_ij = None
            if t_ij is None and near and not self.seed_first:  # not tried already
                t_ij, seeded = from_seed()
        if seeded:
            n_in = self.min_inliers  # the least a matched pair scores: seeded pairs come last in the spanning tree
        t3 = time.perf_counter()
        for k, dt in (("features", t1 - t_seed), ("match", t2 - t1), ("icp", t3 - t2 + t_seed - t0)):
            self.seconds[k] += dt
        pm = DepthPairPointmap(i, j, vi, vj, t_ij, float(n_in) if t_ij is not None else 0.0,
                               metric=t_ij is not None, seeded=seeded).validate()
        self.seconds["maps"] += time.perf_counter() - t3
        return pm
