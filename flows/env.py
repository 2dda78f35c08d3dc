"""Prefect's environment for a run: quiet, offline and on loopback unless a server is configured.

Must run before ``prefect`` is imported. With ``PREFECT_API_URL`` set (in the environment, or in the active
Prefect profile by ``prefect config set PREFECT_API_URL=...``), flows run against that server and show up in
its UI, and the user's ``PREFECT_HOME`` is left alone; without it Prefect runs ephemeral (a temporary API on
127.0.0.1), with its home and result storage under the run's cache folder, analytics off. Onboard with no
network this still works.
"""

from __future__ import annotations

import os
from pathlib import Path

from shared.errors import InputError


def profile_api_url() -> str | None:
    """``PREFECT_API_URL`` of the active Prefect profile (``prefect config set``), read without importing prefect."""
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10: no TOML reader in the standard library
        return None
    home = Path(os.environ.get("PREFECT_HOME") or Path.home() / ".prefect").expanduser()
    path = Path(os.environ.get("PREFECT_PROFILES_PATH") or home / "profiles.toml").expanduser()
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, ValueError):
        return None
    name = os.environ.get("PREFECT_PROFILE") or data.get("active") or "ephemeral"
    url = data.get("profiles", {}).get(name, {}).get("PREFECT_API_URL")
    return str(url) if url else None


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
        # the ephemeral API starts in a subprocess; Prefect's 20 s timed out on a loaded 2-core machine
        "PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS": "120",
    }
    if not os.environ.get("PREFECT_API_URL"):
        url = profile_api_url()
        if url:  # a server from the user's profile: keep their home (where the profile lives), name it explicitly
            env["PREFECT_API_URL"] = url
        else:
            env["PREFECT_HOME"] = os.environ.get("PREFECT_HOME") or str(cache_dir / "prefect-home")
    for k, v in env.items():
        if k in ("PREFECT_HOME", "PREFECT_LOGGING_LEVEL", "PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS") and \
                os.environ.get(k):
            continue
        os.environ[k] = v
    if "PREFECT_HOME" in env:
        Path(os.environ["PREFECT_HOME"]).mkdir(parents=True, exist_ok=True)
    return env


class _NoInputErrorTraceback:
    """Logging filter: a record of an :class:`~shared.errors.InputError` keeps its message, loses its traceback."""

    def filter(self, record) -> bool:  # noqa: ANN001 - logging.LogRecord
        exc = record.exc_info[1] if record.exc_info else None
        if isinstance(exc, InputError):
            record.exc_info, record.exc_text = None, None
        return True


def quiet_input_errors() -> None:
    """Prefect logs a failed task's or flow's traceback on the terminal; for bad input the CLI prints the error
    itself, naming the input, so the terminal shows no traceback for it (the API's log keeps the full record).
    Call after :func:`configure_prefect`, once Prefect may be imported."""
    import logging

    from prefect.logging.configuration import ensure_logging_setup

    ensure_logging_setup()
    for handler in logging.getLogger().handlers:
        if not any(isinstance(f, _NoInputErrorTraceback) for f in handler.filters):
            handler.addFilter(_NoInputErrorTraceback())
