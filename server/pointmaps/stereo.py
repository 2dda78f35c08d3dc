"""Weight-free pointmaps: SIFT matches -> essential matrix -> rectification -> dense disparity (OpenCV SGBM)
-> pointmaps of both views in view i's frame, confidence from left-right consistency and texture.

The relative pose has unit baseline (a pair is only known up to scale; Eq. 10 gives each pair a scale).
When the motion is mostly along the optical axis, or the rotation is too large for a usable rectification,
the pair falls back to the triangulated inlier matches only (a sparse pointmap). A pair with too few
inliers comes back with zero confidence (``score == 0``): the aligner drops it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from server.pointmaps.base import PairPointmap, PointmapBackend, ViewCache, check_pair_views
from shared.camera import PIXEL_CENTRE, Camera, pixel_index
from shared.images import to_gray_u8


@dataclass
class StereoConfig:
    n_features: int = 4000
    ratio: float = 0.8  # Lowe ratio test
    ransac_px: float = 2.0  # two-view RANSAC threshold in pixels
    min_inliers: int = 40
    min_tri_angle_deg: float = 2.5  # fox 20 frames: 1.0 -> ATE 4.5%, 2.5 -> 1.3%
    max_forward: float = 0.8  # |t_z| / |t| above which the pair is not rectified (sparse only)
    max_rect_rotation_deg: float = 45.0
    block: int = 5  # SGBM block size
    lr_tol: float = 1.5  # left-right consistency tolerance in disparity pixels
    disp_margin: float = 0.15  # widen the sparse disparity range by this share on both sides
    dense_scale: float = 0.5  # SGBM at this share of the size (synthetic median error 0.36% -> 0.67%)
    sparse_conf: float = 1.0  # confidence of the triangulated inlier matches (dense ones are <= 1)
    disp_ref: float = 30.0  # > 0: confidence times min(1, |d| / disp_ref)^2 (depth noise grows as 1/d^2)


@dataclass
class Matches:
    """Inlier matches of a pair and its relative pose (x_j = R x_i + t, |t| = 1)."""

    pts_i: np.ndarray  # Nx2 pixels
    pts_j: np.ndarray
    R: np.ndarray
    t: np.ndarray
    n_raw: int


def _sift(gray: np.ndarray, n: int, contrast: float = 0.04) -> tuple[np.ndarray, np.ndarray]:
    import cv2

    sift = cv2.SIFT_create(nfeatures=n, contrastThreshold=contrast)
    kp, des = sift.detectAndCompute(gray, None)
    pts = np.array([k.pt for k in kp], np.float64).reshape(-1, 2) + PIXEL_CENTRE  # OpenCV's centres -> ours
    return pts, (des if des is not None else np.zeros((0, 128), np.float32))


def _colmap_camera(cam: Camera):
    import pycolmap

    return pycolmap.Camera(model="PINHOLE", width=cam.width, height=cam.height,
                           params=[cam.fx, cam.fy, cam.cx, cam.cy])


def match_pair(img_i: np.ndarray, img_j: np.ndarray, cam_i: Camera, cam_j: Camera,
               cfg: StereoConfig | None = None, features: tuple | None = None) -> Matches | None:
    """Ratio-test SIFT matches and the calibrated two-view geometry (pycolmap's LO-RANSAC: essential matrix
    or homography, decomposed with the cheirality check). None when fewer than ``cfg.min_inliers`` inliers
    survive, when the geometry is degenerate, panoramic (no parallax) or uncalibrated, or when the
    triangulation angle is below ``cfg.min_tri_angle_deg`` (depth would be noise)."""
    import cv2
    import pycolmap

    cfg = cfg or StereoConfig()
    (pi, di), (pj, dj) = features or (_sift(to_gray_u8(img_i), cfg.n_features),
                                      _sift(to_gray_u8(img_j), cfg.n_features))
    if len(pi) < 8 or len(pj) < 8:
        return None
    knn = cv2.BFMatcher(cv2.NORM_L2).knnMatch(di, dj, k=2)
    good = [m[0] for m in knn if len(m) == 2 and m[0].distance < cfg.ratio * m[1].distance]
    if len(good) < cfg.min_inliers:
        return None
    a = pi[[m.queryIdx for m in good]]
    b = pj[[m.trainIdx for m in good]]
    opt = pycolmap.TwoViewGeometryOptions()
    opt.compute_relative_pose = True
    opt.ransac.max_error = cfg.ransac_px
    idx = np.repeat(np.arange(len(a), dtype=np.uint32)[:, None], 2, 1)
    g = pycolmap.estimate_calibrated_two_view_geometry(_colmap_camera(cam_i), a, _colmap_camera(cam_j), b, idx, opt)
    ok_cfg = (pycolmap.TwoViewGeometryConfiguration.CALIBRATED, pycolmap.TwoViewGeometryConfiguration.PLANAR)
    if g.config not in ok_cfg or len(g.inlier_matches) < cfg.min_inliers:
        return None
    if np.degrees(g.tri_angle) < cfg.min_tri_angle_deg:
        return None
    keep = np.asarray(g.inlier_matches)[:, 0]
    tr = g.cam2_from_cam1
    t = np.asarray(tr.translation, np.float64)
    return Matches(a[keep], b[keep], np.asarray(tr.rotation.matrix()), t / np.linalg.norm(t), len(good))


def triangulate(m: Matches, cam_i: Camera, cam_j: Camera) -> np.ndarray:
    """Nx3 points of the inlier matches in view i's frame (unit baseline)."""
    import cv2

    p1 = cam_i.K @ np.hstack([np.eye(3), np.zeros((3, 1))])
    p2 = cam_j.K @ np.hstack([m.R, m.t.reshape(3, 1)])
    x = cv2.triangulatePoints(p1, p2, m.pts_i.T.astype(np.float64), m.pts_j.T.astype(np.float64))
    return (x[:3] / x[3]).T


def _texture(gray: np.ndarray) -> np.ndarray:
    """Local gradient energy mapped to [0, 1] (0 on flat regions, where SGBM guesses)."""
    import cv2

    g = gray.astype(np.float32) / 255.0
    gx = cv2.Sobel(g, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(g, cv2.CV_32F, 0, 1, ksize=3)
    en = cv2.blur(np.sqrt(gx * gx + gy * gy), (5, 5))
    return np.clip(en / 0.15, 0.0, 1.0)


def _sample(img: np.ndarray, xy: np.ndarray) -> np.ndarray:
    import cv2

    return cv2.remap(img.astype(np.float32), xy[..., 0].astype(np.float32), xy[..., 1].astype(np.float32),
                     cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=np.nan)


def _rect_coords(cam: Camera, rect_r: np.ndarray, proj: np.ndarray) -> np.ndarray:
    """Rectified pixel coordinates of every original pixel (HxWx2 float32): the homography P R K^-1."""
    hm = (proj[:, :3] @ rect_r @ np.linalg.inv(cam.K_opencv)).astype(np.float32)  # pixel indices, OpenCV frame
    u = np.arange(cam.width, dtype=np.float32)[None, :]
    v = np.arange(cam.height, dtype=np.float32)[:, None]
    den = hm[2, 0] * u + hm[2, 1] * v + hm[2, 2]
    x = (hm[0, 0] * u + hm[0, 1] * v + hm[0, 2]) / den
    y = (hm[1, 0] * u + hm[1, 1] * v + hm[1, 2]) / den
    return np.stack([x, y], -1)


def _sparse_pointmap(m: Matches, cam_i: Camera, cam_j: Camera, shape: tuple[int, int]):
    x = triangulate(m, cam_i, cam_j)
    h, w = shape
    pts_i, pts_j = np.zeros((h, w, 3)), np.zeros((h, w, 3))
    ci, cj = np.zeros((h, w)), np.zeros((h, w))
    ok = x[:, 2] > 0
    ui = np.clip(pixel_index(m.pts_i), 0, [w - 1, h - 1])
    uj = np.clip(pixel_index(m.pts_j), 0, [w - 1, h - 1])
    pts_i[ui[ok, 1], ui[ok, 0]] = x[ok]
    pts_j[uj[ok, 1], uj[ok, 0]] = x[ok]
    ci[ui[ok, 1], ui[ok, 0]] = 1.0
    cj[uj[ok, 1], uj[ok, 0]] = 1.0
    return pts_i, pts_j, ci, cj


def _disparities(li: np.ndarray, rj: np.ndarray, lo: float, hi: float, cfg: StereoConfig
                 ) -> tuple[np.ndarray, np.ndarray] | None:
    """Left and right SGBM disparities (NaN = invalid) of rectified images, searched in ``[lo, hi]``; computed at
    ``cfg.dense_scale`` of the size and brought back (nearest, disparities rescaled)."""
    import cv2

    h, w = li.shape[:2]
    k = float(cfg.dense_scale)
    if k < 1.0:
        size = (max(16, round(w * k)), max(16, round(h * k)))
        li = cv2.resize(li, size, interpolation=cv2.INTER_AREA)
        rj = cv2.resize(rj, size, interpolation=cv2.INTER_AREA)
        lo, hi = lo * k, hi * k
    ws = li.shape[1]
    min_d = int(np.floor(lo))
    num_d = int(np.ceil((hi - min_d) / 16.0) * 16)
    num_d = int(min(max(num_d, 16), 16 * ((ws // 2) // 16)))
    b = cfg.block
    while num_d >= 16 and ws - (min_d + num_d) <= b // 2 + 1:
        num_d -= 16
    if num_d < 16 or min_d <= -ws or min_d >= ws:
        return None
    sgbm = cv2.StereoSGBM_create(minDisparity=min_d, numDisparities=num_d, blockSize=b, P1=8 * b * b,
                                 P2=32 * b * b, disp12MaxDiff=-1, uniquenessRatio=10, speckleWindowSize=100,
                                 speckleRange=2, mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY)
    try:
        dl = sgbm.compute(li, rj).astype(np.float32) / 16.0
        # right disparity by flipping both images (d keeps its sign, see the module docs)
        dr = np.fliplr(sgbm.compute(np.ascontiguousarray(np.fliplr(rj)), np.ascontiguousarray(np.fliplr(li)))
                       ).astype(np.float32) / 16.0
    except cv2.error:  # OpenCV rejects some search ranges on small images: the pair stays sparse
        return None
    invalid = min_d - 1
    dl[dl <= invalid + 0.5] = np.nan
    dr[dr <= invalid + 0.5] = np.nan
    if k < 1.0:
        dl = cv2.resize(dl, (w, h), interpolation=cv2.INTER_NEAREST) / k
        dr = cv2.resize(dr, (w, h), interpolation=cv2.INTER_NEAREST) / k
    return dl, dr


def stereo_pointmaps(img_i: np.ndarray, img_j: np.ndarray, cam_i: Camera, cam_j: Camera, R: np.ndarray,
                     t: np.ndarray, cfg: StereoConfig | None = None, sparse: tuple | None = None):
    """Dense pointmaps of both views in view i's frame, given the relative pose ``x_j = R x_i + t``.

    ``sparse`` (pixels_i, pixels_j) of known matches sets the disparity search range; without it the range
    comes from the scene depth implied by nothing, so pass them. Returns (pts_i, pts_j, conf_i, conf_j, dense)
    where ``dense`` says whether rectification was used."""
    import cv2

    cfg = cfg or StereoConfig()
    h, w = img_i.shape[:2]
    size = (w, h)
    # the rectification runs in OpenCV's pixel frame (centres at integers): K_opencv, and the matches less 0.5
    r1, r2, p1, p2, _, _, _ = cv2.stereoRectify(cam_i.K_opencv, None, cam_j.K_opencv, None, size, R, t.reshape(3, 1),
                                                flags=cv2.CALIB_ZERO_DISPARITY, alpha=-1)
    tx = p2[0, 3] / p2[0, 0]
    f, cx, cy = p1[0, 0], p1[0, 2], p1[1, 2]
    ang = max(np.degrees(np.arccos(np.clip((np.trace(r) - 1) / 2, -1, 1))) for r in (r1, r2))
    if abs(t[2]) / np.linalg.norm(t) > cfg.max_forward or ang > cfg.max_rect_rotation_deg or sparse is None:
        return None
    m1x, m1y = cv2.initUndistortRectifyMap(cam_i.K_opencv, None, r1, p1, size, cv2.CV_32FC1)
    m2x, m2y = cv2.initUndistortRectifyMap(cam_j.K_opencv, None, r2, p2, size, cv2.CV_32FC1)
    gi, gj = to_gray_u8(img_i), to_gray_u8(img_j)
    li = cv2.remap(gi, m1x, m1y, cv2.INTER_LINEAR)
    rj = cv2.remap(gj, m2x, m2y, cv2.INTER_LINEAR)
    # disparity range from the sparse matches in rectified coordinates
    si = cv2.undistortPoints(np.asarray(sparse[0], np.float64).reshape(-1, 1, 2) - PIXEL_CENTRE, cam_i.K_opencv,
                             None, R=r1, P=p1).reshape(-1, 2)
    sj = cv2.undistortPoints(np.asarray(sparse[1], np.float64).reshape(-1, 1, 2) - PIXEL_CENTRE, cam_j.K_opencv,
                             None, R=r2, P=p2).reshape(-1, 2)
    d = si[:, 0] - sj[:, 0]
    lo, hi = np.percentile(d, 1), np.percentile(d, 99)
    span = max(hi - lo, 8.0)
    lo, hi = lo - cfg.disp_margin * span, hi + cfg.disp_margin * span
    disp = _disparities(li, rj, lo, hi, cfg)
    if disp is None:
        return None
    dl, dr = disp
    xs = np.arange(w, dtype=np.float32)[None, :].repeat(h, 0)
    ys = np.arange(h, dtype=np.float32)[:, None].repeat(w, 1)
    # left-right consistency in the rectified frames
    dr_at_l = _sample(dr, np.stack([xs - np.nan_to_num(dl, nan=-1e4), ys], -1))
    dl_at_r = _sample(dl, np.stack([xs + np.nan_to_num(dr, nan=-1e4), ys], -1))
    cons_l = np.exp(-0.5 * ((dl - dr_at_l) / cfg.lr_tol) ** 2)
    cons_r = np.exp(-0.5 * ((dr - dl_at_r) / cfg.lr_tol) ** 2)
    tex_l = _texture(li)
    tex_r = _texture(rj)
    out = []
    for cam, rr, pp, disp, cons, tex, right in ((cam_i, r1, p1, dl, cons_l, tex_l, False),
                                               (cam_j, r2, p2, dr, cons_r, tex_r, True)):
        rc = _rect_coords(cam, rr, pp)
        dd = _sample(disp, rc)
        cc = _sample(cons, rc) * _sample(tex, rc)
        if cfg.disp_ref > 0:
            cc = cc * np.clip(np.abs(dd) / cfg.disp_ref, 0, 1) ** 2
        with np.errstate(divide="ignore", invalid="ignore"):
            z = np.float32(-tx * f) / dd
        x_rect = (rc[..., 0] - np.float32(cx)) * z / np.float32(f) - np.float32(tx if right else 0.0)
        y_rect = (rc[..., 1] - np.float32(cy)) * z / np.float32(f)
        pr = np.stack([x_rect, y_rect, z], -1)
        pts = pr @ r1.astype(np.float32)  # rectified-left frame -> view i frame (R1 maps view i to rectified)
        ok = np.isfinite(pts).all(-1) & (z > 0) & np.isfinite(cc) & (cc >= 0.05)
        conf = np.where(ok, cc, np.float32(0.0)).astype(np.float32)
        pts[~ok] = 0.0
        out.append((pts, conf))
    return out[0][0], out[1][0], out[0][1], out[1][1], True


class StereoBackend(PointmapBackend):
    """SGBM stereo pointmaps from an essential-matrix pose (no weights)."""

    name = "stereo"

    def __init__(self, config: StereoConfig | None = None, **kw) -> None:
        self.cfg = config or StereoConfig(**kw)
        self._cache = ViewCache()  # per view: SIFT features, reused across its pairs

    def features(self, view, idx: int) -> tuple:  # noqa: ANN001
        return self._cache.get(view.name, lambda: _sift(to_gray_u8(view.image), self.cfg.n_features))

    def infer(self, vi, vj, i: int, j: int, seed: np.ndarray | None = None) -> PairPointmap:  # noqa: ANN001
        check_pair_views(vi, vj)
        h, w = vi.image.shape[:2]
        m = match_pair(vi.image, vj.image, vi.camera, vj.camera, self.cfg,
                       (self.features(vi, i), self.features(vj, j)))
        if m is None:
            z, zc = np.zeros((h, w, 3)), np.zeros((h, w))
            return PairPointmap(i, j, z, z.copy(), zc, zc.copy(), None, 0.0)
        t_ji = np.eye(4)
        t_ji[:3, :3], t_ji[:3, 3] = m.R, m.t
        t_ij = np.linalg.inv(t_ji)
        dense = stereo_pointmaps(vi.image, vj.image, vi.camera, vj.camera, m.R, m.t, self.cfg,
                                 (m.pts_i, m.pts_j))
        sp = _sparse_pointmap(m, vi.camera, vj.camera, (h, w))
        if dense is None:
            pts_i, pts_j, ci, cj = sp
        else:
            pts_i, pts_j, ci, cj, _ = dense
            # the triangulated inliers are the most reliable points: keep them where they land
            for p, c, sp_p, sp_c in ((pts_i, ci, sp[0], sp[2]), (pts_j, cj, sp[1], sp[3])):
                k = sp_c > 0
                p[k], c[k] = sp_p[k], self.cfg.sparse_conf
        score = float(len(m.pts_i))
        return PairPointmap(i, j, pts_i, pts_j, ci, cj, t_ij, score).validate()
