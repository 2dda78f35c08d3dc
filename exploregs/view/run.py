"""What the viewer shows of a run folder, read from the run's own files.

A run folder (``exploregs run``/``demo``) holds ``splat.splat`` and/or ``splat.ply``, ``transforms.json`` (the
estimated cameras), ``pairs.json`` (the pair graph, with the selector's record of which views are keyframes),
``summary.json`` and ``train.json``; the mission's ``map.png`` and ``mission.json`` stay in the dataset folder
that ``summary.json`` names. Only numpy-level readers from ``shared`` are used (no torch).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from shared.datasets import read_transforms
from shared.errors import InputError
from shared.splatfile import decode_splat, ply_to_splat

RUN_FILES = ("summary.json", "transforms.json", "pairs.json", "splat.splat", "splat.ply")


def _json(path: Path) -> dict | None:
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text())
    except ValueError as e:
        raise InputError(f"{path}: not valid JSON ({e})") from e
    return data if isinstance(data, dict) else None


def frame_up(c2ws: list[np.ndarray]) -> np.ndarray:
    """The world's up direction as the cameras see it. Cameras without roll have horizontal x axes, so up is the
    normal of the plane those axes span (whatever the pitch), signed like the cameras' -y (OpenCV: y points
    down); when the x axes span no plane (one camera, or all facing one way), the mean -y axis."""
    if not c2ws:
        return np.array([0.0, 0.0, 1.0])
    minus_y = -np.mean([m[:3, 1] for m in c2ws], 0)
    xs = np.array([m[:3, 0] for m in c2ws])
    w, v = np.linalg.eigh(xs.T @ xs)
    up = v[:, 0] if w[1] > 0.05 * w[2] else minus_y
    up = up if float(up @ minus_y) >= 0 else -up
    n = float(np.linalg.norm(up))
    return up / n if n > 1e-9 else np.array([0.0, 0.0, 1.0])


@dataclass
class RunView:
    """A run folder, checked and loaded for the viewer: ``describe()`` is what the page gets as JSON."""

    root: Path
    splat: bytes
    splat_source: str
    cameras: list[dict] = field(default_factory=list)
    pairs: list[list[int]] = field(default_factory=list)
    summary: dict = field(default_factory=dict)
    history: dict = field(default_factory=dict)
    mission: dict = field(default_factory=dict)
    map_png: Path | None = None
    frame: dict = field(default_factory=dict)

    @property
    def n_gaussians(self) -> int:
        return len(self.splat) // 32

    def describe(self) -> dict:
        return {"name": self.root.name, "root": str(self.root), "cameras": self.cameras, "pairs": self.pairs,
                "summary": self.summary, "history": self.history,
                "mission": {k: self.mission[k] for k in ("coverage", "coverage_curve", "flight_time_s",
                                                         "path_length_m", "n_frames", "ended") if k in self.mission},
                "map": self.map_png is not None, "frame": self.frame,
                "splat": {"url": "api/splat.splat", "n_gaussians": self.n_gaussians, "source": self.splat_source}}


def load_splat_bytes(root: Path) -> tuple[bytes, str]:
    """``splat.splat`` as it is, else ``splat.ply`` converted; InputError when neither is usable."""
    sp, ply = root / "splat.splat", root / "splat.ply"
    if sp.is_file():
        data = sp.read_bytes()
        decode_splat(data, str(sp))
        return data, "splat.splat"
    if ply.is_file():
        return ply_to_splat(ply), "splat.ply (converted to .splat records by the viewer)"
    raise InputError(f"{root}: no splat.splat or splat.ply (the run has not trained a splat yet?)")


def open_run(path: str | Path) -> RunView:
    """Check and read a run folder; a folder that is not a run, a missing or corrupt splat raise InputError."""
    root = Path(path)
    if not root.is_dir():
        raise InputError(f"run folder not found: {root}")
    if not any((root / n).is_file() for n in RUN_FILES):
        raise InputError(f"{root} is not a run folder (none of {', '.join(RUN_FILES)}); "
                         "make one with `exploregs run DATASET --out DIR`")
    splat, source = load_splat_bytes(root)
    view = RunView(root=root.resolve(), splat=splat, splat_source=source)
    view.summary = _json(root / "summary.json") or {}
    train = _json(root / "train.json") or {}
    view.history = {k: v for k, v in (train.get("history") or {}).items() if isinstance(v, list)}
    if view.history and isinstance(train.get("iterations"), int):
        view.history["iterations"] = train["iterations"]  # the curves are averaged down to <= 100 points
    pairs = _json(root / "pairs.json") or {}
    names = [str(n) for n in pairs.get("keyframes", [])]
    selector = (pairs.get("selector") or {}).get("keyframes")
    selected = set(selector) if isinstance(selector, list) else set(names)
    tests = set(pairs.get("test_views") or [])
    c2ws: list[np.ndarray] = []
    if (root / "transforms.json").is_file():
        for f in read_transforms(root / "transforms.json").frames:
            if f.c2w is None:
                continue
            kind = "keyframe" if f.name in selected else "attached" if f.name in names else "other"
            cam = f.camera
            view.cameras.append({"name": f.name, "kind": kind, "test": f.name in tests,
                                 "c2w": np.asarray(f.c2w, float).round(6).tolist(), "fx": cam.fx, "fy": cam.fy,
                                 "cx": cam.cx, "cy": cam.cy, "w": cam.width, "h": cam.height})
            c2ws.append(np.asarray(f.c2w, float))
    index = {c["name"]: k for k, c in enumerate(view.cameras)}
    for pair in pairs.get("pairs", []):
        i, j = int(pair[0]), int(pair[1])
        if 0 <= i < len(names) and 0 <= j < len(names) and names[i] in index and names[j] in index:
            view.pairs.append([index[names[i]], index[names[j]]])
    dataset = view.summary.get("dataset")
    if dataset:
        ds_root = Path(dataset)
        ds_root = ds_root.parent if ds_root.suffix == ".json" else ds_root
        if (ds_root / "map.png").is_file():
            view.map_png = ds_root / "map.png"
        view.mission = _json(ds_root / "mission.json") or {}
    view.frame = framing(c2ws, decode_splat(splat)["pos"])
    return view


def focus_point(c2ws: list[np.ndarray]) -> np.ndarray | None:
    """The point nearest to every camera's optical axis (least squares), when it lies in front of most of them
    (cameras looking at an object); None otherwise (cameras looking out, along a path)."""
    if len(c2ws) < 2:
        return None
    o = np.array([m[:3, 3] for m in c2ws])
    d = np.array([m[:3, 2] for m in c2ws])
    proj = np.eye(3)[None] - d[:, :, None] * d[:, None, :]
    a, b = proj.sum(0), np.einsum("nij,nj->i", proj, o)
    if np.linalg.cond(a) > 1e4:
        return None
    p = np.linalg.solve(a, b)
    depth = np.einsum("ni,ni->n", p - o, d)
    return p if float((depth > 0).mean()) >= 0.8 else None


def framing(c2ws: list[np.ndarray], positions: np.ndarray) -> dict:
    """Where the viewer's camera starts: looking at what the cameras look at (their focus point, else their
    centre) from up and behind (without cameras: at the splat's median); ``up`` is the
    cameras' up."""
    up = frame_up(c2ws)
    if c2ws:
        centres = np.array([m[:3, 3] for m in c2ws])
        focus = focus_point(c2ws)
        target = centres.mean(0) if focus is None else focus
        spread = float(np.linalg.norm(centres - centres.mean(0), axis=1).max())
        # looking at an object: from as far as the cameras were; along a path: twice the path's spread
        radius = 2.0 * spread if focus is None else float(np.linalg.norm(centres - focus, axis=1).mean())
        fwd = np.mean([m[:3, 2] for m in c2ws], 0)
    else:
        target = np.median(positions, 0)
        spread = float(np.percentile(np.linalg.norm(positions - target, axis=1), 50))
        fwd = np.zeros(3)
        radius = 2.0 * spread
    fwd = fwd - up * float(fwd @ up)
    if np.linalg.norm(fwd) < 0.1:  # cameras all round (or none): any horizontal direction
        fwd = np.cross(up, [1.0, 0, 0] if abs(up[0]) < 0.9 else [0, 1.0, 0])
    fwd = fwd / float(np.linalg.norm(fwd))
    radius = max(radius, 1e-3)
    eye = target + (-fwd + up * 0.6) * radius / np.sqrt(1.36)
    return {"target": target.tolist(), "eye": eye.tolist(), "up": up.tolist(), "scale": max(spread, 1e-3)}
