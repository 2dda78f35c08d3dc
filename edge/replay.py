"""Replay a recorded mission as if it were flying: its frames at their recorded times (or ``speed`` times
faster; 0: as fast as they can be read), each through a fresh online Match Selector, handed to ``on_frame`` as a
:class:`edge.mission.RecordedFrame` with the recorded (odometry) pose.

Frame times come from ``mission.json``'s ``frame_stamps`` (what :mod:`edge.record` writes), else its
``frame_period``, else 0.25 s apart (and the log says so).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from edge.autopilot import VehicleState
from edge.mission import Capture, RecordedFrame, selector_step
from shared.errors import InputError


def mission_stamps(folder: Path, n: int) -> tuple[list[float], str]:
    """Recorded frame times of the mission in ``folder`` and where they came from."""
    path = folder / "mission.json"
    meta: dict = {}
    if path.is_file():
        try:
            meta = json.loads(path.read_text())
        except ValueError as e:
            raise InputError(f"{path}: not valid JSON ({e})") from e
    stamps = meta.get("frame_stamps")
    if isinstance(stamps, list) and len(stamps) == n:
        return [float(s) for s in stamps], "mission.json frame_stamps"
    period = float(meta.get("frame_period", 0.25) or 0.25)
    src = "mission.json frame_period" if "frame_period" in meta else "0.25 s apart (no frame times recorded)"
    return [k * period for k in range(n)], src


def _recorded_bytes(frame) -> tuple[tuple[str, bytes] | None, bytes | None]:  # noqa: ANN001 - datasets.Frame
    """The frame's image file bytes when it is a JPEG or PNG (sent as recorded, not encoded again), and its depth
    PNG when it is in millimetres."""
    suffix = frame.path.suffix.lower()
    enc = {".jpg": "jpeg", ".jpeg": "jpeg", ".png": "png"}.get(suffix)
    image = (enc, frame.path.read_bytes()) if enc and not frame.camera.has_distortion else None
    depth = None
    if frame.depth_path is not None and frame.depth_path.suffix.lower() == ".png" and frame.depth_scale == 1000.0:
        depth = frame.depth_path.read_bytes()
    return image, depth


def replay_mission(folder: str | Path, on_frame: Callable[[RecordedFrame], None], speed: float = 1.0,
                   selector: bool = True, stop: Callable[[], bool] | None = None,
                   log: Callable[[str], None] | None = None) -> dict:
    """Replay ``folder`` (a mission dataset with poses); returns ``{n_frames, n_keyframes, n_pairs, ...}``."""
    from shared.datasets import open_dataset

    if speed < 0 or not math.isfinite(speed):
        raise InputError(f"--speed must be >= 0 (0: as fast as possible), got {speed}")
    root = Path(folder)
    ds = open_dataset(root)
    if not ds.has_poses:
        raise InputError(f"--replay {root}: the mission has no poses (transforms.json with transform_matrix)")
    stamps, source = mission_stamps(root if root.is_dir() else root.parent, len(ds))
    if log:
        log(f"replay {ds.root}: {len(ds)} frames, times from {source}, speed {speed:g}"
            + (" (as fast as possible)" if speed == 0 else ""))
    sel = None
    if selector:
        from edge.selector import FrameGeometry, MatchSelector

        sel = MatchSelector()
    t0 = time.monotonic()
    n_pairs = 0
    prev_pos = None
    for k in range(len(ds)):
        if stop is not None and stop():
            break
        if speed > 0:
            wait = t0 + (stamps[k] - stamps[0]) / speed - time.monotonic()
            if wait > 0:
                time.sleep(wait)
        rgb = ds.image(k)
        depth = ds.depth(k) if ds.frames[k].depth_path is not None else None
        c2w = np.asarray(ds.frames[k].c2w, float)
        new_kf, new_pairs, feats = [], [], []
        if sel is not None:
            geo = FrameGeometry(ds.camera(k), c2w, depth) if depth is not None else None
            new_kf, new_pairs, feats = selector_step(sel, rgb, ds.frames[k].name, geo)
            n_pairs += len(new_pairs)
        pos = c2w[:3, 3].copy()
        fwd = c2w[:3, 2]
        dt = stamps[k] - stamps[k - 1] if k else 0.0
        vel = (pos - prev_pos) / dt if prev_pos is not None and dt > 0 else np.zeros(3)
        prev_pos = pos
        state = VehicleState(int(round(stamps[k] * 1000)), pos, vel, float(np.arctan2(fwd[1], fwd[0])), True)
        cap = Capture(rgb, depth if depth is not None else np.zeros(rgb.shape[:2], np.float32), c2w,
                      ds.frames[k].c2w_true, *_recorded_bytes(ds.frames[k]))
        on_frame(RecordedFrame(k, ds.frames[k].name, stamps[k], cap, ds.camera(k), new_kf, new_pairs, state, feats,
                               depth is not None))
    return {"n_frames": len(ds), "n_keyframes": len(sel.keyframes) if sel else 0, "n_pairs": n_pairs,
            "stamps_from": source, "wall_s": round(time.monotonic() - t0, 3)}

