"""Edge subcommands: ``select``, ``vocab`` (edge.select_cli) and ``simulate`` (edge.sim_cli)."""

from __future__ import annotations

import argparse
import importlib

PARTS = ("edge.select_cli", "edge.sim_cli")


def register(sub: argparse._SubParsersAction) -> None:
    for mod in PARTS:
        try:
            importlib.import_module(mod).register(sub)
        except ModuleNotFoundError as e:
            if e.name != mod:
                raise
