"""The mission record a flight leaves on disk: a dataset every command reads.

``DIR/images/NNNNNN.png`` and ``depth/NNNNNN.png`` (16-bit mm) as frames arrive; at the end ``transforms.json``
(nerfstudio, with depth, poses = the vehicle's *estimated* odometry), ``ground_truth.json`` (the true poses,
when the frame source knows them: the simulator; evaluation only), ``pairs.json`` (the onboard selector's
keyframes and pairs, components bridged along the flight; ``swin-2`` without the selector),
``mission.json`` ``{coverage, path_length_m, flight_time_s, n_frames, n_keyframes, collisions, replan_ms_p95,
...}`` (what the flight did), ``config.json`` (its :class:`edge.sim.config.MissionConfig` settings, the one record
of them: ``exploregs simulate --config`` flies the mission again) and ``map.png`` (the onboard map, the track and
the viewpoints).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from edge.mission import Capture, Flight
from shared.pairs import bridge_components, strategy_pairs


class MissionWriter:
    """Writes one flight's record into ``out`` (see the module docstring)."""

    def __init__(self, out: str | Path, write_images: bool = True):
        self.out = Path(out)
        self.write_images = write_images

    def frame(self, name: str, depth_name: str, cap: Capture) -> None:
        if not self.write_images:
            return
        from shared.images import save_depth, save_image

        save_image(self.out / name, cap.rgb)
        save_depth(self.out / depth_name, cap.depth, 1000.0)

    def finish(self, flight: Flight, summary: dict, track: np.ndarray, extra: dict | None = None) -> None:
        from shared.config import write_config
        from shared.datasets import GROUND_TRUTH, write_ground_truth, write_transforms

        out = self.out
        out.mkdir(parents=True, exist_ok=True)
        names = flight.names
        cams = [flight.camera] * len(names)
        write_transforms(out / "transforms.json", names, np.array(flight.poses).reshape(-1, 4, 4), cams,
                         extra={"depth_unit_scale_factor": 0.001, "poses": "vehicle odometry (estimated)",
                                **(extra or {})},
                         depth_names=flight.depth_names)
        if names and all(m is not None for m in flight.poses_true):
            write_ground_truth(out / GROUND_TRUTH, names, np.array(flight.poses_true), {"source": "simulator"})
        if flight.selector is not None:
            ps = bridge_components(flight.selector.pair_set())
        else:
            ps = strategy_pairs(list(names), "swin-2")
        summary["n_pairs"] = len(ps.pairs)
        summary["pairs_per_keyframe"] = round(len(ps.pairs) / max(len(ps.keyframes), 1), 3)
        summary["bridged_pairs"] = len(ps.extra.get("bridged_pairs", []))
        ps.save(out / "pairs.json")
        (out / "mission.json").write_text(json.dumps(summary, indent=2))
        write_config(flight.config, out)
        write_map(out / "map.png", flight, track)


def write_map(path: Path, flight: Flight, track: np.ndarray) -> None:
    """The onboard map's flight band from above (free white, occupied dark), track, viewpoints and start."""
    import cv2

    from edge.explore.occupancy import FREE, OCCUPIED
    from edge.explore.paths import band_slice

    omap = flight.planner.map
    state = omap.state()
    col = state[:, :, band_slice(omap, flight.band)]
    occ = (col == OCCUPIED).any(axis=2)
    free = (col == FREE).any(axis=2) & ~occ
    img = np.full(occ.shape + (3,), 160, np.uint8)
    img[free] = 255
    img[occ] = 40
    # rows = -y (north up), cols = x
    img = np.transpose(img, (1, 0, 2))[::-1].copy()
    s = 4
    img = cv2.resize(img, (img.shape[1] * s, img.shape[0] * s), interpolation=cv2.INTER_NEAREST)

    def px(p: np.ndarray) -> tuple[int, int]:
        x = (p[0] - omap.lo[0]) / omap.voxel * s
        y = (omap.shape[1] - (p[1] - omap.lo[1]) / omap.voxel) * s
        return int(round(x)), int(round(y))

    if len(track) > 1:
        pts = np.array([px(p) for p in track[::2]], np.int32)
        cv2.polylines(img, [pts], False, (200, 80, 0), 1, cv2.LINE_AA)
    for v in flight.viewpoints:
        cv2.circle(img, px(v), 3, (0, 0, 220), -1)
    cv2.circle(img, px(flight.start), 5, (0, 160, 0), 2)
    if np.isfinite(flight.coverage):
        cv2.putText(img, f"coverage {flight.coverage:.2f}", (5, 15), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1)
    cv2.imwrite(str(path), img)
