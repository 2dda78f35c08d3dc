"""``exploregs router`` (the ground station's Zenoh router) and ``exploregs server`` (the streaming server)."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    from flows.config import CLI_EXCLUDE, StationConfig
    from server.config import add_mission_run_args
    from shared.config import add_dataclass_args
    from shared.transport import add_arguments

    r = sub.add_parser("router", help="the ground station's Zenoh router (a Python session in router mode)")
    add_arguments(r, connect=False, listen=True)
    r.set_defaults(func=_router)

    s = sub.add_parser("server", help="store every drone's mission as it streams in, reconstruct, send results back",
                       description="The streaming server. Its settings are flows.config.StationConfig, and every "
                                   "mission's reconstruction takes the settings of `exploregs run` (one flag per "
                                   "field); STORE/config.json records them.")
    add_arguments(s, connect=True)
    add_dataclass_args(s, StationConfig, exclude=CLI_EXCLUDE)
    add_mission_run_args(s, "every mission's reconstruction (as `exploregs run`)")
    s.set_defaults(func=_server)

    d = sub.add_parser("deploy", help="register the mission flow on a Prefect work pool, triggered by missions' end")
    d.add_argument("--pool", required=True, help="work pool (created as --type process when missing)")
    d.add_argument("--name", default="missions", help="deployment name (default missions)")
    d.set_defaults(func=_deploy)


def _router(args: argparse.Namespace) -> int:
    from flows.router import run_router
    from shared.transport import tls_from_args

    return run_router(args.listen, args.zenoh_config, tls_from_args(args))


def _server(args: argparse.Namespace) -> int:
    import os
    from dataclasses import replace

    from flows.config import CLI_EXCLUDE, StationConfig
    from flows.station import configure_logging, run_station
    from server.config import mission_run_config
    from shared.config import from_args
    from shared.errors import InputError
    from shared.transport import tls_from_args

    if not args.connect and not args.zenoh_config:
        raise InputError("server: give --connect tcp/HOST:7447 (the router) or --config FILE.json5")
    cfg = replace(from_args(StationConfig, args, exclude=CLI_EXCLUDE), connect=args.connect or [],
                  zenoh_config=args.zenoh_config, tls=tls_from_args(args), run=mission_run_config(args))
    if cfg.deployment and not os.environ.get("PREFECT_API_URL"):
        raise InputError("server --deployment needs a Prefect server: set PREFECT_API_URL")
    configure_logging(cfg.log)
    return run_station(cfg)


def _deploy(args: argparse.Namespace) -> int:
    import os

    from shared.errors import InputError

    if not os.environ.get("PREFECT_API_URL"):
        raise InputError("deploy needs a Prefect server: set PREFECT_API_URL (e.g. http://127.0.0.1:4200/api)")
    from flows.fleet import deploy

    name = deploy(args.pool, args.name)
    print(f"deployment {name} on pool {args.pool}: start workers with `prefect worker start --pool {args.pool}`; "
          f"run `exploregs server --deployment {name} ...` with the same PREFECT_API_URL")
    return 0
