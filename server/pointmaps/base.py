"""The pointmap interface every backend implements, and the backend registry."""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from shared.errors import InputError


@dataclass
class PairPointmap:
    """Pointmaps of views ``i`` and ``j`` (indices into the views list), both in view ``i``'s camera frame
    (OpenCV axes), at the size of each view's image, with a confidence per pixel (0 = no point).

    ``T_ij`` is the pose of camera ``j`` in camera ``i``'s frame (4x4 rigid, in the pair's own units) when the
    backend knows it; the aligner estimates it by PnP from ``pts_j`` otherwise (as DUSt3R does)."""

    i: int
    j: int
    pts_i: np.ndarray  # HixWix3
    pts_j: np.ndarray  # HjxWjx3
    conf_i: np.ndarray  # HixWi, >= 0
    conf_j: np.ndarray  # HjxWj, >= 0
    T_ij: np.ndarray | None = None
    score: float | None = None  # pair quality for the spanning tree (default: summed confidence)
    metric: bool = False  # T_ij and the points are in metres (depth backend), not up to scale
    seeded: bool = False  # T_ij was refined from the odometry's relative pose, image matching having failed
    from_depth: bool = False  # the maps are the views' depth maps, view j's moved by T_ij (:func:`depth_pair_maps`)

    def validate(self, name: str | None = None) -> PairPointmap:
        """Raise InputError naming the pair when shapes disagree or values are not finite."""
        tag = name or f"pointmap of pair ({self.i}, {self.j})"
        for side, p, c in (("i", self.pts_i, self.conf_i), ("j", self.pts_j, self.conf_j)):
            if p.ndim != 3 or p.shape[2] != 3:
                raise InputError(f"{tag}: pts_{side} must be HxWx3, got {p.shape}")
            if c.shape != p.shape[:2]:
                raise InputError(f"{tag}: conf_{side} shape {c.shape} does not match pts_{side} {p.shape[:2]}")
            if not np.all(np.isfinite(p)):
                raise InputError(f"{tag}: pts_{side} contains NaN or infinite values")
            if not np.all(np.isfinite(c)) or np.any(c < 0):
                raise InputError(f"{tag}: conf_{side} must be finite and >= 0")
        return self._check_pose(tag)

    def _check_pose(self, tag: str) -> PairPointmap:
        """The checks every pair shares: two different views, ``T_ij`` absent or a finite 4x4."""
        if self.i == self.j:
            raise InputError(f"{tag}: a pair needs two different views")
        if self.T_ij is not None:
            t = np.asarray(self.T_ij, np.float64)
            if t.shape != (4, 4) or not np.all(np.isfinite(t)):
                raise InputError(f"{tag}: T_ij must be a finite 4x4 matrix")
        return self

    def save(self, path) -> None:  # noqa: ANN001 - str | Path
        """Write to ``.npz``: float32 maps, ``T_ij`` and ``score`` (NaN when absent); a ``from_depth`` pair keeps
        its pose, score and map sizes alone (a few hundred bytes instead of ~2.3 MB at 320x240), since
        :meth:`load` rebuilds its maps from the views' depth."""
        head = {"i": self.i, "j": self.j, "score": np.nan if self.score is None else float(self.score),
                "T_ij": np.full((4, 4), np.nan) if self.T_ij is None else np.asarray(self.T_ij, np.float64),
                "metric": bool(self.metric), "seeded": bool(self.seeded), "from_depth": bool(self.from_depth)}
        if self.from_depth:
            np.savez(path, shape_i=np.array(self.conf_i.shape), shape_j=np.array(self.conf_j.shape), **head)
        else:
            np.savez(path, pts_i=self.pts_i.astype(np.float32), pts_j=self.pts_j.astype(np.float32),
                     conf_i=self.conf_i.astype(np.float32), conf_j=self.conf_j.astype(np.float32), **head)

    @classmethod
    def load(cls, path, views=None) -> PairPointmap:  # noqa: ANN001 - str | Path, list or dict of View
        """Read what :meth:`save` wrote; a ``from_depth`` pair's maps are rebuilt from ``views[i]`` and
        ``views[j]`` (a list or dict of the views the pair's indices refer to, with their depth at the size the
        backend saw).
        InputError naming the file when it is not such a file or the views do not fit it."""
        try:
            with np.load(path) as z:
                t = z["T_ij"] if "T_ij" in z else np.full((4, 4), np.nan)
                sc = float(z["score"]) if "score" in z else float("nan")
                flags = {k: bool(z[k]) if k in z else False for k in ("metric", "seeded", "from_depth")}
                i, j, t = int(z["i"]), int(z["j"]), None if np.isnan(t).any() else t
                if flags["from_depth"]:
                    shapes = (tuple(int(x) for x in z["shape_i"]), tuple(int(x) for x in z["shape_j"]))
                else:
                    maps = (z["pts_i"], z["pts_j"], z["conf_i"], z["conf_j"])
        except (OSError, KeyError, ValueError, EOFError) as e:
            raise InputError(f"{path}: not a pointmap file ({e})") from e
        if flags["from_depth"]:
            if views is None:
                raise InputError(f"{path}: a depth pair's file keeps its pose alone; loading it needs the views")
            try:
                if min(i, j) < 0:
                    raise IndexError(min(i, j))
                vi, vj = views[i], views[j]
            except (IndexError, KeyError) as e:
                raise InputError(f"{path}: pair ({i}, {j}) refers to a view not given ({e})") from e
            for v, shape in ((vi, shapes[0]), (vj, shapes[1])):
                if v.depth is None or v.depth.shape != shape:
                    raise InputError(f"{path}: view {v.name!r} has no depth map of the pair's size {shape} "
                                     f"({'none' if v.depth is None else v.depth.shape})")
            return DepthPairPointmap(i, j, vi, vj, t, None if np.isnan(sc) else sc, flags["metric"],
                                     flags["seeded"]).validate(str(path))
        pm = cls(i, j, *maps, t, None if np.isnan(sc) else sc, **flags)
        return pm.validate(str(path))

    @staticmethod
    def indices(path) -> tuple[int, int]:  # noqa: ANN001 - str | Path
        """The pair's view indices ``(i, j)`` as the file stores them (its maps not read)."""
        try:
            with np.load(path) as z:
                return int(z["i"]), int(z["j"])
        except (OSError, KeyError, ValueError, EOFError) as e:
            raise InputError(f"{path}: not a pointmap file ({e})") from e

    @staticmethod
    def reindex(path, i: int, j: int) -> None:  # noqa: ANN001 - str | Path
        """Rewrite the file's view indices (the pair graph grew: the same two views sit at other indices)."""
        with np.load(path) as z:
            data = {k: z[k] for k in z.files}
        data["i"], data["j"] = i, j
        np.savez(path, **data)

    @property
    def weight(self) -> float:
        return float(self.score) if self.score is not None else float(self.conf_i.sum() + self.conf_j.sum())

    def strided(self, stride: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``pts_i, pts_j, conf_i, conf_j`` at every ``stride``-th pixel of each axis (what the aligner and the
        fusion read)."""
        return (self.pts_i[::stride, ::stride], self.pts_j[::stride, ::stride], self.conf_i[::stride, ::stride],
                self.conf_j[::stride, ::stride])


class DepthPairPointmap(PairPointmap):
    """A depth pair (``from_depth``) whose maps are made from its two views' depth maps on each access and never
    kept: its state is the two views (held anyway), ``T_ij`` and the score. A mission's 1593 pairs held 3.7 GB as
    arrays; the aligner and the fusion read them strided (:meth:`strided` makes only those pixels), so this holds
    nothing per pair. Its maps equal :func:`depth_pair_maps` of the views."""

    def __init__(self, i: int, j: int, vi, vj, T_ij: np.ndarray | None, score: float | None,  # noqa: ANN001
                 metric: bool = True, seeded: bool = False) -> None:
        self.i, self.j, self.views = i, j, (vi, vj)
        self.T_ij, self.score, self.metric, self.seeded, self.from_depth = T_ij, score, metric, seeded, True

    def __repr__(self) -> str:
        return (f"DepthPairPointmap(i={self.i}, j={self.j}, views=({self.views[0].name!r}, {self.views[1].name!r}), "
                f"score={self.score}, metric={self.metric}, seeded={self.seeded})")

    pts_i = property(lambda self: self.strided(1)[0], doc="view i's points (made on access)")
    pts_j = property(lambda self: self.strided(1)[1], doc="view j's points in view i's frame (made on access)")
    conf_i = property(lambda self: _depth_conf(self.views[0], self.T_ij, 1), doc="1 where view i has depth")
    conf_j = property(lambda self: _depth_conf(self.views[1], self.T_ij, 1), doc="1 where view j has depth")

    def strided(self, stride: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        return depth_pair_maps(*self.views, self.T_ij, stride)

    def validate(self, name: str | None = None) -> DepthPairPointmap:
        """Raise InputError naming the pair when its views' depth maps are not finite and >= 0, or ``T_ij`` is
        not a finite 4x4 (its maps are made from both, so they are then valid)."""
        tag = name or f"pointmap of pair ({self.i}, {self.j})"
        for v in self.views:
            d = getattr(v, "depth", None)
            if d is None or d.ndim != 2 or not np.all(np.isfinite(d)) or np.any(d < 0):
                raise InputError(f"{tag}: view {v.name!r} needs a finite depth map >= 0")
        return self._check_pose(tag)


class PointmapBackend:
    """Turns a pair of views into a :class:`PairPointmap`."""

    name = "base"
    uses_seed = False  # whether :meth:`infer` can start from the odometry's relative pose (``seed``)

    def infer(self, vi, vj, i: int, j: int, seed: np.ndarray | None = None) -> PairPointmap:  # noqa: ANN001
        """The pair's pointmaps; ``seed`` (4x4, pose of camera j in camera i from the dataset's odometry, metres)
        is given only to backends with ``uses_seed`` when the run uses odometry priors."""
        raise NotImplementedError


class ViewCache:
    """What a backend computes once per view and reuses across that view's pairs (features, depth clouds), keyed
    by the view's name (stable while a mission's pair graph grows and its indices shift); past ``size`` entries
    the least recently used is dropped, so memory stays bounded on a long mission (its pairs, taken in flight
    order, touch few views at a time). Safe to share between threads (Prefect's task runner)."""

    def __init__(self, size: int = 96) -> None:
        self.size = size
        self._d: OrderedDict = OrderedDict()
        self._lock = threading.Lock()

    def get(self, key: object, make: Callable[[], object]) -> object:
        """The entry for ``key``, made by ``make()`` when missing."""
        with self._lock:
            if key in self._d:
                self._d.move_to_end(key)
                return self._d[key]
        value = make()
        with self._lock:
            self._d[key] = value
            while len(self._d) > self.size:
                self._d.popitem(last=False)
        return value

    def __len__(self) -> int:
        return len(self._d)


def _depth_conf(v, t_ij: np.ndarray | None, stride: int) -> np.ndarray:  # noqa: ANN001 - View
    d = v.depth[::stride, ::stride]
    return (d > 0).astype(np.float32) if t_ij is not None else np.zeros(d.shape, np.float32)


def depth_pair_maps(vi, vj, t_ij: np.ndarray | None, stride: int = 1) -> tuple[np.ndarray, ...]:  # noqa: ANN001
    """A depth pair's maps ``pts_i, pts_j, conf_i, conf_j`` (float32) at every ``stride``-th pixel: both views'
    depth back-projected, view ``j``'s moved into view ``i``'s frame by ``t_ij``; confidence 1 where a view has
    depth, else 0 and a zero point; all zero where ``t_ij`` is None (the pair failed). A stride gives the same
    values as the full maps strided."""
    ci, cj = _depth_conf(vi, t_ij, stride), _depth_conf(vj, t_ij, stride)
    if t_ij is None:
        return np.zeros((*ci.shape, 3), np.float32), np.zeros((*cj.shape, 3), np.float32), ci, cj
    t = np.asarray(t_ij, np.float32)
    pi = vi.camera.backproject(vi.depth, stride).astype(np.float32)
    pj = vj.camera.backproject(vj.depth, stride).astype(np.float32) @ t[:3, :3].T + t[:3, 3]
    pi[ci == 0] = 0.0
    pj[cj == 0] = 0.0
    return pi, pj, ci, cj


def check_pair_views(vi, vj) -> None:  # noqa: ANN001
    """Both views of a pair must have images of the same size (every backend here assumes it)."""
    if vi.image.shape != vj.image.shape:
        raise InputError(f"views {vi.name!r} and {vj.name!r} have images of different sizes "
                         f"({vi.image.shape[1]}x{vi.image.shape[0]} vs {vj.image.shape[1]}x{vj.image.shape[0]})")


def get_backend_class(spec: str) -> type[PointmapBackend]:
    """The class of backend ``spec`` (``"stereo"`` | ``"depth"`` | ``"onnx:MODEL.onnx"``)."""
    if spec == "stereo":
        from server.pointmaps.stereo import StereoBackend

        return StereoBackend
    if spec == "depth":
        from server.pointmaps.depth import DepthBackend

        return DepthBackend
    if spec.startswith("onnx:"):
        from server.pointmaps.onnx import OnnxBackend

        return OnnxBackend
    raise InputError(f"unknown pointmap backend {spec!r} (stereo, depth, onnx:MODEL.onnx)")


def backend_settings(spec: str) -> dict[str, object]:
    """The settings backend ``spec`` runs with when built as the pipeline builds it (``get_backend(spec)``, no
    overrides): its constructor's defaults, e.g. the depth backend's ``icp`` variant, for the run's records."""
    import inspect

    params = list(inspect.signature(get_backend_class(spec).__init__).parameters.values())[1:]
    return {p.name: p.default for p in params if p.default is not inspect.Parameter.empty
            and isinstance(p.default, (bool, int, float, str, type(None)))}


def get_backend(spec: str, **kwargs) -> PointmapBackend:
    """``"stereo"`` | ``"depth"`` | ``"onnx:MODEL.onnx"`` to a backend instance."""
    cls = get_backend_class(spec)
    return cls(spec[5:], **kwargs) if spec.startswith("onnx:") else cls(**kwargs)
