"""``exploregs run`` (the whole chain), ``exploregs demo`` (the same on the built-in dataset) and
``exploregs reprocess`` (scheduled reprocessing of stored missions)."""

from __future__ import annotations

import argparse
from pathlib import Path

DEFAULT_DATA = Path(__file__).resolve().parents[1] / "exploregs" / "data"


def default_dataset() -> Path:
    """The dataset that ships in the package: a simulated warehouse flight (MIT-0, ``infra/make_demo_flight.py``)."""
    path = DEFAULT_DATA / "warehouse_flight"
    if not (path / "transforms.json").is_file():
        from shared.errors import InputError

        raise InputError(f"the built-in dataset is missing: {path} (make it with infra/make_demo_flight.py)")
    return path


def _add_run_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--intrinsics", default=None, help="fx,fy,cx,cy[,k1,k2,p1,p2] for a plain image folder")
    p.add_argument("--strategy", default="bow", help="pair selection: bow | complete | swin-K")
    p.add_argument("--route", default="auto", choices=["auto", "pointmaps", "sfm"])
    p.add_argument("--backend", default="auto", help="auto | stereo | depth | onnx:MODEL.onnx")
    p.add_argument("--poses", default="none", choices=["given", "prior", "none"])
    p.add_argument("--max-size", type=int, default=512)
    p.add_argument("--iterations", type=int, default=None)
    p.add_argument("--test-every", type=int, default=8)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--views", default="all", choices=["all", "keyframes"],
                   help="all (default): the selector's keyframes and pairs, plus every other frame posed by pairing "
                        "it with its neighbouring keyframes (every frame trains the splats; linear extra pairs); "
                        "keyframes: reconstruct and train on the keyframes only (the edge's minimal set)")
    p.add_argument("--engine", default="prefect", choices=["prefect", "local"],
                   help="prefect: flows (ephemeral unless PREFECT_API_URL is set); local: one process, no Prefect")
    from shared.cli import add_strict_arg

    add_strict_arg(p)


def register(sub: argparse._SubParsersAction) -> None:
    r = sub.add_parser("run", help="photos or a mission -> splat, report (the whole chain)")
    r.add_argument("dataset")
    _add_run_args(r)
    r.set_defaults(func=_run)
    d = sub.add_parser("demo", help="`run` on the built-in dataset (a simulated mission: --poses prior)")
    _add_run_args(d)
    # the built-in dataset is a drone mission: its odometry enters the alignment as weighted priors, as it would
    # on a real flight (``--poses none`` ignores it except for the metrics)
    d.add_argument("--fleet", type=int, default=None, metavar="N",
                   help="the distributed system instead: a router, a server and N simulated drones as processes on "
                        "loopback, each drone's splat and summary back in OUT/droneK (flows/fleet_demo.py)")
    d.add_argument("--max-time", type=float, default=20.0, help="--fleet: each drone's flight time, s (20)")
    d.set_defaults(func=_demo, dataset=None, poses="prior")
    rp = sub.add_parser("reprocess", help="reconstruct the stored missions that have no current results")
    rp.add_argument("store", help="folder of mission datasets")
    rp.add_argument("--results", required=True, help="folder of results, one sub-folder per mission")
    rp.add_argument("--serve", action="store_true", help="serve on a schedule (needs PREFECT_API_URL)")
    rp.add_argument("--cron", default="0 3 * * *")
    rp.add_argument("--iterations", type=int, default=None)
    rp.add_argument("--max-size", type=int, default=512)
    rp.add_argument("--strategy", default="bow", help="pair selection: bow | complete | swin-K")
    rp.add_argument("--backend", default="auto", help="auto | stereo | depth | onnx:MODEL.onnx")
    rp.add_argument("--poses", default="none", choices=["given", "prior", "none"],
                    help="prior: the missions' odometry enters the alignment as weighted priors (as `demo`)")
    rp.add_argument("--views", default="all", choices=["all", "keyframes"])
    rp.set_defaults(func=_reprocess)


def run(cfg) -> dict:
    """Run the chain with the chosen engine; returns summary.json's content."""
    from flows import stages
    from shared.files import out_dir

    stages.open_run_dataset(cfg)  # fail at once on a missing, empty or (with --strict) broken dataset
    out_dir(cfg.out_dir)
    if cfg.engine == "local":
        from flows.local import run_local

        return run_local(cfg)
    from flows.env import configure_prefect

    configure_prefect(cfg.cache_dir)
    from flows.pipeline import run_flow

    return run_flow(cfg)


def _config(args: argparse.Namespace):
    from flows.config import RunConfig

    return RunConfig(dataset=str(args.dataset), out=args.out, intrinsics=args.intrinsics, strategy=args.strategy,
                     route=args.route, backend=args.backend, poses=args.poses, max_size=args.max_size,
                     iterations=args.iterations, test_every=args.test_every, seed=args.seed, engine=args.engine,
                     views=args.views, strict=args.strict)


def _run(args: argparse.Namespace) -> int:
    s = run(_config(args))
    print(f"done: PSNR {s.get('psnr')} dB, {s['n_keyframes']} keyframes, {s['n_views']} views, "
          f"{s['n_pairs']} pairs, {s['seconds']['total']:.0f} s")
    print(f"report: {Path(args.out).resolve() / 'report.html'}")
    return 0


def _demo(args: argparse.Namespace) -> int:
    if args.fleet is not None:
        from flows.fleet_demo import run_fleet_demo

        extra = ["--poses", args.poses, "--max-size", str(args.max_size), "--test-every", str(args.test_every),
                 "--engine", args.engine, "--views", args.views]
        if args.iterations is not None:
            extra += ["--iterations", str(args.iterations)]
        run_fleet_demo(Path(args.out), args.fleet, args.max_time, tuple(extra))
        return 0
    args.dataset = default_dataset()
    print(f"demo dataset: {args.dataset}")
    return _run(args)


def _reprocess(args: argparse.Namespace) -> int:
    import os

    from flows.config import RunConfig
    from flows.env import configure_prefect
    from shared.errors import InputError
    from shared.files import out_dir

    if not Path(args.store).is_dir():  # before Prefect starts: its flow run would log a traceback first
        raise InputError(f"mission store not found: {args.store}" if not Path(args.store).exists()
                         else f"mission store {args.store}: is a file, not a folder")
    out_dir(args.results, "--results")
    configure_prefect(Path(args.results) / ".cache")
    from flows.deployments import reprocess_missions, serve_reprocessing

    template = RunConfig(dataset="", out="", iterations=args.iterations, max_size=args.max_size,
                         strategy=args.strategy, backend=args.backend, poses=args.poses, views=args.views)
    if args.serve:
        if not os.environ.get("PREFECT_API_URL"):
            print("--serve needs a Prefect server: set PREFECT_API_URL (e.g. http://127.0.0.1:4200/api)")
            return 2
        serve_reprocessing(args.store, args.results, args.cron, template)
        return 0
    done = reprocess_missions(args.store, args.results, template)
    print(f"reprocessed {len(done)} mission(s): {done}")
    return 0
