"""Real processes on loopback, one set of helpers for the fleet demo, the tests and the benchmarks: a free port,
``python -m MODULE`` in its own process group with its output in a log, waiting for a line of that log, and
stopping the group (standard library only).

Each process gets its own session, so :func:`stop` ends it and whatever it started (a server's Prefect worker,
a router's children) with one signal to the group.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path


class NotReady(RuntimeError):
    """A process did not print the awaited line: it exited first, or the time ran out. ``message`` is the one
    line; ``str()`` adds the end of the log."""

    def __init__(self, message: str, tail: str = "") -> None:
        super().__init__(message + (f"\n{tail}" if tail else ""))
        self.message = message


def free_port() -> int:
    """A TCP port on loopback that nothing listens on now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def start(args: list[str], log: str | Path, env: dict[str, str] | None = None, cwd: str | Path | None = None,
          ready: str | None = None, timeout: float = 60.0) -> subprocess.Popen:
    """``python -m ARGS`` (this interpreter) in its own process group, stdout and stderr appended to ``log``;
    ``env`` replaces the environment (default: this one), ``PYTHONUNBUFFERED=1`` either way. With ``ready``,
    waits for that line (:func:`wait_line`) and stops the process when it does not come (:class:`NotReady`)."""
    full_env = dict(os.environ if env is None else env, PYTHONUNBUFFERED="1")
    with open(log, "ab") as f:  # the child holds its own descriptor
        proc = subprocess.Popen([sys.executable, "-m", *args], stdout=f, stderr=subprocess.STDOUT, env=full_env,
                                cwd=cwd, start_new_session=True)
    if ready is not None:
        try:
            wait_line(log, ready, proc, timeout)
        except NotReady:
            stop(proc, signal.SIGKILL)
            raise
    return proc


def start_exploregs(args: list[str], log: str | Path, env: dict[str, str] | None = None,
                    cwd: str | Path | None = None, ready: str | None = None, timeout: float = 60.0
                    ) -> subprocess.Popen:
    """``exploregs ARGS`` as :func:`start` starts a module."""
    return start(["exploregs", *args], log, env, cwd, ready, timeout)


def wait_line(log: str | Path, text: str, proc: subprocess.Popen | None = None, timeout: float = 60.0,
              count: int = 1) -> str:
    """Wait until ``text`` appears ``count`` times in ``log``; returns the log. :class:`NotReady` when ``proc``
    exits first or at ``timeout``, naming the log and the exit code, with the log's end."""
    log = Path(log)
    deadline = time.monotonic() + timeout
    while True:
        body = log.read_text(errors="replace") if log.exists() else ""
        if body.count(text) >= count:
            return body
        code = proc.poll() if proc is not None else None
        if code is not None or time.monotonic() > deadline:
            why = f"the process exited (code {code})" if code is not None else f"not within {timeout:g} s"
            raise NotReady(f"{text!r} did not appear in {log}: {why}", body[-3000:])
        time.sleep(0.05)


def stop(proc: subprocess.Popen, sig: int = signal.SIGTERM, timeout: float = 20.0) -> int | None:
    """Send ``sig`` to the process group :func:`start` made, SIGKILL after ``timeout`` s; returns the exit
    code (None for a process that is gone and not ours to reap)."""
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, sig)
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)
        except ProcessLookupError:
            pass
    return proc.returncode
