"""Global alignment of pairwise pointmaps: the paper's Eq. 10 (DUSt3R's global aligner)

    min_{chi, P_e, s_e}  sum_e sum_{v in e} sum_p  C_p^{v,e} || chi_p^v - s_e P_e X_p^{v,e} ||

over one world pointmap ``chi^v`` per view, one rigid pose ``P_e`` and one scale ``s_e`` per pair, with the
scale gauge fixed by ``prod_e s_e = 1`` (no priors) or by the priors. Camera poses follow from the pairs:
camera i of pair e sits at ``P_e``; camera j at ``P_e`` composed with the pair's ``T_ij`` (scaled by ``s_e``).

Reading choice: each view's pointmap gets one extra point, its camera centre (0 in frame i; ``T_ij``'s
translation for view j), weighted ``cam_weight`` x half the pair's confidence mass, and the camera centres are
read from ``chi``. So the pair's relative pose enters Eq. 10 and the centres agree across pairs. Measured on fox
(20 frames, stereo backend): literal Eq. 10 ATE 4.5%, with camera points 0.31% (``cam_weight`` 0 vs 1).

Initialisation: a maximum spanning tree over the pair scores, walking outward from the best pair and fitting
each new pair's Sim(3) to the world pointmap of the view it shares, as DUSt3R's "mst" init; by default the
rotations are chained from the pairs' ``T_ij`` and only scale and translation are fitted (fox 40 frames: rotation
error 20 deg -> 0.7 deg; ``init_rotations="points"`` is the literal weighted-Umeyama fit). Before that, pairs
whose rotation breaks most of their triangles (``R_ab R_bc`` vs ``R_ac`` > 5 deg) are dropped.

Solvers:
- ``closed`` (default, fast): block coordinate descent with closed-form blocks. For fixed pair transforms the
  best ``chi`` is a confidence-weighted mean; for fixed ``chi`` the best ``(s_e, P_e)`` is a weighted Umeyama
  fit. The non-squared norm of Eq. 10 is handled by iteratively reweighted least squares (weights
  ``C / max(r, delta)``), so each sweep does not increase the Eq. 10 cost.
- ``adam`` (the reference design, slow): DUSt3R's optimiser, Adam with a cosine schedule (300 steps, lr 0.01)
  over all variables at once, in torch, started from the same spanning-tree init.

With priors, pairs whose relative pose contradicts them are dropped first (:func:`prior_gate`; simulated
warehouse, depth backend: repeated shelf bays gave 11 of 84 posed pairs a ~1.8 m error that no two-view check
sees). Odometry priors enter as extra weighted correspondences in each pair's fit (camera centres and axis points of
the prior poses), the "prior term in Eq. 10"; with priors every view with a prior is registered, also one whose
pairs all failed (it then keeps its prior pose).
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass, field

import numpy as np

from server.align.config import AlignConfig
from server.pointmaps.base import PairPointmap
from shared.camera import Camera
from shared.config import check_non_negative
from shared.errors import InputError
from shared.pairs import pair_components


@dataclass
class Alignment:
    """What the aligner found: a pose per view (``registered`` says which), a Sim(3) per pair, and the
    subsampled world pointmaps."""

    c2w: np.ndarray  # (N,4,4)
    registered: np.ndarray  # (N,) bool
    edges: list[PairPointmap]  # the pairs used (valid ones)
    sim3: list[tuple[float, np.ndarray, np.ndarray]]  # per used pair: s, R, t (frame i -> world)
    cost: list[float] = field(default_factory=list)
    dropped: list[tuple[int, int]] = field(default_factory=list)
    components: list[list[int]] = field(default_factory=list)
    placed_by_prior: np.ndarray | None = None  # (N,) bool: registered only because it kept its prior pose
    init: str = "tree"  # where the sweeps started: "priors" or "tree" (what solver.init resolved to)


# --------------------------------------------------------------------------------------------- helpers


def weighted_umeyama(src: np.ndarray, dst: np.ndarray, w: np.ndarray, scale: bool = True
                     ) -> tuple[float, np.ndarray, np.ndarray]:
    """``s, R, t`` minimising ``sum w ||dst - (s R src + t)||^2`` (weighted Umeyama)."""
    ws = float(w.sum())
    if ws <= 0 or len(src) < 3:
        return 1.0, np.eye(3), np.zeros(3)
    mu_s = (w[:, None] * src).sum(0) / ws
    mu_d = (w[:, None] * dst).sum(0) / ws
    xs, xd = src - mu_s, dst - mu_d
    cov = (w[:, None] * xd).T @ xs / ws
    u, d, vt = np.linalg.svd(cov)
    fix = np.ones(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        fix[2] = -1.0
    r = (u * fix) @ vt
    var = float((w * (xs * xs).sum(1)).sum() / ws)
    s = float((d * fix).sum() / var) if scale and var > 0 else 1.0
    return s, r, mu_d - s * r @ mu_s


def fixed_rotation_fit(src: np.ndarray, dst: np.ndarray, w: np.ndarray, r: np.ndarray) -> tuple[float, np.ndarray]:
    """``s, t`` minimising ``sum w ||dst - (s R src + t)||^2`` for a given rotation ``R``."""
    ws = float(w.sum())
    if ws <= 0:
        return 1.0, np.zeros(3)
    y = src @ r.T
    my, md = (w[:, None] * y).sum(0) / ws, (w[:, None] * dst).sum(0) / ws
    yc = y - my
    den = float((w * (yc * yc).sum(1)).sum())
    s = float((w * (yc * (dst - md)).sum(1)).sum() / den) if den > 0 else 1.0
    s = s if s > 0 else 1.0
    return s, md - s * my


def _apply(s: float, r: np.ndarray, t: np.ndarray, x: np.ndarray) -> np.ndarray:
    return s * x @ r.T + t


def _rot_mean(rs: list[np.ndarray], ws: list[float]) -> np.ndarray:
    m = sum(w * r for r, w in zip(rs, ws, strict=True))
    u, _, vt = np.linalg.svd(m)
    d = np.sign(np.linalg.det(u @ vt))
    return u @ np.diag([1.0, 1.0, d]) @ vt


def pnp_pose(pts_j: np.ndarray, conf_j: np.ndarray, cam_j: Camera, stride: int = 4) -> np.ndarray | None:
    """Pose of camera j in camera i's frame from its pointmap expressed in frame i (PnP RANSAC)."""
    import cv2

    ys, xs = np.nonzero(conf_j[::stride, ::stride] > 0)
    if len(ys) < 12:
        return None
    obj = pts_j[::stride, ::stride][ys, xs].astype(np.float64)
    img = np.c_[xs * stride, ys * stride].astype(np.float64)  # pixel indices: OpenCV's frame, K_opencv
    ok, rvec, tvec, inl = cv2.solvePnPRansac(obj, img, cam_j.K_opencv, None, reprojectionError=3.0,
                                             iterationsCount=200, flags=cv2.SOLVEPNP_EPNP)
    if not ok or inl is None or len(inl) < 12:
        return None
    t_ji = np.eye(4)
    t_ji[:3, :3] = cv2.Rodrigues(rvec)[0]
    t_ji[:3, 3] = tvec.ravel()
    return np.linalg.inv(t_ji)


def rotation_cycle_outliers(pairs: dict[tuple[int, int], np.ndarray], max_deg: float = 5.0,
                            max_bad_share: float = 0.5) -> set[tuple[int, int]]:
    """Pairs whose relative rotation breaks most of the triangles it is in (``R_ab R_bc`` vs ``R_ac`` off by more
    than ``max_deg``); ``pairs`` maps ``(i, j)``, ``i < j``, to the pose of camera j in camera i's frame."""
    adj: dict[int, set[int]] = {}
    for i, j in pairs:
        adj.setdefault(i, set()).add(j)
        adj.setdefault(j, set()).add(i)
    tri = {q: [0, 0] for q in pairs}
    for a, b in pairs:
        for c in adj[a] & adj[b]:
            if c <= b:
                continue
            r = pairs[(a, b)][:3, :3] @ pairs[(b, c)][:3, :3]
            err = np.degrees(np.arccos(np.clip((np.trace(pairs[(a, c)][:3, :3].T @ r) - 1) / 2, -1, 1)))
            for q in ((a, b), (b, c), (a, c)):
                tri[q][0] += 1
                tri[q][1] += err > max_deg
    return {q for q, (n, bad) in tri.items() if n >= 2 and bad > max_bad_share * n}


def prior_gate(pairs: dict[tuple[int, int], tuple[np.ndarray, bool]], priors: np.ndarray, cfg: AlignConfig
               ) -> set[tuple[int, int]]:
    """Pairs whose relative pose contradicts the pose priors (``pairs`` maps ``(i, j)`` to ``(T_ij, metric)``).

    Repeated structure (a warehouse's identical shelf bays) gives pairs whose matches are self-consistent, so
    two-view checks pass, but that place the two cameras a bay apart: only an outside reference (odometry) tells.
    Rotation: off by more than ``prior_gate_deg`` + 3 x (prior rotation noise + drift). Translation of metric
    pairs: off by more than ``prior_gate_share`` + 3 x (noise + drift) shares of the prior centres' bbox diagonal.
    Scale-free pairs: direction off by more than 30 deg where the prior baseline exceeds that tolerance."""
    c = priors[:, :3, 3]
    diag = float(np.linalg.norm(c.max(0) - c.min(0))) or 1.0
    tol_m = diag * (cfg.gates.prior_share + 3 * (np.sqrt(2) * cfg.priors.noise_pos + cfg.priors.drift_pos))
    tol_deg = cfg.gates.prior_deg + 3 * (np.sqrt(2) * cfg.priors.noise_rot_deg + cfg.priors.drift_rot_deg)
    bad = set()
    for (i, j), (t_ij, metric) in pairs.items():
        rel = np.linalg.inv(priors[i]) @ priors[j]
        r = np.degrees(np.arccos(np.clip((np.trace(rel[:3, :3].T @ t_ij[:3, :3]) - 1) / 2, -1, 1)))
        if r > tol_deg:
            bad.add((i, j))
            continue
        dp, de = rel[:3, 3], t_ij[:3, 3]
        if metric:
            if np.linalg.norm(dp - de) > tol_m:
                bad.add((i, j))
        elif np.linalg.norm(dp) > tol_m and np.linalg.norm(de) > 0:
            cos = float(dp @ de / (np.linalg.norm(dp) * np.linalg.norm(de)))
            if cos < np.cos(np.radians(30.0)):
                bad.add((i, j))
    return bad


# ------------------------------------------------------------------------------------------ the problem


@dataclass
class _Edge:
    i: int
    j: int
    xi: np.ndarray  # n_i x 3 (frame i, subsampled)
    xj: np.ndarray
    ci: np.ndarray
    cj: np.ndarray
    t_ij: np.ndarray
    weight: float
    weight_mass: float = 0.0
    s: float = 1.0
    r: np.ndarray = field(default_factory=lambda: np.eye(3))
    t: np.ndarray = field(default_factory=lambda: np.zeros(3))


def _subsample(p: PairPointmap, stride: int) -> tuple[np.ndarray, ...]:
    pi, pj, ci, cj = p.strided(stride)
    return (pi.reshape(-1, 3).astype(np.float64), pj.reshape(-1, 3).astype(np.float64),
            ci.reshape(-1).astype(np.float64), cj.reshape(-1).astype(np.float64))


class _Flat:
    """Every edge's points of positive confidence in one array (edge by edge, view i's side then view j's), so a
    closed-form sweep is a few array operations instead of a Python loop over the pairs (warehouse:0's 1593 pairs:
    ~1 s a sweep in the loop). Points of zero confidence weigh nothing in any block; they only count towards a
    pair's three points (``support``)."""

    def __init__(self, edges: list[_Edge], offs: np.ndarray) -> None:
        x, c, pt, pt_all, n_edge = [], [], [], [], []
        for e in edges:
            n = 0
            for v, xx, cc in ((e.i, e.xi, e.ci), (e.j, e.xj, e.cj)):
                m = cc > 0
                x.append(xx[m])
                c.append(cc[m])
                pt.append(offs[v] + np.nonzero(m)[0])
                pt_all.append(offs[v] + np.arange(len(xx)))
                n += int(m.sum())
            n_edge.append(n)
        self.x = np.vstack(x) if x else np.zeros((0, 3))
        self.c = np.concatenate(c) if c else np.zeros(0)
        self.pt = np.concatenate(pt) if pt else np.zeros(0, int)  # row of each point in the views' stacked chi
        self.pt_all = np.concatenate(pt_all) if pt_all else np.zeros(0, int)
        self.n_edge = np.asarray(n_edge, int)
        self.start = np.concatenate([[0], np.cumsum(self.n_edge)[:-1]]).astype(int)
        self.edge_all = np.repeat(np.arange(len(edges)), [len(e.xi) + len(e.xj) for e in edges])
        # the prior pseudo-points' lever: the median distance of view i's points (its camera point included)
        self.length = np.array([float(np.median(np.linalg.norm(e.xi[e.ci > 0], axis=1))) if (e.ci > 0).any()
                                else 1.0 for e in edges])

    def sums(self, a: np.ndarray) -> np.ndarray:
        """Per edge: the sum of ``a`` (one value or row per point) over its points (0 for an edge with none)."""
        full = self.n_edge > 0
        out = np.zeros((len(self.n_edge),) + a.shape[1:])
        if full.any():
            out[full] = np.add.reduceat(a, self.start[full], axis=0)
        return out

    def transformed(self, edges: list[_Edge]) -> np.ndarray:
        """Every point moved by its pair's current Sim(3) (world frame)."""
        y = np.empty_like(self.x)
        for k, e in enumerate(edges):
            a, b = self.start[k], self.start[k] + self.n_edge[k]
            y[a:b] = _apply(e.s, e.r, e.t, self.x[a:b])
        return y


class _Problem:
    def __init__(self, n: int, edges: list[_Edge], sizes: list[int], priors: np.ndarray | None,
                 prior_w: float, cfg: AlignConfig) -> None:
        self.n, self.edges, self.sizes, self.cfg = n, edges, sizes, cfg
        self.priors, self.prior_w = priors, prior_w
        self.chi = [np.zeros((m, 3)) for m in sizes]
        self.chi_w = [np.zeros(m) for m in sizes]
        self.offs = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
        self.flat = _Flat(edges, self.offs)
        self.irls = np.ones(len(self.flat.c))  # per point of the flat arrays
        self.delta = 1e-3

    # camera poses implied by pair transforms
    def camera_candidates(self) -> dict[int, list[tuple[np.ndarray, np.ndarray, float]]]:
        cand: dict[int, list] = {}
        for e in self.edges:
            cand.setdefault(e.i, []).append((e.r, e.t, e.weight))
            cand.setdefault(e.j, []).append((e.r @ e.t_ij[:3, :3], e.s * e.r @ e.t_ij[:3, 3] + e.t, e.weight))
        return cand

    def camera_poses(self) -> tuple[np.ndarray, np.ndarray]:
        c2w = np.tile(np.eye(4), (self.n, 1, 1))
        reg = np.zeros(self.n, bool)
        for v, cs in self.camera_candidates().items():
            ws = [c[2] for c in cs]
            c2w[v, :3, :3] = _rot_mean([c[0] for c in cs], ws)
            c2w[v, :3, 3] = sum(w * c[1] for c, w in zip(cs, ws, strict=True)) / sum(ws)
            if self.cfg.solver.cam_weight > 0 and self.chi_w[v][-1] > 0:
                c2w[v, :3, 3] = self.chi[v][-1]  # the camera-centre point of chi (Eq. 10 with camera points)
            reg[v] = True
        return c2w, reg

    def _stacked(self, arrays: list[np.ndarray]) -> np.ndarray:
        return np.concatenate(arrays) if arrays else np.zeros(0)

    def update_chi(self) -> np.ndarray:
        """Each view's world pointmap: the confidence x IRLS-weighted mean of its pairs' points. Returns every point
        moved by its pair's Sim(3) (:meth:`_Flat.transformed`), which :meth:`residuals` may reuse while the pairs
        stay as they are."""
        f, total = self.flat, int(self.offs[-1])
        ww = f.c * self.irls
        y = f.transformed(self.edges)
        w = np.bincount(f.pt, ww, minlength=total)
        chi = np.stack([np.bincount(f.pt, ww * y[:, k], minlength=total) for k in range(3)], 1)
        ok = w > 0
        chi[ok] /= w[ok, None]
        for v in range(self.n):
            a, b = self.offs[v], self.offs[v + 1]
            self.chi[v], self.chi_w[v] = chi[a:b], w[a:b]
        return y

    def _prior_points(self, mass: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pseudo-correspondences of every edge (src in frame i, dst in world, weight; ``(E, 8, ...)``) from the
        priors of its cameras: each centre, and a point ``length`` along each axis."""
        ne = len(self.edges)
        tij = np.stack([e.t_ij for e in self.edges])
        s = np.array([e.s for e in self.edges])
        length = self.flat.length
        src, dst = np.zeros((ne, 8, 3)), np.zeros((ne, 8, 3))
        for side, (cam_r, cam_t, prior) in enumerate((
                (np.tile(np.eye(3), (ne, 1, 1)), np.zeros((ne, 3)), self.priors[[e.i for e in self.edges]]),
                (tij[:, :3, :3], tij[:, :3, 3], self.priors[[e.j for e in self.edges]]))):
            o = 4 * side
            src[:, o] = cam_t
            dst[:, o] = prior[:, :3, 3]
            src[:, o + 1:o + 4] = cam_t[:, None] + length[:, None, None] * cam_r.transpose(0, 2, 1)
            dst[:, o + 1:o + 4] = prior[:, None, :3, 3] + (s * length)[:, None, None] * prior[:, :3, :3].transpose(
                0, 2, 1)
        wc = self.prior_w * mass / 2
        wr = self.prior_w * self.cfg.priors.rot_share * mass / 6
        w = np.stack([wc, wr, wr, wr, wc, wr, wr, wr], 1)
        return src, dst, w

    def update_edges(self) -> None:
        """Each pair's Sim(3): the weighted Umeyama fit of its points (and the priors' pseudo-points) to chi,
        all pairs at once (:func:`weighted_umeyama`'s steps, batched)."""
        if not self.edges:
            return
        f = self.flat
        chi = self._stacked(self.chi).reshape(-1, 3)
        support = np.bincount(f.edge_all, self._stacked(self.chi_w)[f.pt_all] > 0, minlength=len(self.edges))
        w = f.c * self.irls
        dst = chi[f.pt]
        wsum = f.sums(w)
        if self.priors is not None:
            fallback = np.array([e.weight_mass for e in self.edges])
            ps, pd, pw = self._prior_points(np.where(wsum > 0, wsum, fallback))
            support = support + 8
        else:
            ps, pd, pw = np.zeros((len(self.edges), 0, 3)), np.zeros((len(self.edges), 0, 3)), \
                np.zeros((len(self.edges), 0))
        ws = wsum + pw.sum(1)
        safe = np.where(ws > 0, ws, 1.0)
        mu_s = (f.sums(w[:, None] * f.x) + (pw[..., None] * ps).sum(1)) / safe[:, None]
        mu_d = (f.sums(w[:, None] * dst) + (pw[..., None] * pd).sum(1)) / safe[:, None]
        pxs, pxd = ps - mu_s[:, None], pd - mu_d[:, None]
        cov = np.einsum("kpa,kpb->kab", pw[..., None] * pxd, pxs)
        var = (pw * (pxs * pxs).sum(2)).sum(1)
        for k in np.nonzero(f.n_edge)[0]:  # centred per pair, as weighted_umeyama (small products, no loop cost)
            a, b = f.start[k], f.start[k] + f.n_edge[k]
            xs = f.x[a:b] - mu_s[k]
            wxd = w[a:b, None] * (dst[a:b] - mu_d[k])
            cov[k] += wxd.T @ xs
            var[k] += float(w[a:b] @ (xs * xs).sum(1))
        cov /= safe[:, None, None]
        var /= safe
        u, d, vt = np.linalg.svd(cov)
        fix = np.ones((len(self.edges), 3))
        fix[np.linalg.det(u) * np.linalg.det(vt) < 0, 2] = -1.0
        r = (u * fix[:, None, :]) @ vt
        s = np.where(var > 0, (d * fix).sum(1) / np.where(var > 0, var, 1.0), 1.0)
        t = mu_d - s[:, None] * np.einsum("kab,kb->ka", r, mu_s)
        for k, e in enumerate(self.edges):
            if ws[k] > 0 and support[k] >= 3:
                e.s, e.r, e.t = float(s[k]), r[k], t[k]

    def residuals(self, moved: np.ndarray | None = None) -> float:
        """Eq. 10 cost (confidence-weighted non-squared norm; squared when not robust), normalised by the
        confidence mass, and refresh the IRLS weights. ``moved``: :meth:`update_chi`'s points, when the pairs have not
        changed since."""
        f = self.flat
        if not len(f.c):
            return 0.0
        chi = self._stacked(self.chi).reshape(-1, 3)
        r = np.linalg.norm(chi[f.pt] - (f.transformed(self.edges) if moved is None else moved), axis=1)
        tot = float((f.c * (r if self.cfg.solver.robust else r * r)).sum())
        self.irls = 1.0 / np.maximum(r, self.delta) if self.cfg.solver.robust else np.ones_like(r)
        return tot / max(float(f.c.sum()), 1e-12)

    def normalise_gauge(self) -> bool:
        """Without priors, fix the scale gauge (the pairs' scales' geometric mean 1); whether it moved anything."""
        if self.priors is not None or not self.edges:
            return False
        g = float(np.exp(np.mean([np.log(e.s) for e in self.edges])))
        for e in self.edges:
            e.s /= g
            e.t = e.t / g
        for v in range(self.n):
            self.chi[v] /= g
        return True

    def scene_scale(self) -> float:
        pts = np.vstack([c[w > 0] for c, w in zip(self.chi, self.chi_w, strict=True) if (w > 0).any()])
        return float(np.median(np.linalg.norm(pts - np.median(pts, 0), axis=1))) if len(pts) else 1.0


def _mst_init(prob: _Problem, comp: list[int]) -> None:
    """Place the pairs of one component along a maximum spanning tree of the pair scores."""
    cs = set(comp)
    idx = [k for k, e in enumerate(prob.edges) if e.i in cs]
    if not idx:
        return
    by_view: dict[int, list[int]] = {}
    for k in idx:
        by_view.setdefault(prob.edges[k].i, []).append(k)
        by_view.setdefault(prob.edges[k].j, []).append(k)
    best = max(idx, key=lambda k: prob.edges[k].weight)
    e0 = prob.edges[best]
    e0.s, e0.r, e0.t = 1.0, np.eye(3), np.zeros(3)
    placed: set[int] = set()
    done: set[int] = set()

    def place(v: int, x: np.ndarray, c: np.ndarray, e: _Edge) -> None:
        prob.chi[v] = _apply(e.s, e.r, e.t, x)
        prob.chi_w[v] = c.copy()
        placed.add(v)

    place(e0.i, e0.xi, e0.ci, e0)
    place(e0.j, e0.xj, e0.cj, e0)
    # camera rotations chained along the tree from the pairs' relative poses (the pointmaps then give scale and
    # translation only): two-view rotations are far more accurate than a Procrustes fit of noisy dense points
    rot = {e0.i: np.eye(3), e0.j: e0.t_ij[:3, :3].copy()}
    chain = prob.cfg.solver.init_rotations == "pairs"
    done.add(best)
    heap = [(-prob.edges[k].weight, k) for v in (e0.i, e0.j) for k in by_view[v] if k != best]
    heapq.heapify(heap)
    while heap:
        _, k = heapq.heappop(heap)
        if k in done:
            continue
        e = prob.edges[k]
        if e.i in placed and e.j in placed:
            continue
        done.add(k)
        known, new = (e.i, e.j) if e.i in placed else (e.j, e.i)
        xk, ck = (e.xi, e.ci) if known == e.i else (e.xj, e.cj)
        w = ck * (prob.chi_w[known] > 0)
        if chain:
            e.r = rot[known] if known == e.i else rot[known] @ e.t_ij[:3, :3].T
            e.s, e.t = fixed_rotation_fit(xk, prob.chi[known], w, e.r)
        else:
            e.s, e.r, e.t = weighted_umeyama(xk, prob.chi[known], w)
        rot[new] = e.r if new == e.i else e.r @ e.t_ij[:3, :3]
        xn, cn = (e.xj, e.cj) if new == e.j else (e.xi, e.ci)
        place(new, xn, cn, e)
        for k2 in by_view[new]:
            if k2 not in done:
                heapq.heappush(heap, (-prob.edges[k2].weight, k2))
    # the pairs off the tree: fit to both placed views
    for k in idx:
        if k in done:
            continue
        e = prob.edges[k]
        mi, mj = prob.chi_w[e.i] > 0, prob.chi_w[e.j] > 0
        src = np.vstack([e.xi[mi], e.xj[mj]])
        dst = np.vstack([prob.chi[e.i][mi], prob.chi[e.j][mj]])
        w = np.concatenate([e.ci[mi], e.cj[mj]])
        if chain:
            e.r = rot[e.i]
            e.s, e.t = fixed_rotation_fit(src, dst, w, e.r)
        else:
            e.s, e.r, e.t = weighted_umeyama(src, dst, w)


def _gauge_to_priors(prob: _Problem, comp: list[int]) -> None:
    """Move one component into the priors' frame: rotation by averaging, scale from the centre spread,
    translation from the centroid (works for two views, where Umeyama on centres alone is ill-posed)."""
    c2w, _ = prob.camera_poses()
    pri = prob.priors
    rs = [pri[v, :3, :3] @ c2w[v, :3, :3].T for v in comp]
    rot = _rot_mean(rs, [1.0] * len(rs))
    ce = np.array([c2w[v, :3, 3] for v in comp])
    cp = np.array([pri[v, :3, 3] for v in comp])
    spread_e = np.linalg.norm(ce - ce.mean(0), axis=1).sum()
    spread_p = np.linalg.norm(cp - cp.mean(0), axis=1).sum()
    s = spread_p / spread_e if spread_e > 1e-12 and spread_p > 1e-12 else 1.0
    t = cp.mean(0) - s * rot @ ce.mean(0)
    cs = set(comp)
    for e in prob.edges:
        if e.i in cs:
            e.s, e.r, e.t = s * e.s, rot @ e.r, s * rot @ e.t + t
    for v in comp:
        prob.chi[v] = _apply(s, rot, t, prob.chi[v])


def _adam(prob: _Problem, cfg: AlignConfig, progress: bool) -> list[float]:
    """DUSt3R's optimiser on Eq. 10: Adam, cosine schedule, all variables at once (torch, CPU)."""
    import torch

    scale = prob.scene_scale() or 1.0
    dt = torch.float64
    ne = len(prob.edges)
    offs = np.concatenate([[0], np.cumsum(prob.sizes)])
    xs, cs, eidx, pidx = [], [], [], []
    for k, e in enumerate(prob.edges):
        for v, x, c in ((e.i, e.xi, e.ci), (e.j, e.xj, e.cj)):
            m = c > 0
            xs.append(x[m] / scale)
            cs.append(c[m])
            eidx.append(np.full(m.sum(), k))
            pidx.append(offs[v] + np.nonzero(m)[0])
    x_all = torch.tensor(np.vstack(xs), dtype=dt)
    c_all = torch.tensor(np.concatenate(cs), dtype=dt)
    e_all = torch.tensor(np.concatenate(eidx), dtype=torch.long)
    p_all = torch.tensor(np.concatenate(pidx), dtype=torch.long)
    mass = float(c_all.sum())
    e_s = torch.tensor([np.log(e.s) for e in prob.edges], dtype=dt, requires_grad=True)
    r0 = torch.tensor(np.stack([e.r for e in prob.edges]), dtype=dt)
    e_w = torch.zeros(ne, 3, dtype=dt, requires_grad=True)  # axis-angle update on top of the init
    e_t = torch.tensor(np.stack([e.t for e in prob.edges]) / scale, dtype=dt, requires_grad=True)
    chi = torch.tensor(np.vstack(prob.chi) / scale, dtype=dt, requires_grad=True)
    pri = None if prob.priors is None else torch.tensor(prob.priors, dtype=dt)
    ei = torch.tensor([e.i for e in prob.edges])
    ej = torch.tensor([e.j for e in prob.edges])
    tij_t = torch.tensor(np.stack([e.t_ij[:3, 3] for e in prob.edges]) / scale, dtype=dt)
    opt = torch.optim.Adam([e_s, e_w, e_t, chi], lr=cfg.solver.adam_lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, cfg.solver.adam_steps)
    hist = []
    eye = torch.eye(3, dtype=dt)

    def rodrigues(w: torch.Tensor) -> torch.Tensor:
        th = torch.sqrt((w * w).sum(-1, keepdim=True) + 1e-24)
        k = w / th
        z = torch.zeros_like(k[:, 0])
        kx = torch.stack([z, -k[:, 2], k[:, 1], k[:, 2], z, -k[:, 0], -k[:, 1], k[:, 0], z], 1).view(-1, 3, 3)
        th = th[..., None]
        return eye + torch.sin(th) * kx + (1 - torch.cos(th)) * kx @ kx

    def params() -> tuple[torch.Tensor, torch.Tensor]:
        ls = e_s if pri is not None else e_s - e_s.mean()
        return torch.exp(ls), rodrigues(e_w) @ r0

    steps = range(cfg.solver.adam_steps)
    if progress:
        from shared.progress import progress as bar

        steps = bar(steps, desc="global alignment (adam)")
    threads = torch.get_num_threads()
    if len(x_all) < 200_000:
        torch.set_num_threads(1)  # small problems: thread start-up costs more than it saves
    for _ in steps:
        opt.zero_grad()
        s, r = params()
        pred = s[e_all, None] * torch.einsum("mab,mb->ma", r[e_all], x_all) + e_t[e_all]
        d = chi[p_all] - pred
        rr = torch.sqrt((d * d).sum(1) + 1e-18) if cfg.solver.robust else (d * d).sum(1)
        loss = (c_all * rr).sum() / mass
        if pri is not None:
            cj = s[:, None] * torch.einsum("kab,kb->ka", r, tij_t) + e_t
            pl = ((e_t - pri[ei, :3, 3] / scale) ** 2).sum() + ((cj - pri[ej, :3, 3] / scale) ** 2).sum()
            pl = pl + 0.1 * ((r - pri[ei, :3, :3]) ** 2).sum()
            loss = loss + prob.prior_w * pl / ne
        loss.backward()
        opt.step()
        sched.step()
        hist.append(float(loss.detach()))
    torch.set_num_threads(threads)
    with torch.no_grad():
        s, r = params()
    t = e_t.detach().numpy() * scale
    for k, e in enumerate(prob.edges):
        e.s, e.r, e.t = float(s[k]), r[k].numpy(), t[k]
    flat = chi.detach().numpy() * scale
    for v in range(prob.n):
        prob.chi[v] = flat[offs[v]:offs[v + 1]].copy()
    return hist


def global_align(n_views: int, pointmaps: list[PairPointmap], cameras: list[Camera],
                 priors: np.ndarray | None = None, prior_weight: float | None = None,
                 config: AlignConfig | None = None, progress: bool = True) -> Alignment:
    """Solve Eq. 10 for ``n_views`` views from pairwise pointmaps (see the module docs).

    Pairs with zero score (the backend failed on them) are dropped. Without priors, only the largest
    connected component of the remaining pairs is registered; with priors (``(N,4,4)`` c2w) every view is."""
    cfg = config or AlignConfig()
    if cfg.solver.method not in ("closed", "adam"):
        raise InputError(f"unknown alignment solver {cfg.solver.method!r} (closed, adam)")
    check_non_negative(cfg.solver, ("iters", "tol", "tol_deg", "adam_steps"), "align.solver.")
    if priors is not None:
        priors = np.asarray(priors, np.float64)
        if priors.shape != (n_views, 4, 4) or not np.all(np.isfinite(priors)):
            raise InputError(f"pose priors must be a finite ({n_views},4,4) array, got {priors.shape}")
    valid, dropped = [], []
    for p in pointmaps:
        p.validate()
        if not (0 <= p.i < n_views and 0 <= p.j < n_views):
            raise InputError(f"pointmap pair ({p.i}, {p.j}) is out of range for {n_views} views")
        (valid if p.weight > 0 and p.conf_i.any() and p.conf_j.any() else dropped).append(p)
    stride = cfg.solver.stride or (8 if valid and all(p.metric for p in valid) else 4)
    edges: list[_Edge] = []
    used: list[PairPointmap] = []
    for p in valid:
        t_ij = p.T_ij if p.T_ij is not None else pnp_pose(p.pts_j, p.conf_j, cameras[p.j])
        if t_ij is None:
            dropped.append(p)
            continue
        xi, xj, ci, cj = _subsample(p, stride)
        t_ij = np.asarray(t_ij, np.float64)
        mass = float(ci.sum() + cj.sum())
        # the cameras' centres as one more point of each view's pointmap (weight cam_weight x the pair's mass / 2)
        wc = cfg.solver.cam_weight * mass / 2
        xi, ci = np.vstack([xi, np.zeros((1, 3))]), np.append(ci, wc)
        xj, cj = np.vstack([xj, t_ij[None, :3, 3]]), np.append(cj, wc)
        e = _Edge(p.i, p.j, xi, xj, ci, cj, t_ij, p.weight)
        e.weight_mass = mass
        edges.append(e)
        used.append(p)
    if cfg.gates.cycle_deg > 0:
        bad = rotation_cycle_outliers({(e.i, e.j): e.t_ij for e in edges}, cfg.gates.cycle_deg)
        if bad:
            keep_k = [k for k, e in enumerate(edges) if (e.i, e.j) not in bad]
            dropped += [used[k] for k in range(len(edges)) if k not in set(keep_k)]
            edges, used = [edges[k] for k in keep_k], [used[k] for k in keep_k]
    if priors is not None and cfg.gates.prior:
        bad = prior_gate({(e.i, e.j): (e.t_ij, bool(p.metric)) for e, p in zip(edges, used, strict=True)}, priors,
                         cfg)
        if bad:
            keep_k = [k for k, e in enumerate(edges) if (e.i, e.j) not in bad]
            dropped += [used[k] for k in range(len(edges)) if k not in set(keep_k)]
            edges, used = [edges[k] for k in keep_k], [used[k] for k in keep_k]
    comps = pair_components(n_views, [(e.i, e.j) for e in edges])
    if priors is None:
        keep = set(comps[0]) if edges else set()
        sel = [k for k, e in enumerate(edges) if e.i in keep]
        edges, used = [edges[k] for k in sel], [used[k] for k in sel]
    sizes = [len(cameras[v].pixel_rays()[::stride, ::stride].reshape(-1, 3)) + 1 for v in range(n_views)]
    pw = cfg.priors.weight if prior_weight is None else prior_weight
    prob = _Problem(n_views, edges, sizes, priors, pw, cfg)
    if cfg.solver.init not in ("auto", "tree", "priors"):
        raise InputError(f"align.solver.init {cfg.solver.init!r}: expected auto, tree or priors")
    metric = bool(edges) and all(p.metric for p in used)
    if cfg.solver.init == "priors" and (priors is None or not metric):
        raise InputError("align.solver.init priors needs pose priors and metric pairs (the depth backend)")
    from_priors = priors is not None and metric and cfg.solver.init in ("auto", "priors")
    if from_priors:  # each pair's first camera at its prior, metric scale: the odometry is the start
        for e in edges:
            e.s, e.r, e.t = 1.0, priors[e.i, :3, :3].copy(), priors[e.i, :3, 3].copy()
        prob.update_chi()
    else:
        for comp in comps:
            if len(comp) > 1 and (priors is not None or comp == comps[0]):
                _mst_init(prob, comp)
                if priors is not None:
                    _gauge_to_priors(prob, comp)
    hist: list[float] = []
    if edges:
        prob.normalise_gauge()
        prob.delta = 1e-3 * prob.scene_scale()
        if cfg.solver.method == "closed":
            it = range(cfg.solver.iters)
            if progress:
                from shared.progress import progress as bar

                it = bar(it, desc="global alignment")
            prev = prob.residuals(prob.update_chi())
            hist.append(prev)
            rot = np.stack([e.r for e in prob.edges]) if cfg.solver.tol_deg > 0 else None
            for _ in it:
                prob.update_edges()
                moved = prob.update_chi()
                cur = prob.residuals(None if prob.normalise_gauge() else moved)
                hist.append(cur)
                if abs(prev - cur) <= cfg.solver.tol * max(abs(prev), 1e-12):
                    break
                prev = cur
                if rot is not None:  # every pair's rotation into the world (a camera's, as that pair sees it)
                    new = np.stack([e.r for e in prob.edges])  # turned by less than tol_deg in this sweep: converged
                    tr = np.einsum("nij,nij->n", rot, new)
                    rot = new
                    if np.degrees(np.arccos(np.clip((tr.min() - 1) / 2, -1.0, 1.0))) < cfg.solver.tol_deg:
                        break
        else:
            prob.update_chi()
            hist = _adam(prob, cfg, progress)
            hist.append(prob.residuals())  # the Eq. 10 cost in the closed solver's units and gauge
    c2w, reg = prob.camera_poses()
    placed = np.zeros(n_views, bool)
    if priors is not None:
        for v in range(n_views):
            if not reg[v]:
                c2w[v] = priors[v]
                reg[v] = placed[v] = True
    return Alignment(c2w, reg, used, [(e.s, e.r, e.t) for e in edges], hist,
                     [(p.i, p.j) for p in dropped], comps, placed, "priors" if from_priors else "tree")
