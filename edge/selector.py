"""The onboard Match Selector: a stream of RGB frames in, keyframes and the pairs that overlap out.

Per frame k: FAST + BRIEF (:mod:`edge.features`), a BoW vector ``v_k`` (:mod:`edge.vocabulary`), then

- **reference (Eq. 3 normaliser)**: the most recent earlier frame ``k - dt`` with ``dt < T_max`` whose raw
  score ``s(v_{k-dt}, v_k) > tau``; ``eta(v_i, v_k) = s(v_i, v_k) / s(v_{k-dt}, v_k)``. Without such a
  frame there is no normaliser (the frame is unlike its recent past). Frames with fewer than
  ``min_features`` descriptors (a blank wall) are skipped.
- **admission (Eq. 5)** and **pairs**, in one of two readings (``SelectorConfig.reading``):

  ``"literal"``: the paper's numbers as written. Frame k is admitted when the raw score of frame k-1 with
  the last keyframe is below ``thr_in``; an admitted frame is paired with every earlier keyframe whose
  ``eta > tau``. With the shipped vocabulary raw scores of unrelated views of one scene are ~0.02-0.04
  and of neighbouring frames ~0.1-0.3, so ``s < thr_in = 0.04`` fires only once a view shares nothing with
  the last keyframe (few keyframes, big gaps), and ``eta > tau = 0.03`` holds for nearly every pair
  (on fox: 7 keyframes, precision 0.39).

  ``"normalised"`` (the default, the reading chosen here): admission and pairing are decided on eta, which
  is free of the vocabulary's and the scene's score scale; tau and thr_in keep raw-score roles (tau: least
  score of a reference frame, as in the paper's criterion; thr_in: the raw floor of Eq. 5 and of a pair).
  When frame k drifts from the last keyframe (``eta(v_KF, v_k) < eta_in``, or raw ``s(v_KF, v_k) < thr_in``,
  or no reference), frame **k-1** is admitted (Eq. 5 looks at k-1: the last frame that still resembled the
  keyframe), so consecutive keyframes overlap; when k-1 is the last keyframe (or ``admit="current"``),
  frame k is. The decision for frame k then reports ``frame_index = k - 1``. A keyframe without a
  reference forms no pair. Otherwise its candidates are the last keyframe and the earlier keyframes with
  ``eta >= eta_pair`` from the inverted index (:mod:`edge.database`), best eta first. With ``verify`` (the
  default) the last keyframe is always a candidate (without a normaliser the others are the best raw
  scores), and the first ``candidates`` of them are checked geometrically (BRIEF matches within vocabulary
  nodes, fundamental matrix by USAC, ``>= min_inliers`` inliers) unless trusted: ``eta >= eta_trust``, or
  the last keyframe at most ``chain_gap`` stream frames back (neighbouring frames of a continuous flight
  overlap; this keeps the graph connected through fast turns). At most ``max_pairs`` survive (trusted
  first, then by inliers; the last keyframe kept whenever it passed).

With ``hold_share`` (frames given with a :class:`FrameGeometry`: depth and the drone's odometry pose), a frame the
BoW drift would admit is held back while its depth and the last keyframe's still see at least that share of each
other (:func:`shared.covisibility.depth_share`, both directions, ~5000 pixels): at 4 frames a second a flight's
BoW scores drop within two frames although the views still overlap, so the drift test alone keeps half the
frames. Earlier keyframes whose depth overlaps a new keyframe's by ``pair_share`` join the BoW candidates (best share
first; revisits the BoW scores miss), trusted from ``hold_share`` on (the chain link to the last keyframe among them)
and checked geometrically below it.

Each :meth:`MatchSelector.add_frame` costs one feature extraction, one BoW transform and at most ``T_max``
sparse scores; a new keyframe adds one inverted-index query and at most ``candidates`` geometric checks.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from functools import cached_property

import numpy as np

from edge.database import Database
from edge.features import FeatureConfig, FeatureExtractor, Features, match_descriptors
from edge.vocabulary import BowVector, Vocabulary, default_vocabulary, score
from shared.camera import Camera
from shared.pairs import PairSet
from shared.selection import READINGS, SelectorConfig

__all__ = ["MatchSelector", "SelectorConfig", "READINGS", "Decision", "FrameGeometry", "selector_features"]

HOLD_SAMPLES = 5000  # depth pixels a frame's geometry keeps for the overlap checks (hold_share, pair_share)


@dataclass
class FrameGeometry:
    """What the drone knows of a frame's geometry: its camera (at the depth map's size), z-depth in metres (0:
    none) and the camera pose its odometry gives (OpenCV c2w)."""

    camera: Camera
    c2w: np.ndarray
    depth: np.ndarray

    def coarse(self, samples: int = HOLD_SAMPLES) -> FrameGeometry:
        """The same view with its depth map resized (nearest) to about ``samples`` pixels."""
        import cv2

        h, w = self.depth.shape[:2]
        f = min(1.0, float(np.sqrt(samples / (h * w))))
        cw, ch = max(1, int(round(w * f))), max(1, int(round(h * f)))
        if (cw, ch) == (w, h):
            return self
        depth = cv2.resize(np.asarray(self.depth, np.float32), (cw, ch), interpolation=cv2.INTER_NEAREST)
        return FrameGeometry(self.camera.scaled_to(cw, ch), np.asarray(self.c2w, np.float64), depth)

    @cached_property
    def reach(self) -> float:
        """The farthest valid depth (m; 0 without any); once per view, as a keyframe's is read for every later
        keyframe's pair candidates."""
        d = self.depth[np.isfinite(self.depth) & (self.depth > 0)]
        return float(d.max()) if d.size else 0.0


def view_share(a: FrameGeometry, b: FrameGeometry) -> float:
    """Share of two frames' depth that sees the other frame with consistent depth, the stricter direction
    (:func:`shared.covisibility.depth_share`; give :meth:`FrameGeometry.coarse` views for speed). 0 at once when
    the cameras are farther apart than both depths reach."""
    from shared.covisibility import depth_share

    if np.linalg.norm(np.asarray(a.c2w)[:3, 3] - np.asarray(b.c2w)[:3, 3]) > a.reach + b.reach:
        return 0.0
    ab = depth_share(a.depth, a.camera, a.c2w, b.depth, b.camera, b.c2w)
    if ab == 0.0:
        return 0.0
    return min(ab, depth_share(b.depth, b.camera, b.c2w, a.depth, a.camera, a.c2w))


def selector_features(config: SelectorConfig) -> FeatureConfig:
    """The feature extractor's settings of a selector config."""
    return FeatureConfig(fast_threshold=config.fast_threshold, max_keypoints=config.max_keypoints)


@dataclass
class Decision:
    """What the selector did with one frame."""

    frame_index: int  # index of the frame in the stream (k, or k-1 when Eq. 5 admits the previous frame)
    admitted: bool  # became a keyframe
    keyframe_index: int | None  # its index among keyframes when admitted
    pairs: list[tuple[int, int]]  # new pairs (keyframe indices, i < j) formed by this frame
    timings_ms: dict[str, float]  # fast, brief, bow, verify (geometric checks), total
    name: str = ""  # name of the frame ``frame_index`` refers to
    eta_keyframe: float | None = None  # eta of the current frame against the last keyframe (None: no reference)


@dataclass
class _Recent:
    index: int
    name: str
    bow: BowVector
    s_ref: float | None  # Eq. 3 normaliser of this frame
    features: Features | None = None
    groups: np.ndarray | None = None  # vocabulary node of each descriptor at ``match_level``
    geometry: FrameGeometry | None = None
    share: float | None = None  # view_share with the last keyframe, once computed


@dataclass
class _Stats:
    n: int = 0
    sums: dict[str, float] = field(default_factory=lambda: {"fast": 0.0, "brief": 0.0, "bow": 0.0, "verify": 0.0,
                                                            "total": 0.0})


class MatchSelector:
    """Streaming Match Selector (see the module docstring); one :meth:`add_frame` per camera frame."""

    def __init__(self, config: SelectorConfig | None = None, vocabulary: Vocabulary | None = None,
                 clock: Callable[[], float] = time.perf_counter):
        """``clock`` times the stages (wall time by default; ``time.thread_time`` gives CPU time on a shared
        machine)."""
        self.config = config or SelectorConfig()
        self._clock = clock
        self.vocabulary = vocabulary if vocabulary is not None else default_vocabulary()
        self._fe = FeatureExtractor(selector_features(self.config), clock)
        self._db = Database()
        self._recent: deque[_Recent] = deque(maxlen=self.config.t_max)
        self._kf_frames: list[int] = []
        self._kf_features: list[tuple[Features, np.ndarray | None] | None] = []
        self._kf_geometry: list[FrameGeometry | None] = []  # each keyframe's coarse view (hold_share, pair_share)
        self._n_geometry = 0  # frames that came with depth and a pose (hold_share applied to them only)
        self._n = 0
        self._stats = _Stats()
        self._t_hold = 0.0  # ms of this frame's hold checks, hold_share and keep_inliers (counted as verify)
        self.keyframes: list[str] = []
        self.pairs: list[tuple[int, int]] = []

    # ------------------------------------------------------------------------------------ stream

    @property
    def frames_seen(self) -> int:
        return self._n

    @property
    def keyframe_frames(self) -> list[int]:
        """Stream indices of the keyframes."""
        return list(self._kf_frames)

    def add_frame(self, image: np.ndarray, name: str | None = None, geometry: FrameGeometry | None = None) -> Decision:
        """Process one HxWx3 RGB frame (uint8, or float in [0, 1]) and, where known, its depth and odometry pose
        (``geometry``, for ``hold_share``); :class:`InputError` leaves state as it was."""
        name = name if name is not None else f"frame_{self._n:06d}"
        t0 = self._clock()
        feats, tm = self._fe.extract(image, name)
        t1 = self._clock()
        words, groups = self.vocabulary.words_and_nodes(feats.descriptors, self.config.match_level)
        bow = self.vocabulary.bow_from_words(words)
        tm["bow"] = (self._clock() - t1) * 1e3
        d = self.add_bow(bow, name, feats, groups, geometry)
        tm["bow"] += d.timings_ms.get("bow", 0.0)
        tm["verify"] = d.timings_ms.get("verify", 0.0)
        tm["total"] = (self._clock() - t0) * 1e3
        d.timings_ms = tm
        self._stats.n += 1
        for k in tm:
            self._stats.sums[k] = self._stats.sums.get(k, 0.0) + tm[k]
        return d

    def add_bow(self, bow: BowVector, name: str, features: Features | None = None,
                groups: np.ndarray | None = None, geometry: FrameGeometry | None = None) -> Decision:
        """The selector's logic on a frame's BoW vector (:meth:`add_frame` after the features); without
        ``features`` no pair can be verified geometrically."""
        t0 = self._clock()
        cfg = self.config
        k = self._n
        if not len(bow) or (features is not None and len(features) < cfg.min_features):
            # a textureless frame (blank wall, blur, lens cap) says nothing: skip it, keep the state
            self._n += 1
            return Decision(k, False, None, [], {"bow": (self._clock() - t0) * 1e3, "verify": 0.0}, name, None)
        s_ref = None
        for r in reversed(self._recent):  # most recent first: dt = 1, 2, ... < t_max
            s = score(r.bow, bow)
            if s > cfg.tau:
                s_ref = s
                break
        coarse = geometry.coarse() if geometry is not None and cfg.hold_share > 0 else None
        self._n_geometry += coarse is not None
        cur = _Recent(k, name, bow, s_ref, features, groups, coarse)
        eta_kf = None
        admit: _Recent | None = None
        if not self.keyframes:
            admit = cur
        else:
            last_kf = self._db.vector(len(self.keyframes) - 1)
            s_kf = score(bow, last_kf)
            eta_kf = s_kf / s_ref if s_ref else None
            prev = self._recent[-1]
            if cfg.reading == "literal":
                if score(prev.bow, last_kf) < cfg.thr_in:
                    admit = cur
            elif (eta_kf is None or eta_kf < cfg.eta_in or s_kf < cfg.thr_in) and not self._holds(cur):
                use_prev = cfg.admit == "previous" and prev.index != self._kf_frames[-1]
                admit = prev if use_prev else cur
        new_pairs: list[tuple[int, int]] = []
        kf_index = None
        t_verify, self._t_hold = self._t_hold, 0.0
        if admit is not None:
            kf_index = len(self.keyframes)
            tv = self._clock()
            new_pairs = self._pairs_for(admit, kf_index)
            t_verify += (self._clock() - tv) * 1e3
            self._db.add(admit.bow)
            self.keyframes.append(admit.name)
            self._kf_frames.append(admit.index)
            keep = cfg.verify and admit.features is not None
            self._kf_features.append((admit.features, admit.groups) if keep else None)
            self._kf_geometry.append(admit.geometry)
            self.pairs.extend(new_pairs)
        self._recent.append(cur)
        self._n += 1
        ref = admit if admit is not None else cur
        return Decision(ref.index, admit is not None, kf_index, new_pairs,
                        {"bow": (self._clock() - t0) * 1e3 - t_verify, "verify": t_verify}, ref.name, eta_kf)

    def _share(self, f: _Recent) -> float | None:
        """:func:`view_share` of ``f`` with the last keyframe (None without ``hold_share`` or a geometry)."""
        if self.config.hold_share <= 0 or f.geometry is None or not self._kf_geometry \
                or self._kf_geometry[-1] is None:
            return None
        if f.share is None:
            t = self._clock()
            f.share = view_share(f.geometry, self._kf_geometry[-1])
            self._t_hold += (self._clock() - t) * 1e3
        return f.share

    def _shares(self, f: _Recent, last: int) -> dict[int, float]:
        """With ``hold_share`` and a geometry: :func:`view_share` of ``f`` with each earlier keyframe that has one,
        those at ``pair_share`` or more (the last keyframe's from :meth:`_share`)."""
        cfg = self.config
        if cfg.hold_share <= 0 or f.geometry is None:
            return {}
        out = {}  # timed with the pairs (verify)
        for i, g in enumerate(self._kf_geometry):
            if g is None:
                continue
            s = view_share(f.geometry, g) if i != last or f.share is None else f.share
            if i == last:
                f.share = s
            if s >= cfg.pair_share:
                out[i] = s
        return out

    def _holds(self, f: _Recent) -> bool:
        """The geometry has not moved on although the BoW score says so (dense streams: 4 frames a second):
        ``hold_share``, the frame's depth and the last keyframe's still see that share of each other; or
        ``keep_inliers``, the frame still shares that many epipolar inliers with the last keyframe."""
        cfg = self.config
        share = self._share(f)
        if share is not None and share >= cfg.hold_share:
            return True
        last = self._kf_features[-1] if self._kf_features else None
        if cfg.keep_inliers <= 0 or not cfg.verify or f.features is None or last is None:
            return False
        t = self._clock()
        n = self._inliers((f.features, f.groups), last)
        self._t_hold += (self._clock() - t) * 1e3
        return n >= cfg.keep_inliers

    def _pairs_for(self, f: _Recent, kf_index: int) -> list[tuple[int, int]]:
        cfg = self.config
        if kf_index == 0:
            return []
        raw = self._db.scores(f.bow)
        if cfg.reading == "literal":
            eta = raw / (f.s_ref if f.s_ref else 1.0)
            return [(int(i), kf_index) for i in np.flatnonzero(eta > cfg.tau)]
        last = kf_index - 1
        eta = raw / f.s_ref if f.s_ref else None
        verify = cfg.verify and f.features is not None
        if not verify:
            if eta is None:  # no normaliser: the frame is unlike its recent past, no pair can be trusted
                return []
            order = [int(i) for i in np.lexsort((np.arange(len(eta)), -eta)) if i != last]
            cands = ([last] if raw[last] > cfg.thr_in else []) + [
                i for i in order if eta[i] >= cfg.eta_pair and raw[i] > cfg.thr_in]
            return sorted((i, kf_index) for i in cands[: cfg.max_pairs])
        # with the geometric check the last keyframe is always a candidate; without a normaliser the others
        # are the best raw scores, and none is trusted unchecked
        key = raw if eta is None else eta
        order = [int(i) for i in np.lexsort((np.arange(len(key)), -key)) if i != last]
        bow = [i for i in order if raw[i] > cfg.thr_in and (eta is None or eta[i] >= cfg.eta_pair)]
        eta = np.zeros_like(raw) if eta is None else eta
        shares = self._shares(f, last)  # earlier keyframes the depth and odometry say overlap (hold_share)
        geo = sorted(shares, key=lambda i: (-shares[i], i))
        cands = [last] + [i for i in dict.fromkeys(geo + bow) if i != last]
        chain = f.index - self._kf_frames[last] <= cfg.chain_gap
        trusted = [i for i in cands[: cfg.candidates] if eta[i] >= cfg.eta_trust or (i == last and chain)
                   or shares.get(i, 0.0) >= cfg.hold_share > 0]
        inl: dict[int, int] = {}
        good: list[int] = []
        for i in cands[: cfg.candidates]:  # best eta first; stop once max_pairs pairs are certain
            if len(trusted) + len(good) >= cfg.max_pairs and (last in trusted or last in good):
                break
            if i not in trusted:
                inl[i] = self._inliers((f.features, f.groups), self._kf_features[i])
                if inl[i] >= cfg.min_inliers:
                    good.append(i)
        keep = (trusted + sorted(good, key=lambda i: (-inl[i], i)))[: cfg.max_pairs]
        if (last in trusted or last in good) and last not in keep:  # the chain link ties consecutive keyframes
            keep[-1] = last
        return sorted((i, kf_index) for i in keep)

    def _inliers(self, a: tuple | None, b: tuple | None) -> int:
        """RANSAC fundamental-matrix inliers among mutual BRIEF matches of two frames."""
        if a is None or b is None:
            return 0
        return epipolar_inliers(a[0], b[0], self.config.ransac_px, groups_a=a[1], groups_b=b[1])

    # ------------------------------------------------------------------------------------ results

    def mean_timings_ms(self) -> dict[str, float]:
        """Mean per-frame time of each stage over the frames seen (ms)."""
        n = max(self._stats.n, 1)
        return {k: v / n for k, v in self._stats.sums.items()}

    def pair_score(self, i: int, j: int) -> float:
        """The BoW score (Eq. 3's L1 score) of keyframes ``i`` and ``j``."""
        return float(score(self._db.vector(i), self._db.vector(j)))

    def keyframe_data(self, i: int) -> tuple[Features | None, BowVector]:
        """Keyframe ``i``'s features (None when verification is off) and BoW vector, for publishing."""
        kept = self._kf_features[i]
        return (kept[0] if kept is not None else None), self._db.vector(i)

    def pair_set(self) -> PairSet:
        """Keyframes and pairs so far as a :class:`shared.pairs.PairSet` (strategy ``"bow"``)."""
        params = asdict(self.config)
        params.update({"vocabulary_words": self.vocabulary.n_words, "vocabulary_k": self.vocabulary.k,
                       "vocabulary_levels": self.vocabulary.levels, "frames": self._n,
                       "frames_with_geometry": self._n_geometry})  # hold_share and pair_share acted on these only
        t = self.mean_timings_ms()
        return PairSet(list(self.keyframes), list(self.pairs), "bow", params, t["total"],
                       {"ms_per_frame_split": t, "keyframe_frames": list(self._kf_frames)})


def epipolar_inliers(a: Features, b: Features, ransac_px: float = 2.0, max_hamming: int = 64,
                     groups_a: np.ndarray | None = None, groups_b: np.ndarray | None = None) -> int:
    """Geometric check of a candidate pair: mutual-nearest BRIEF matches (Hamming <= ``max_hamming``, within
    the same vocabulary node when groups are given) that are inliers of a fundamental matrix fitted by
    OpenCV's USAC (RANSAC with local optimisation; deterministic for given inputs)."""
    import cv2

    if len(a) < 8 or len(b) < 8:
        return 0
    m = match_descriptors(a.descriptors, b.descriptors, groups_a, groups_b, max_hamming)
    if len(m) < 8:
        return 0
    pa = a.xy[m[:, 0]].astype(np.float64)
    pb = b.xy[m[:, 1]].astype(np.float64)
    try:
        f, mask = cv2.findFundamentalMat(pa, pb, cv2.USAC_FAST, ransac_px, 0.99, 300)
    except cv2.error:  # degenerate matches (e.g. all on a line): USAC finds no model and asserts instead of saying so
        return 0
    if f is None or mask is None:
        return 0
    return int(mask.sum())
