"""The streaming server's settings, :class:`StationConfig` (standard library only: ``exploregs server`` builds its
options from it, :mod:`shared.config`, without loading numpy, zenoh or Prefect). The server is
:mod:`flows.station`."""

from __future__ import annotations

import os
import socket
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

from server.config import MISSION_RUN_DEFAULTS, RunConfig
from shared.config import override
from shared.errors import InputError
from shared.transport import TLS

if TYPE_CHECKING:
    from server.store import Mission

CLI_EXCLUDE = ("connect", "zenoh_config", "tls", "run")
"""The settings ``exploregs server`` takes from other flags than its own generated ones: the transport's
(:func:`shared.transport.add_arguments`: ``--connect``, ``--config FILE.json5``, ``--tls-*``, shared by every
networked command) and every mission's run (:func:`server.config.add_mission_run_args`: the flags of
``exploregs run``, ``--train.iterations`` ...)."""


@dataclass
class StationConfig:
    """``exploregs server``: the store, the work done while drones fly, when a mission's reconstruction runs and
    where (the ``run`` settings apply to every mission's reconstruction)."""

    store: str
    """mission store folder: STORE/<fleet>/<drone>/<mission>/ (STORE/config.json records these settings)"""
    server_id: str | None = None
    """name of this server's presence token; none: HOST-PID"""
    workers: int = 1
    """missions doing heavy work at once"""
    run: RunConfig = field(default_factory=lambda: override(RunConfig(), MISSION_RUN_DEFAULTS))
    """every mission's reconstruction settings (its ``dataset`` is the mission's folder in the store)"""
    points_every: int = 8
    """in flight: a provisional alignment (and result/points) every this many new keyframes"""
    in_flight: bool = True
    """work while the drone flies: the pair graph, the pairs' pointmaps, provisional alignments and training
    (--no-in-flight: no work before the mission is finished)"""
    train_steps: int = 25
    """in flight, once the pairs so far are done: training steps per pass on the views aligned so far, which the
    final training starts from (see train.warm_start); 0: no training in flight"""
    store_only: bool = False
    """store and acknowledge every mission, reconstruct none (later: exploregs reprocess)"""
    complete_timeout: float = 120.0
    """seconds after `finished` to wait for missing messages before reconstructing anyway"""
    forget_after: float = 30.0
    """seconds a mission stays in memory once settled (no message for this long, its dataset written and, when
    reconstructing, its results sent or the mission aborted); then its worker ends and its state is read back from
    the store's journal by its next message or query (a server holds the missions under way, not every one it
    stored)"""
    deployment: str | None = None
    """FLOW/DEPLOYMENT: with PREFECT_API_URL, emit a Prefect event per finished mission for this deployment's
    trigger (see `exploregs deploy`) instead of running the flow here"""
    result_storage: str | None = None
    """Prefect result storage the workers share (a path or an fsspec URL); none: the run folder's own"""
    lease_ms: int | None = None
    """Zenoh link lease (how soon a lost peer's presence ends), milliseconds; none: Zenoh's default"""
    log: str | None = None
    """also log to this file"""
    connect: list[str] = field(default_factory=list)
    """the router's endpoints (--connect)"""
    zenoh_config: str | None = None
    """a Zenoh json5 config file (--config FILE.json5)"""
    tls: TLS | None = None
    """the TLS files (--tls-root-ca, --tls-key, --tls-cert)"""

    def __post_init__(self) -> None:
        if self.server_id is None:
            self.server_id = f"{socket.gethostname()}-{os.getpid()}".replace(".", "-")
        if self.forget_after < 0:
            raise InputError(f"server --forget-after {self.forget_after:g}: a number of seconds, 0 or more")
        if self.workers < 1:
            raise InputError(f"server --workers {self.workers}: at least 1")

    @property
    def reconstruct(self) -> bool:
        """Whether missions are reconstructed here or by a deployment (not ``--store-only``)."""
        return not self.store_only

    def run_config(self, m: Mission) -> RunConfig:
        """The run settings of mission ``m`` (its folder in the store as the dataset)."""
        return replace(self.run, dataset=str(m.root))
