"""Shared fixtures: paths to the data beside the checkout, a quiet offline Prefect home, a real Prefect server,
a headless browser."""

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
# one Prefect home (its SQLite database) per pytest-xdist worker: workers never share a database
WORKER = os.environ.get("PYTEST_XDIST_WORKER", "main")
os.environ.setdefault("PREFECT_HOME", str(REPO / ".pytest_prefect_home" / WORKER))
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


@pytest.fixture
def prefect_server(tmp_path):
    """A real Prefect server on a free loopback port (home under tmp_path, analytics off); yields its API URL.
    Skips, naming its log, when the server does not answer within 180 s (a loaded machine)."""
    import time
    import urllib.request

    from shared.procs import free_port, start, stop

    port = free_port()
    env = {k: v for k, v in os.environ.items() if not k.startswith("PREFECT_")}
    env.update(PREFECT_HOME=str(tmp_path / "server-home"), PREFECT_SERVER_ANALYTICS_ENABLED="false", DO_NOT_TRACK="1")
    log = tmp_path / "server.log"
    proc = start(["prefect", "server", "start", "--host", "127.0.0.1", "--port", str(port)], log, env)
    api = f"http://127.0.0.1:{port}/api"
    try:
        deadline = time.monotonic() + 180
        while True:
            try:
                with urllib.request.urlopen(f"{api}/health", timeout=2) as r:
                    if r.status == 200:
                        break
            except OSError:
                pass
            if proc.poll() is not None or time.monotonic() > deadline:
                pytest.skip(f"the Prefect server did not come up on 127.0.0.1:{port} within 180 s "
                            f"(exit code {proc.poll()}); see {log}")
            time.sleep(0.5)
        yield api
    finally:
        stop(proc)


@pytest.fixture(scope="session")
def browser():
    """Headless Chromium through Playwright (:func:`exploregs.view.browser.launch_chromium`), one per session;
    skips, saying what is missing, without Chromium or Playwright."""
    from exploregs.view.browser import chromium_missing, launch_chromium

    why = chromium_missing()
    if why:
        pytest.skip(f"browser tests need Chromium and Playwright: {why}")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        b = launch_chromium(pw)
        yield b
        b.close()


@pytest.fixture
def router(tmp_path):
    """``tests/wire_sink.py --router`` (a Zenoh router session) on a free loopback port; yields its endpoint."""
    import signal

    from tests.procs import free_port, start, stop

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    p = start(["tests.wire_sink", "--router", endpoint], tmp_path / "router.log", ready="router ready")
    yield endpoint
    stop(p, signal.SIGINT)
