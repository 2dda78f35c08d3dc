"""``exploregs run`` (the whole chain), ``exploregs demo`` (the same on the built-in dataset) and
``exploregs reprocess`` (scheduled reprocessing of stored missions). Their settings are
:class:`server.config.RunConfig`'s, one flag per field (``--align.poses prior``, ``--train.iterations 800``)."""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

from server.config import RunConfig
from shared.config import add_config_args, from_args

DEFAULT_DATA = Path(__file__).resolve().parents[1] / "exploregs" / "data"


def default_dataset() -> Path:
    """The dataset that ships in the package: a simulated warehouse flight (MIT-0, ``infra/make_demo_flight.py``)."""
    path = DEFAULT_DATA / "warehouse_flight"
    if not (path / "transforms.json").is_file():
        from shared.errors import InputError

        raise InputError(f"the built-in dataset is missing: {path} (make it with infra/make_demo_flight.py)")
    return path


def register(sub: argparse._SubParsersAction) -> None:
    r = sub.add_parser("run", help="photos or a mission -> splat, report (the whole chain)")
    r.add_argument("dataset", nargs="?", default=None,
                   help="transforms.json (or its folder), a COLMAP model folder, or a folder of images (default: "
                        "the dataset of --config)")
    r.add_argument("--out", required=True, help="output folder (config.json, pairs.json, ..., report.html)")
    add_config_args(r, RunConfig, exclude=("dataset",))
    r.set_defaults(func=_run)
    d = sub.add_parser("demo", help="`run` on the built-in dataset (a simulated mission: --align.poses prior)")
    d.add_argument("--out", required=True, help="output folder")
    d.add_argument("--fleet", type=int, default=None, metavar="N",
                   help="the distributed system instead: a router, a server and N simulated drones as processes on "
                        "loopback, each drone's splat and summary back in OUT/droneK (flows/fleet_demo.py)")
    from flows.fleet_demo import FLIGHT_S

    d.add_argument("--max-time", type=float, default=FLIGHT_S,
                   help=f"--fleet: each drone's flight time, s (default {FLIGHT_S:g})")
    add_config_args(d, RunConfig, exclude=("dataset",))
    d.set_defaults(func=_demo)
    rp = sub.add_parser("reprocess", help="reconstruct the stored missions that have no current results")
    rp.add_argument("store", help="folder of mission datasets")
    rp.add_argument("--results", required=True, help="folder of results, one sub-folder per mission")
    rp.add_argument("--serve", action="store_true", help="serve on a schedule (needs PREFECT_API_URL)")
    rp.add_argument("--cron", default="0 3 * * *", help="the schedule (cron syntax) of --serve (default 0 3 * * *)")
    add_config_args(rp, RunConfig, exclude=("dataset", "engine"))
    rp.set_defaults(func=_reprocess)


def run(cfg: RunConfig, out: str | Path) -> dict:
    """Run the chain with the chosen engine into ``out``; returns summary.json's content."""
    from server.pipeline import cache_dir, open_run_dataset
    from shared.files import out_dir

    open_run_dataset(cfg)  # fail at once on a missing, empty or (with --strict) broken dataset
    out_dir(out)
    if cfg.engine == "local":
        from flows.local import run_local

        return run_local(cfg, out)
    from flows.env import configure_prefect

    configure_prefect(cache_dir(Path(out)))
    from flows.pipeline import run_flow

    return run_flow(cfg, out)


def run_config(args: argparse.Namespace, base: RunConfig | None = None) -> RunConfig:
    """The run's settings: ``--config`` (or ``base``), the flags over it, the positional dataset over both."""
    cfg = from_args(RunConfig, args, base, exclude=("dataset",))
    if getattr(args, "dataset", None):
        cfg = replace(cfg, dataset=str(args.dataset))
    return cfg


def _run(args: argparse.Namespace) -> int:
    report(run(run_config(args), args.out), args.out)
    return 0


def report(s: dict, out: str | Path) -> None:
    """The two lines ``run`` prints at the end: the figures and the report's path."""
    print(f"done: PSNR {s.get('psnr')} dB, {s['n_keyframes']} keyframes, {s['n_views']} views, "
          f"{s['n_pairs']} pairs, {s['seconds']['total']:.0f} s")
    print(f"report: {Path(out).resolve() / 'report.html'}")


def demo_config() -> RunConfig:
    """``demo``'s defaults: the built-in mission, whose odometry enters the alignment as weighted priors as it
    would on a real flight (``--align.poses none`` ignores it except for the metrics)."""
    base = RunConfig(dataset=str(default_dataset()))
    return replace(base, align=replace(base.align, poses="prior"))


def _demo(args: argparse.Namespace) -> int:
    from shared.config import read_config

    base = read_config(args.config, RunConfig) if args.config else demo_config()
    cfg = run_config(args, base)
    if args.fleet is not None:
        from flows.fleet_demo import run_fleet_demo
        from server.config import MISSION_RUN_DEFAULTS, MISSION_RUN_EXCLUDE
        from shared.config import override, to_flags

        # every setting of this run, as `exploregs server` flags (those that differ from the server's defaults)
        extra = to_flags(cfg, override(RunConfig(), MISSION_RUN_DEFAULTS), MISSION_RUN_EXCLUDE)
        run_fleet_demo(Path(args.out), args.fleet, args.max_time, tuple(extra))
        return 0
    print(f"demo dataset: {cfg.dataset}")
    report(run(cfg, args.out), args.out)
    return 0


def _reprocess(args: argparse.Namespace) -> int:
    import os

    from flows.env import configure_prefect
    from shared.errors import InputError
    from shared.files import out_dir

    if not Path(args.store).is_dir():  # before Prefect starts: its flow run would log a traceback first
        raise InputError(f"mission store not found: {args.store}" if not Path(args.store).exists()
                         else f"mission store {args.store}: is a file, not a folder")
    out_dir(args.results, "--results")
    configure_prefect(Path(args.results) / ".cache")
    from flows.deployments import reprocess_missions, serve_reprocessing

    template = from_args(RunConfig, args, exclude=("dataset", "engine"))
    if args.serve:
        if not os.environ.get("PREFECT_API_URL"):
            print("--serve needs a Prefect server: set PREFECT_API_URL (e.g. http://127.0.0.1:4200/api)")
            return 2
        serve_reprocessing(args.store, args.results, args.cron, template)
        return 0
    done = reprocess_missions(args.store, args.results, template)
    print(f"reprocessed {len(done)} mission(s): {done}")
    return 0
