"""``exploregs simulate``: fly the simulated drone through a Gazebo world and write a mission dataset."""

from __future__ import annotations

import argparse
import json
import sys


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("simulate", help="explore a simulated world over MAVLink and write a mission dataset",
                       description="Autonomous exploration of a Gazebo SDF world (ray-cast RGB-D camera, MAVLink "
                                   "vehicle on loopback UDP, frontier planner, online Match Selector). Writes "
                                   "transforms.json (the vehicle's estimated odometry), ground_truth.json (the true "
                                   "poses, for evaluation), images/, depth/, pairs.json, mission.json and map.png.")
    p.add_argument("--world", default="warehouse",
                   help="'warehouse' (the vendored AWS small warehouse) or a PATH.world; model:// URIs resolve from "
                        "models/ beside worlds/ or GAZEBO_MODEL_PATH")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--max-time", type=float, default=600.0, help="longest flight in simulated seconds (600)")
    p.add_argument("--seed", type=int, default=0, help="random seed (start yaw, sampling)")
    p.add_argument("--mode", choices=("explore", "sweep"), default="explore",
                   help="frontier exploration (default) or the lawn-mower baseline")
    p.add_argument("--frame-period", type=float, default=0.25,
                   help="simulated seconds between recorded frames (0.25; 0.5 gives fewer, less overlapping keyframes)")
    p.add_argument("--noise", action="store_true", help="add RealSense-D455-like depth noise")
    p.add_argument("--no-selector", action="store_true", help="skip the Match Selector (pairs.json = sequence)")
    p.add_argument("--mavlink", default=None, metavar="URL",
                   help="fly a real autopilot (e.g. udpin:0.0.0.0:14540) on the wall clock instead of the simulated "
                        "vehicle; the simulated camera renders at its reported pose (no ground truth)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from edge.mission import MissionConfig
    from edge.sim.camera import CameraConfig
    from edge.sim.flight import run_mission
    from shared.errors import InputError

    if args.frame_period <= 0:
        raise InputError(f"--frame-period must be positive, got {args.frame_period}")
    cfg = MissionConfig(world=args.world, max_time=args.max_time, seed=args.seed, mode=args.mode,
                        frame_period=args.frame_period, selector=not args.no_selector,
                        camera=CameraConfig(noise=args.noise))
    vehicle = None
    if args.mavlink:
        from edge.autopilot import RealtimeVehicle

        vehicle = RealtimeVehicle(args.mavlink)
    res = run_mission(cfg, args.out, progress=not args.quiet, vehicle=vehicle)
    keys = ("coverage", "path_length_m", "flight_time_s", "n_frames", "n_keyframes", "collisions", "replan_ms_p95",
            "ended", "wall_s")
    print(json.dumps({k: res.summary[k] for k in keys}), file=sys.stdout)
    return 0
