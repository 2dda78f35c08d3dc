"""The run's configuration: one dataclass, shared by the Prefect flow, the local engine and the CLI."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path


@dataclass
class RunConfig:
    """``exploregs run`` options. ``backend`` "auto": depth when the dataset has depth, else stereo."""

    dataset: str
    out: str
    intrinsics: str | None = None
    strategy: str = "bow"
    route: str = "auto"
    backend: str = "auto"
    poses: str = "none"
    max_size: int | None = 512
    iterations: int | None = None
    test_every: int = 8
    seed: int = 0
    engine: str = "prefect"
    views: str = "all"  # all: every frame attached to its neighbouring keyframes; keyframes: the selector's only
    strict: bool = False  # a broken image file fails the run at once (default: skipped, listed in skipped_files)
    fail_stage: str | None = field(default=None, repr=False)  # testing: raise inside this stage once

    @property
    def out_dir(self) -> Path:
        return Path(self.out)

    @property
    def cache_dir(self) -> Path:
        return Path(self.out) / ".cache"

    def to_dict(self) -> dict:
        d = asdict(self)
        d.pop("fail_stage")
        return d
