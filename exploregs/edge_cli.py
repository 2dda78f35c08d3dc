"""``exploregs edge``: the drone's process. With ``--connect`` it streams the mission to the ground station
(:mod:`edge.agent`, which never loads torch or the server); with ``--local`` it is the onboard fallback: the same
flight, then the server's processing in this process (``exploregs run`` on the recorded mission).

Its settings are :class:`edge.config.AgentConfig` and, for a simulated flight, :class:`edge.sim.config.
MissionConfig` under the names ``exploregs simulate`` gives them (one flag per field, :mod:`shared.config`)."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from edge.config import AgentConfig


def register(sub: argparse._SubParsersAction) -> None:
    from edge.config import CLI_EXCLUDE, SIM_EXCLUDE, AgentConfig
    from edge.sim.config import MissionConfig
    from shared import transport
    from shared.config import add_dataclass_args

    p = sub.add_parser("edge", help="fly (or replay) a mission and stream it to the ground station, or --local",
                       description=__doc__.split("\n\n")[0])
    transport.add_arguments(p, connect=True)
    add_dataclass_args(p, AgentConfig, exclude=CLI_EXCLUDE)
    p.add_argument("--local", action="store_true",
                   help="no link: fly, then reconstruct here (the outputs of `exploregs run`)")
    add_dataclass_args(p, MissionConfig, exclude=SIM_EXCLUDE, title="simulated flight",
                       description="the simulator's settings, as `exploregs simulate` takes them (not with --replay "
                                   "or --drain); OUT/mission/config.json records them")
    from server.config import ONBOARD_RUN_DEFAULTS, add_mission_run_args

    add_mission_run_args(p, "--local", ONBOARD_RUN_DEFAULTS,
                         "the reconstruction run onboard: every setting of `exploregs run` (only with --local)")
    p.set_defaults(func=_run)


def agent_config(args: argparse.Namespace) -> AgentConfig:
    """The :class:`edge.config.AgentConfig` of the parsed flags; the simulator's settings are refused by name when
    the flight is a replay or a drain."""
    from dataclasses import replace

    from edge.config import CLI_EXCLUDE, SIM_EXCLUDE, AgentConfig
    from edge.sim.config import MissionConfig
    from shared.config import from_args, given_flags
    from shared.errors import InputError
    from shared.transport import tls_from_args

    cfg = from_args(AgentConfig, args, exclude=CLI_EXCLUDE)
    if (sim := given_flags(MissionConfig, args, exclude=SIM_EXCLUDE)) and (cfg.replay is not None or cfg.drain):
        raise InputError(f"{', '.join(sim)}: settings of the simulated flight, not with "
                         f"{'--replay' if cfg.replay is not None else '--drain'}")
    return replace(cfg, connect=args.connect or [], zenoh_config=args.zenoh_config, tls=tls_from_args(args),
                   sim=from_args(MissionConfig, args, exclude=SIM_EXCLUDE))


def _run(args: argparse.Namespace) -> int:
    from server.config import given_mission_run_flags
    from shared.errors import InputError

    if args.local and getattr(args, "drain", False):
        raise InputError("--drain publishes the spool over a link; it cannot be --local")
    if not args.local and (given := given_mission_run_flags(args)):
        raise InputError(f"{', '.join(given)}: settings of the onboard reconstruction, only with --local (the "
                         "ground station's `exploregs server` takes them for streamed missions)")
    cfg = agent_config(args)
    if args.local:
        from exploregs.edge_local import run_local_edge

        return run_local_edge(cfg, args)
    from edge.agent import run_agent

    return run_agent(cfg)
