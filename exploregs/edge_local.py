"""``exploregs edge --local``: the onboard fallback (a drone with no link). The same flight as the networked
agent (the simulator writes its record into ``OUT/mission``; a replay reads the recorded mission), then the
server's processing in this process through the CLI layer: ``exploregs run MISSION --out OUT --align.poses prior``
(the drone's odometry as weighted priors), so the outputs are those of ``exploregs run``."""

from __future__ import annotations

import argparse
import json
import sys

from shared.config import flag


def run_argv(args: argparse.Namespace, mission) -> list[str]:  # noqa: ANN001 - a Path
    """The ``exploregs run`` command line of ``edge --local``."""
    argv = ["run", str(mission), "--out", str(args.out), "--align.poses", "prior", "--engine", args.engine]
    paths = {"strategy": ("select.strategy",), "backend": ("align.backend",),
             "max_size": ("align.max_size", "train.max_size"), "iterations": ("train.iterations",),
             "test_every": ("train.test_every",)}  # edge's option -> the RunConfig settings it sets
    for opt, targets in paths.items():
        v = getattr(args, opt)
        if v is not None:
            argv += [x for t in targets for x in (flag(t), str(v))]
    return argv


def run_local_edge(args: argparse.Namespace) -> int:
    from edge.agent import AgentConfig, fly, setup_logging

    cfg = AgentConfig(args.fleet, args.drone, args.out, mission=args.mission, world=args.world, replay=args.replay,
                      mavlink=args.mavlink, speed=args.speed, max_time=args.max_time, seed=args.seed,
                      progress=not args.quiet)
    setup_logging(cfg.out)
    from edge.agent import LOG

    LOG.info("--local: flying %s, then reconstructing in this process (no router, no server)",
             f"a replay of {cfg.replay}" if cfg.replay else f"the simulator in {cfg.world}")
    summary = fly(cfg, lambda rf: None)
    mission = cfg.replay if cfg.replay is not None else cfg.out / "mission"
    LOG.info("landed: %s frames; exploregs run %s --out %s --align.poses prior", summary.get("n_frames"), mission,
             cfg.out)
    from exploregs.cli import main

    argv = run_argv(args, mission)
    rc = main(argv)
    if rc == 0 and (cfg.out / "summary.json").is_file():
        s = json.loads((cfg.out / "summary.json").read_text())
        LOG.info("--local done: PSNR %s, ATE %s -> %s", s.get("psnr"), s.get("ate"), cfg.out)
    else:
        print(f"exploregs edge --local: the reconstruction failed (exit {rc})", file=sys.stderr)
    return rc
