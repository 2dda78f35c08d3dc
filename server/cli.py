"""Server subcommands: ``align``, ``export-onnx`` (server.align_cli) and ``train`` (server.train_cli)."""

from __future__ import annotations

import argparse
import importlib

PARTS = ("server.align_cli", "server.train_cli")


def register(sub: argparse._SubParsersAction) -> None:
    for mod in PARTS:
        try:
            importlib.import_module(mod).register(sub)
        except ModuleNotFoundError as e:
            if e.name != mod:
                raise
