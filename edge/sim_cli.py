"""``exploregs simulate``: fly the simulated drone through a Gazebo world and write a mission dataset.

Its settings are :class:`edge.sim.config.MissionConfig` (one flag per field, :mod:`shared.config`); the output
folder records them in ``config.json`` (``--config OUT/config.json`` flies the same mission again)."""

from __future__ import annotations

import argparse
import json
import sys


def register(sub: argparse._SubParsersAction) -> None:
    from edge.sim.config import MissionConfig
    from shared.config import add_config_args

    p = sub.add_parser("simulate", help="explore a simulated world over MAVLink and write a mission dataset",
                       description="Autonomous exploration of a Gazebo SDF world (ray-cast RGB-D camera, MAVLink "
                                   "vehicle on loopback UDP, frontier planner, online Match Selector). Writes "
                                   "transforms.json (the vehicle's estimated odometry), ground_truth.json (the true "
                                   "poses, for evaluation), images/, depth/, pairs.json, mission.json (the flight's "
                                   "record), config.json (its settings) and map.png.")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--mavlink", default=None, metavar="URL",
                   help="fly a real autopilot (e.g. udpin:0.0.0.0:14540) on the wall clock instead of the simulated "
                        "vehicle; the simulated camera renders at its reported pose (no ground truth)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--noise", dest="camera.noise", action="store_const", const=True, default=argparse.SUPPRESS,
                   help="RealSense-D455-like depth noise: the older name of the camera.noise setting")
    add_config_args(p, MissionConfig)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from edge.sim.config import MissionConfig
    from edge.sim.flight import run_mission
    from shared.config import from_args

    cfg = from_args(MissionConfig, args)
    vehicle = None
    if args.mavlink:
        from edge.autopilot import RealtimeVehicle

        vehicle = RealtimeVehicle(args.mavlink)
    res = run_mission(cfg, args.out, progress=not args.quiet, vehicle=vehicle)
    keys = ("coverage", "path_length_m", "flight_time_s", "n_frames", "n_keyframes", "collisions", "replan_ms_p95",
            "ended", "wall_s")
    print(json.dumps({k: res.summary[k] for k in keys}), file=sys.stdout)
    return 0
