"""``exploregs edge --local``: the onboard fallback (a drone with no link). The same flight as the networked
agent (the simulator writes its record into ``OUT/mission``; a replay reads the recorded mission), then the
server's processing in this process: ``exploregs run MISSION --out OUT`` with the run settings given to ``edge``
(the same generated flags; defaults :data:`server.config.ONBOARD_RUN_DEFAULTS`: the drone's odometry as weighted
priors, the local engine), so the outputs are those of ``exploregs run``."""

from __future__ import annotations

import argparse
from dataclasses import replace
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from edge.config import AgentConfig


def run_local_edge(cfg: AgentConfig, args: argparse.Namespace) -> int:
    """Fly (or replay) the mission of ``cfg``, then reconstruct it into ``cfg.out`` as ``exploregs run`` does with the
    run settings of ``args``. ``OUT/config.json`` is the run's (as ``exploregs run`` writes it); a simulated flight's
    settings are in ``OUT/mission/config.json``."""
    from edge.agent import LOG, fly, setup_logging
    from flows.cli import report, run
    from server.config import ONBOARD_RUN_DEFAULTS, mission_run_config
    from shared.errors import InputError

    run_cfg = mission_run_config(args, ONBOARD_RUN_DEFAULTS)  # bad settings fail before the flight
    setup_logging(cfg.out)
    LOG.info("--local: flying %s, then reconstructing in this process (no router, no server)", cfg.flight)
    summary = fly(cfg, lambda rf: None)
    mission = cfg.replay if cfg.replay is not None else cfg.out / "mission"
    run_cfg = replace(run_cfg, dataset=str(mission))
    LOG.info("landed: %s frames; exploregs run %s --out %s (settings in %s)", summary.get("n_frames"), mission,
             cfg.out, cfg.out / "config.json")
    try:
        s = run(run_cfg, cfg.out)
    except InputError as e:
        LOG.error("--local: the reconstruction failed: %s", e)
        raise
    report(s, cfg.out)
    LOG.info("--local done: PSNR %s, ATE %s -> %s", s.get("psnr"), s.get("ate"), cfg.out)
    return 0
