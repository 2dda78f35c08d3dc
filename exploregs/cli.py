"""The ``exploregs`` command: argparse, one thin subcommand per library function.

Each area registers its own subcommands (``shared.cli``, ``edge.cli``, ``exploregs.align_cli``,
``exploregs.train_cli``, ``flows.cli``); those modules import only argparse and the settings dataclasses (standard
library) at the top, so ``exploregs select`` never loads torch. Every command with settings takes them as flags
generated from its dataclass (:mod:`shared.config`), and ``--config FILE`` to start from a ``config.json``.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from exploregs import __version__
from shared.errors import InputError
from shared.runtime import passive_openmp

passive_openmp()  # before any subcommand loads torch

AREAS = ("shared.cli", "edge.cli", "exploregs.align_cli", "exploregs.train_cli", "flows.cli", "flows.station_cli",
         "exploregs.edge_cli",
         "exploregs.view.cli")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="exploregs", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"exploregs {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for mod in AREAS:
        try:
            area = importlib.import_module(mod)
        except ModuleNotFoundError as e:
            if e.name == mod:
                continue
            raise
        area.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        rc = args.func(args)
    except InputError as e:
        print(f"exploregs {args.command}: error: {e}", file=sys.stderr)
        return 2
    except OSError as e:  # a file system refusal (permission, space, a file where a folder goes): it names the path
        print(f"exploregs {args.command}: error: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    return int(rc or 0)


if __name__ == "__main__":
    sys.exit(main())
