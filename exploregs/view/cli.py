"""``exploregs view``: the run viewer (a run folder) or the ground station (``--connect`` to a Zenoh router)."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    v = sub.add_parser("view", help="open a run's splat, cameras and pair graph in the browser, or the live fleet")
    v.add_argument("run_dir", nargs="?", help="a run folder (exploregs run/demo --out DIR)")
    v.add_argument("--connect", default=None, metavar="ENDPOINT",
                   help="live mode: a Zenoh router to follow the fleet on, e.g. tcp/127.0.0.1:7447")
    v.add_argument("--fleet", default="*", help="live mode: the fleet to follow (default: every fleet)")
    from shared.transport import add_arguments

    add_arguments(v.add_argument_group("live mode: the Zenoh session (a secure router: the viewer's certificate)"),
                  connect=False)
    v.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1)")
    v.add_argument("--port", type=int, default=8765, help="port to listen on (default 8765; 0: any free port)")
    v.set_defaults(func=_view)


def _view(args: argparse.Namespace) -> int:
    from exploregs.view.server import bind, offline_app, serve
    from shared.errors import InputError

    if (args.run_dir is None) == (args.connect is None):
        raise InputError("give either a run folder or --connect ENDPOINT")
    if args.connect is not None:
        from exploregs.view.live import connect, live_app
        from shared.transport import tls_from_args

        sock = bind(args.host, args.port)
        fleet, feed = connect(args.connect, args.fleet, tls_from_args(args), args.zenoh_config)
        try:
            serve(live_app(fleet, args.connect), sock, f"ground station, {args.connect}")
        finally:
            feed.close()
        return 0
    from exploregs.view.run import open_run

    view = open_run(args.run_dir)
    sock = bind(args.host, args.port)
    serve(offline_app(view), sock, f"{view.root}, {view.n_gaussians} Gaussians from {view.splat_source}")
    return 0
