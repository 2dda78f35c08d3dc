"""Prefect's environment for a run: quiet, offline and on loopback unless a server is configured.

Must run before ``prefect`` is imported. With ``PREFECT_API_URL`` set, flows run against that server and
show up in its UI; without it Prefect runs ephemeral (a temporary API on 127.0.0.1), with its home and
result storage under the run's cache folder, analytics off. Onboard with no network this still works.
"""

from __future__ import annotations

import os
from pathlib import Path


def configure_prefect(cache_dir: Path) -> dict[str, str]:
    """Set Prefect's environment for a run whose persisted results live in ``cache_dir``; returns what it set."""
    cache_dir = Path(cache_dir).resolve()
    env = {
        "PREFECT_SERVER_ANALYTICS_ENABLED": "false",
        "DO_NOT_TRACK": "1",
        "PREFECT_LOCAL_STORAGE_PATH": str(cache_dir / "results"),
        "PREFECT_RESULTS_PERSIST_BY_DEFAULT": "true",
        "PREFECT_LOGGING_LEVEL": os.environ.get("PREFECT_LOGGING_LEVEL", "WARNING"),
        "PREFECT_SERVER_API_HOST": "127.0.0.1",
    }
    if not os.environ.get("PREFECT_API_URL"):
        env["PREFECT_HOME"] = os.environ.get("PREFECT_HOME") or str(cache_dir / "prefect-home")
    for k, v in env.items():
        if k in ("PREFECT_HOME", "PREFECT_LOGGING_LEVEL") and os.environ.get(k):
            continue
        os.environ[k] = v
    Path(os.environ.get("PREFECT_HOME", cache_dir / "prefect-home")).mkdir(parents=True, exist_ok=True)
    return env
