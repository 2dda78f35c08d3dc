"""The run's settings: one tree of the stages' dataclasses, shared by ``exploregs run``, the Prefect flow, the
local engine, the streaming server and ``exploregs edge --local`` (standard library only).

    RunConfig
      dataset, intrinsics, strict, engine
      select: shared.selection.SelectConfig   (strategy, max_size, selector: SelectorConfig)
      align:  server.align.config.AlignConfig  (route, backend, poses, max_size, views, solver, gates, ...)
      train:  server.splat.config.TrainConfig  (iterations, test_every, rasterizer, max_size, ...)

On the command line every leaf is a flag named by its path (``--align.solver.method adam``,
``--train.iterations 800``); every run folder records the tree in ``config.json`` (:func:`shared.config.
write_config`) and ``--config FILE`` reruns from one.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from typing import Literal

from server.align.config import AlignConfig
from server.splat.config import TrainConfig
from shared.config import add_dataclass_args, from_args, given_flags, override
from shared.selection import SelectConfig


@dataclass
class RunConfig:
    """The whole chain: select, pointmaps, align, train, evaluate."""

    dataset: str = ""
    """the dataset: transforms.json (or its folder), a COLMAP model folder, or a folder of images"""
    intrinsics: str | None = None
    """fx,fy,cx,cy[,k1,k2,p1,p2] for a plain image folder"""
    strict: bool = False
    """a broken image file fails the run at once, naming every one (default: skipped and listed in the outputs'
    skipped_files)"""
    engine: Literal["prefect", "local"] = "prefect"
    """prefect: Prefect flows (ephemeral unless PREFECT_API_URL is set), cached per task; local: one process, no
    Prefect (results are the same)"""
    select: SelectConfig = field(default_factory=SelectConfig)
    """pair selection"""
    align: AlignConfig = field(default_factory=AlignConfig)
    """alignment"""
    train: TrainConfig = field(default_factory=TrainConfig)
    """training and evaluation"""


MISSION_RUN_DEFAULTS: dict[str, object] = {"align.poses": "prior"}
"""Where the streaming server's mission runs differ from :class:`RunConfig`'s defaults: a streamed mission carries
the drone's recorded odometry, which enters the alignment as weighted priors."""

MISSION_RUN_EXCLUDE = ("dataset", "intrinsics")
"""The settings a mission's run takes from the mission itself (its folder and its camera), not from flags."""

ONBOARD_RUN_DEFAULTS: dict[str, object] = {**MISSION_RUN_DEFAULTS, "engine": "local"}
"""``exploregs edge --local``: a mission's run in the drone's own process, without a Prefect server."""


def add_mission_run_args(parser: argparse.ArgumentParser, title: str,
                         defaults: dict[str, object] = MISSION_RUN_DEFAULTS, description: str | None = None) -> None:
    """The flags of a mission's reconstruction (``exploregs server``, ``exploregs edge --local``) in help section
    ``title``: every :class:`RunConfig` setting as in ``exploregs run`` less :data:`MISSION_RUN_EXCLUDE`, with
    ``defaults`` shown (and used by :func:`mission_run_config`)."""
    add_dataclass_args(parser, RunConfig, exclude=MISSION_RUN_EXCLUDE, defaults=defaults, title=title,
                       description=description)


def mission_run_config(args: argparse.Namespace, defaults: dict[str, object] = MISSION_RUN_DEFAULTS,
                       dataset: str = "") -> RunConfig:
    """The :class:`RunConfig` of :func:`add_mission_run_args`' flags (the same ``defaults``) over ``dataset``."""
    return from_args(RunConfig, args, override(RunConfig(dataset=dataset), defaults), exclude=MISSION_RUN_EXCLUDE)


def given_mission_run_flags(args: argparse.Namespace) -> list[str]:
    """The :func:`add_mission_run_args` flags present in ``args`` (given on the command line), as flags."""
    return given_flags(RunConfig, args, exclude=MISSION_RUN_EXCLUDE)
