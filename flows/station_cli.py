"""``exploregs router`` (the ground station's Zenoh router) and ``exploregs server`` (the streaming server)."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    from shared.transport import add_arguments

    r = sub.add_parser("router", help="the ground station's Zenoh router (a Python session in router mode)")
    add_arguments(r, connect=False, listen=True)
    r.set_defaults(func=_router)

    s = sub.add_parser("server", help="store every drone's mission as it streams in, reconstruct, send results back")
    add_arguments(s, connect=True)
    s.add_argument("--store", required=True, help="mission store: STORE/<fleet>/<drone>/<mission>/")
    s.add_argument("--server-id", default=None, help="name of this server's presence token (default host-pid)")
    s.add_argument("--workers", type=int, default=1, help="missions doing heavy work at once (default 1)")
    from server.config import add_mission_run_args

    add_mission_run_args(s, "every mission's reconstruction (as `exploregs run`)")
    s.add_argument("--points-every", type=int, default=8,
                   help="a provisional alignment and result/points every N keyframes in flight")
    s.add_argument("--no-in-flight", action="store_true", help="no work before the mission is finished")
    s.add_argument("--train-steps", type=int, default=25,
                   help="in flight, once the pairs so far are done: training steps per pass on the views aligned so "
                        "far, which the final training starts from (see train.warm_start); 0: no training in flight")
    s.add_argument("--store-only", action="store_true",
                   help="store and acknowledge every mission, reconstruct none (later: exploregs reprocess)")
    s.add_argument("--complete-timeout", type=float, default=120.0,
                   help="seconds after `finished` to wait for missing messages before reconstructing anyway")
    s.add_argument("--forget-after", type=float, default=30.0,
                   help="seconds a mission stays in memory once settled (no message, dataset written, results "
                        "sent); then its state is read back from the store by its next message or query (30)")
    s.add_argument("--deployment", default=None, metavar="FLOW/DEPLOYMENT",
                   help="with PREFECT_API_URL: emit a Prefect event per finished mission for this deployment's "
                        "trigger (see `exploregs deploy`) instead of running the flow here")
    s.add_argument("--result-storage", default=None, help="Prefect result storage workers share (path, fsspec URL)")
    s.add_argument("--lease-ms", type=int, default=None, help="Zenoh link lease (presence timeout), ms")
    s.add_argument("--log", default=None, help="also log to this file")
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

    from flows.station import StationConfig, configure_logging, run_station
    from server.config import mission_run_config
    from shared.errors import InputError
    from shared.transport import tls_from_args

    if not args.connect and not args.zenoh_config:
        raise InputError("server: give --connect tcp/HOST:7447 (the router) or --config FILE.json5")
    if args.deployment and not os.environ.get("PREFECT_API_URL"):
        raise InputError("server --deployment needs a Prefect server: set PREFECT_API_URL")
    if args.forget_after < 0:
        raise InputError(f"server --forget-after {args.forget_after:g}: a number of seconds, 0 or more")
    configure_logging(args.log)
    run = mission_run_config(args)
    cfg = StationConfig(store=args.store, connect=args.connect or [], zenoh_config=args.zenoh_config,
                        tls=tls_from_args(args), workers=args.workers,
                        run=run,
                        points_every=args.points_every, in_flight=not args.no_in_flight and not args.store_only,
                        reconstruct=not args.store_only, train_steps=args.train_steps,
                        complete_timeout=args.complete_timeout, forget_after=args.forget_after,
                        deployment=args.deployment,
                        result_storage=args.result_storage, lease_ms=args.lease_ms)
    if args.server_id:
        cfg.server_id = args.server_id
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
