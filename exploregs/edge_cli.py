"""``exploregs edge``: the drone's process. With ``--connect`` it streams the mission to the ground station
(:mod:`edge.agent`, which never loads torch or the server); with ``--local`` it is the onboard fallback: the same
flight, then the server's processing in this process (``exploregs run`` on the recorded mission)."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    from shared import transport

    p = sub.add_parser("edge", help="fly (or replay) a mission and stream it to the ground station, or --local",
                       description=__doc__.splitlines()[0])
    transport.add_arguments(p, connect=True)
    p.add_argument("--fleet", default="fleet", help="fleet name (a key chunk)")
    p.add_argument("--drone", default="drone1", help="drone name (a key chunk)")
    p.add_argument("--mission", default=None, help="mission name (default: UTC start time + 4 hex digits)")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--world", default=None, help="fly the simulator: 'warehouse' or PATH.world")
    src.add_argument("--replay", type=Path, default=None, metavar="MISSION_DIR",
                     help="replay a recorded mission (transforms.json + images) at its recorded frame rate")
    src.add_argument("--drain", action="store_true",
                     help="no flight: publish what the spool holds from earlier missions until it is acknowledged")
    p.add_argument("--speed", type=float, default=1.0, help="replay at X times the recorded rate (0: as fast as "
                                                            "possible)")
    p.add_argument("--mavlink", default=None, metavar="URL",
                   help="a real autopilot (e.g. udpin:0.0.0.0:14540) instead of the simulated vehicle")
    p.add_argument("--max-time", type=float, default=600.0, help="longest simulated flight, seconds")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, required=True, help="output folder (results, edge.log, spool, mission)")
    p.add_argument("--spool", type=Path, default=None, help="spool folder (default OUT/spool)")
    p.add_argument("--spool-max-mb", type=float, default=2048.0,
                   help="spool size cap; when full the oldest telemetry, then frames, then pairs and features "
                        "are dropped, keyframes last (2048)")
    p.add_argument("--no-wait", action="store_true",
                   help="leave once every message is acknowledged (exit 3 if not within --timeout), not waiting "
                        "for the results")
    p.add_argument("--timeout", type=float, default=1800.0,
                   help="seconds after landing to wait for the summary (exit 3 when it does not come)")
    p.add_argument("--no-depth", action="store_true", help="do not send depth with the frames")
    p.add_argument("--quiet", action="store_true", help="no flight progress bar")
    p.add_argument("--local", action="store_true",
                   help="no link: fly, then reconstruct here (the outputs of `exploregs run`)")
    from server.config import ONBOARD_RUN_DEFAULTS, add_mission_run_args

    add_mission_run_args(p, "--local", ONBOARD_RUN_DEFAULTS,
                         "the reconstruction run onboard: every setting of `exploregs run` (only with --local)")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from shared.errors import InputError

    if args.local and args.drain:
        raise InputError("--drain publishes the spool over a link; it cannot be --local")
    if not args.local:
        from server.config import given_mission_run_flags

        if given := given_mission_run_flags(args):
            raise InputError(f"{', '.join(given)}: settings of the onboard reconstruction, only with --local (the "
                             "ground station's `exploregs server` takes them for streamed missions)")
    if args.local:
        from exploregs.edge_local import run_local_edge

        return run_local_edge(args)
    from edge.agent import AgentConfig, run_agent
    from shared.transport import tls_from_args

    cfg = AgentConfig(args.fleet, args.drone, args.out, connect=args.connect or [], mission=args.mission,
                      world=args.world, replay=args.replay, mavlink=args.mavlink, speed=args.speed,
                      max_time=args.max_time, seed=args.seed, spool=args.spool,
                      spool_max_bytes=int(args.spool_max_mb * (1 << 20)), wait=not args.no_wait, timeout=args.timeout,
                      send_depth=not args.no_depth, zenoh_config=args.zenoh_config, tls=tls_from_args(args),
                      progress=not args.quiet, drain=args.drain)
    return run_agent(cfg)
