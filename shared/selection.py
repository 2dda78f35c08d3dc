"""Settings of pair selection: the Match Selector's thresholds (run onboard by ``edge``, recorded by the server in
``pairs.json`` and ``config.json``) and the select stage's. Here so both sides read one definition."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from shared.errors import InputError

READINGS = ("normalised", "literal")


@dataclass
class SelectorConfig:
    """Thresholds of the Match Selector (:mod:`edge.selector`). ``tau``/``thr_in`` are the paper's; the rest
    are this implementation's."""

    tau: float = 0.03
    """pair threshold on eta (literal reading); least raw score of a reference frame (both readings)"""
    thr_in: float = 0.04
    """admission threshold on a raw score (literal); least raw score of a pair (normalised)"""
    t_max: int = 4
    """reference frame k-dt with 1 <= dt < t_max"""
    reading: Literal["normalised", "literal"] = "normalised"
    """which reading of the paper's thresholds: decide on the normalised score eta, or on raw scores"""
    eta_in: float = 0.6
    """normalised: admit a keyframe when eta(last keyframe, k) drops below this"""
    eta_pair: float = 0.3
    """normalised: pair candidates are earlier keyframes whose eta is at least this"""
    max_pairs: int = 3
    """normalised: pairs formed by one new keyframe (the last keyframe included)"""
    admit: Literal["previous", "current"] = "previous"
    """normalised: admit frame k-1 ("previous", Eq. 5) or frame k ("current")"""
    verify: bool = True
    """normalised: keep a candidate pair only if its BRIEF matches fit an epipolar geometry"""
    eta_trust: float = 0.8
    """normalised + verify: candidates this similar are kept without the geometric check"""
    chain_gap: int = 2
    """normalised + verify: the last keyframe at most this many frames back is kept unchecked"""
    candidates: int = 6
    """normalised + verify: earlier keyframes checked per new keyframe (best eta first)"""
    min_inliers: int = 40
    """normalised + verify: RANSAC fundamental-matrix inliers that make a pair real"""
    keep_inliers: int = 0
    """normalised + verify: a frame the BoW score would admit is held back while it still shares this many
    inliers with the last keyframe (0: off)"""
    hold_share: float = 0.3
    """normalised: a frame the BoW score would admit is held back while its depth, placed by the drone's odometry,
    and the last keyframe's still see this share of each other (the stricter direction; 0: off; only for frames
    given with depth and a pose)"""
    pair_share: float = 0.3
    """normalised + hold_share: earlier keyframes whose depth and the new keyframe's see at least this share of each
    other (odometry poses) are pair candidates too, best share first, trusted at ``hold_share`` or more and checked
    geometrically below it (0.3: the ground truth's covisibility)"""
    ransac_px: float = 2.0
    """normalised + verify: inlier threshold in pixels (at the selector's image size)"""
    match_level: int = 2
    """normalised + verify: BRIEF matches are sought among descriptors sharing this vocabulary tree node"""
    min_features: int = 30
    """frames with fewer BRIEF descriptors are skipped (neither keyframe nor reference)"""
    fast_threshold: int = 20
    """FAST corner threshold"""
    max_keypoints: int = 1000
    """most FAST keypoints kept per frame"""

    def __post_init__(self) -> None:
        if self.reading not in READINGS:
            raise InputError(f"reading must be one of {READINGS}, got {self.reading!r}")
        if self.admit not in ("previous", "current"):
            raise InputError(f"admit must be 'previous' or 'current', got {self.admit!r}")
        if self.t_max < 2:
            raise InputError(f"t_max must be at least 2 (dt < t_max), got {self.t_max}")
        if self.max_pairs < 1:
            raise InputError(f"max_pairs must be at least 1, got {self.max_pairs}")
        for k in ("tau", "thr_in", "eta_in", "eta_pair", "eta_trust"):
            v = getattr(self, k)
            if not math.isfinite(v) or v < 0:
                raise InputError(f"{k} must be a finite non-negative number, got {v}")
        for k in ("hold_share", "pair_share"):
            v = getattr(self, k)
            if not (math.isfinite(v) and 0 <= v < 1):
                raise InputError(f"{k} must be in [0, 1), got {v}")


@dataclass
class SelectConfig:
    """The select stage: which frames become keyframes and which pairs overlap."""

    strategy: str = "bow"
    """pair selection: bow (the Match Selector) | complete (every pair) | swin-K (each frame with its next K);
    bow on a mission dataset keeps the pairs its onboard selector emitted (its pairs.json)"""
    max_size: int | None = 640
    """long image side (pixels) the selector sees"""
    selector: SelectorConfig = field(default_factory=SelectorConfig)
    """the Match Selector's thresholds (strategy bow)"""
