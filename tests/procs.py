"""Real processes on loopback for the distributed-system tests: free ports, start, wait for a line, stop."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
WAREHOUSE = REPO / "exploregs" / "data" / "warehouse_flight"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def env() -> dict[str, str]:
    e = {k: v for k, v in os.environ.items() if not k.startswith("PREFECT_API")}
    e.update(PYTHONPATH=str(REPO), OMP_WAIT_POLICY="PASSIVE", PREFECT_LOGGING_LEVEL="WARNING",
             PREFECT_SERVER_ANALYTICS_ENABLED="false", DO_NOT_TRACK="1", PYTHONUNBUFFERED="1")
    return e


def start(args: list[str], log: Path, extra_env: dict[str, str] | None = None, **kw) -> subprocess.Popen:
    """``python -m ARGS`` in its own process group, stdout and stderr to ``log``."""
    f = open(log, "ab")
    return subprocess.Popen([sys.executable, "-m", *args], stdout=f, stderr=subprocess.STDOUT,
                            env={**env(), **(extra_env or {})}, cwd=REPO, start_new_session=True, **kw)


def wait_for(log: Path, text: str, timeout: float = 60.0, proc: subprocess.Popen | None = None) -> str:
    """Wait until ``text`` appears in ``log``; returns the log. Fails naming the log when it does not."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        body = log.read_text(errors="replace") if log.exists() else ""
        if text in body:
            return body
        if proc is not None and proc.poll() is not None:
            break
        time.sleep(0.2)
    raise AssertionError(f"{text!r} not in {log} within {timeout} s:\n{log.read_text(errors='replace')[-3000:]}")


def stop(proc: subprocess.Popen, sig: int = signal.SIGTERM, timeout: float = 20.0) -> int | None:
    """Signal the process group we started, escalate to SIGKILL; returns the exit code."""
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


class Fleet:
    """A router and a server on a free loopback port, logs under ``tmp``; ``stop()`` ends both."""

    def __init__(self, tmp: Path, server_args: tuple[str, ...] = (), server_env: dict[str, str] | None = None) -> None:
        tmp.mkdir(parents=True, exist_ok=True)
        self.tmp, self.port = tmp, free_port()
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        self.store = tmp / "store"
        self.router_log, self.server_log = tmp / "router.log", tmp / "server.log"
        self.server_args, self.server_env = server_args, server_env
        self.router = start(["exploregs", "router", "--listen", self.endpoint], self.router_log)
        wait_for(self.router_log, "router ready", 30, self.router)
        self.server: subprocess.Popen | None = None
        self.start_server()

    def start_server(self) -> None:
        self.server = start(["exploregs", "server", "--connect", self.endpoint, "--store", str(self.store),
                             *self.server_args], self.server_log, self.server_env)
        n = self.server_log.read_text().count("server ready") if self.server_log.exists() else 0
        deadline = time.monotonic() + 60
        while (self.server_log.read_text().count("server ready") if self.server_log.exists() else 0) <= n:
            assert self.server.poll() is None and time.monotonic() < deadline, self.server_log.read_text()[-3000:]
            time.sleep(0.2)

    def publisher(self, out: Path, drone: str = "d1", fleet: str = "f1", mission: str = "m1", frames: int = 10,
                  extra: tuple[str, ...] = ()) -> subprocess.Popen:
        out.mkdir(parents=True, exist_ok=True)
        return start(["tests.wire_publisher", "--connect", self.endpoint, "--fleet", fleet, "--drone", drone,
                      "--mission", mission, "--dataset", str(WAREHOUSE), "--frames", str(frames), "--out", str(out),
                      *extra], out / "publisher.log")

    def stop(self) -> None:
        if self.server is not None:
            stop(self.server)
        stop(self.router)


def short_flight(dst: Path, n: int, src: Path = WAREHOUSE) -> Path:
    """The first ``n`` frames of the recorded mission ``src`` as a mission folder of their own (images, depth,
    transforms.json, mission.json with their frame times, ground truth), for a quicker replay."""
    import json
    import shutil

    t = json.loads((src / "transforms.json").read_text())
    t["frames"] = t["frames"][:n]
    for f in t["frames"]:
        for k in ("file_path", "depth_file_path"):
            if k in f:
                (dst / f[k]).parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(src / f[k], dst / f[k])
    (dst / "transforms.json").write_text(json.dumps(t, indent=1))
    m = json.loads((src / "mission.json").read_text())
    m.update(frame_stamps=m["frame_stamps"][:n], n_frames=n)
    (dst / "mission.json").write_text(json.dumps(m, indent=1))
    gt = json.loads((src / "ground_truth.json").read_text())
    if isinstance(gt.get("frames"), list):
        gt["frames"] = gt["frames"][:n]
    (dst / "ground_truth.json").write_text(json.dumps(gt, indent=1))
    return dst
