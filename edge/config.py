"""The edge commands' settings (standard library only: their options are built from them, :mod:`shared.config`,
without loading numpy or zenoh): :class:`AgentConfig` of ``exploregs edge`` (the agent itself is :mod:`edge.agent`)
and :class:`VocabConfig` of ``exploregs vocab train`` (:func:`edge.vocabulary.train_from_images`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from edge.sim.config import MissionConfig
from shared.errors import InputError
from shared.transport import TLS

CLI_EXCLUDE = ("connect", "zenoh_config", "tls", "sim")
"""The settings ``exploregs edge`` takes from other flags than its own generated ones: the transport's
(:func:`shared.transport.add_arguments`: ``--connect``, ``--zenoh-config FILE.json5``, ``--tls-*``, shared by every
networked command) and the simulated flight's (:class:`MissionConfig`'s flags, named as ``exploregs simulate``
names them: ``--world``, ``--max-time``, ``--camera.noise``, ...)."""

SIM_EXCLUDE = ("selector",)
"""The :class:`MissionConfig` settings ``exploregs edge`` does not take: the agent streams the onboard Match
Selector's keyframes and pairs (without it the server would get no keyframe)."""


@dataclass
class AgentConfig:
    """``exploregs edge``: the names, the flight (the simulator, a recorded mission replayed, or none), the spool and
    the link."""

    out: Path
    """output folder: config.json, edge.log, link.json, spool/, mission/ (a simulated flight's record) and what
    comes back (summary.json, splat.splat or splat.ply, points.ply)"""
    fleet: str = "fleet"
    """fleet name (a key chunk)"""
    drone: str = "drone1"
    """drone name (a key chunk)"""
    mission: str | None = None
    """mission name (a key chunk); none: the UTC start time + 4 hex digits"""
    replay: Path | None = None
    """replay this recorded mission folder (transforms.json + images) at its recorded frame rate instead of flying
    the simulator"""
    drain: bool = False
    """no flight: publish what the spool holds from earlier missions until it is acknowledged"""
    speed: float = 1.0
    """replay at this many times the recorded rate (0: as fast as possible)"""
    mavlink: str | None = None
    """a real autopilot (e.g. udpin:0.0.0.0:14540) on the wall clock instead of the simulated vehicle; the simulated
    camera renders at its reported pose"""
    sim: MissionConfig = field(default_factory=MissionConfig)
    """the simulated flight (unless --replay or --drain), as ``exploregs simulate`` takes it"""
    spool: Path | None = None
    """spool folder; none: OUT/spool"""
    spool_max_mb: float = 2048.0
    """spool size cap, MiB; when full the oldest telemetry, then frames, then pairs and features are dropped,
    keyframes last"""
    resend_after: float = 5.0
    """seconds after which a published message not yet acknowledged goes out again"""
    ack_interval: float = 0.5
    """seconds without an acknowledgement, while messages are in flight, after which the edge asks the server's
    ``stored`` queryable (the server pushes its acknowledgement after each commit; the query covers a push missed)"""
    wait: bool = True
    """wait after landing for the server's summary (--no-wait: leave without the results once every message is
    acknowledged; exit 3 if not within --timeout, the spool keeping the rest for the next start)"""
    timeout: float = 1800.0
    """seconds after landing to wait for the summary, or with --no-wait for every acknowledgement (exit 3 when it
    does not come)"""
    jpeg_quality: int = 90
    """JPEG quality of the frames sent, 1-100"""
    depth: bool = True
    """send the camera's depth with the frames (16-bit PNG; --no-depth: none)"""
    connect: list[str] = field(default_factory=list)
    """the router's endpoints (--connect)"""
    zenoh_config: str | None = None
    """a Zenoh json5 config file (--zenoh-config FILE.json5)"""
    tls: TLS | None = None
    """the TLS files (--tls-root-ca, --tls-key, --tls-cert)"""
    lease_ms: int | None = None
    """Zenoh link lease (how soon a lost peer's presence ends), milliseconds; none: Zenoh's default"""
    quiet: bool = False
    """no flight progress bar"""

    def __post_init__(self) -> None:
        from shared import wire  # numpy: not at import (the parser of every command imports this module)

        wire.check_chunk("fleet", self.fleet)
        wire.check_chunk("drone", self.drone)
        if self.mission is not None:
            wire.check_chunk("mission", self.mission)
        if self.replay is not None and self.drain:
            raise InputError("give one of --replay MISSION_DIR (a recorded mission) or --drain (no flight), not both")
        if not 1 <= self.jpeg_quality <= 100:
            raise InputError(f"--jpeg-quality must be 1-100, got {self.jpeg_quality}")
        if self.timeout <= 0:
            raise InputError(f"--timeout must be positive, got {self.timeout}")
        if self.spool_max_mb <= 0:
            raise InputError(f"--spool-max-mb must be positive, got {self.spool_max_mb}")
        self.out = Path(self.out)
        if self.replay is not None:
            self.replay = Path(self.replay)

    @property
    def flight(self) -> str:
        """What this agent flies, in words (for the log)."""
        return f"a replay of {self.replay}" if self.replay is not None else "no flight (--drain)" if self.drain \
            else f"the simulator in {self.sim.world}"


@dataclass
class VocabConfig:
    """A BoW vocabulary's training (the shipped ``edge/data/vocab.npz`` was made with these defaults, VOCAB.md)."""

    k: int = 10
    """branching factor of the vocabulary tree"""
    levels: int = 6
    """depth L of the tree (k^L words)"""
    seed: int = 0
    """random seed (k-majority starts, perspective views): the same seed and images give the same file"""
    views: int = 60
    """random perspective views of each training image, each one training image of its own"""
    fast_threshold: int = 10
    """FAST corner threshold of the training features"""
    max_size: int = 640
    """long image side, pixels, the images are loaded at"""
