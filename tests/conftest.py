"""Shared fixtures: paths to the data beside the checkout, a quiet offline Prefect home."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from shared.runtime import passive_openmp

passive_openmp()

REPO = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("EXPLOREGS_DATA", REPO.parent / "shared" / "data"))  # a worktree names it

os.environ.setdefault("PREFECT_SERVER_ANALYTICS_ENABLED", "false")
os.environ.setdefault("DO_NOT_TRACK", "1")
os.environ.setdefault("PREFECT_HOME", str(REPO / ".pytest_prefect_home"))
os.environ.setdefault("PREFECT_LOGGING_LEVEL", "WARNING")


def _need(path: Path) -> Path:
    if not path.exists():
        pytest.skip(f"test data not present: {path}")
    return path


@pytest.fixture(scope="session")
def fox_dir() -> Path:
    return _need(DATA / "fox")


@pytest.fixture(scope="session")
def tum_dir() -> Path:
    return _need(DATA / "tum_fr3_office_seq")


@pytest.fixture(scope="session")
def warehouse_dir() -> Path:
    return _need(DATA / "warehouse_world")
