"""Real processes on loopback for the distributed-system tests: :mod:`shared.procs` (free ports, start, wait
for a line, stop) run from this checkout with the tests' environment, and a router + server :class:`Fleet`."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

from shared import procs
from shared.procs import free_port, stop, wait_line

__all__ = ["REPO", "WAREHOUSE", "Fleet", "env", "free_port", "start", "stop", "wait_line"]

REPO = Path(__file__).resolve().parents[1]
WAREHOUSE = REPO / "exploregs" / "data" / "warehouse_flight"


def env() -> dict[str, str]:
    """The environment of the tests' processes: this checkout's code, no Prefect server unless a test names one,
    quiet Prefect, passive OpenMP."""
    e = {k: v for k, v in os.environ.items() if not k.startswith("PREFECT_API")}
    e.update(PYTHONPATH=str(REPO), OMP_WAIT_POLICY="PASSIVE", PREFECT_LOGGING_LEVEL="WARNING",
             PREFECT_SERVER_ANALYTICS_ENABLED="false", DO_NOT_TRACK="1", PYTHONUNBUFFERED="1")
    return e


def start(args: list[str], log: Path, extra_env: dict[str, str] | None = None, ready: str | None = None,
          timeout: float = 60.0) -> subprocess.Popen:
    """``python -m ARGS`` from the checkout with :func:`env` (plus ``extra_env``), as :func:`shared.procs.start`."""
    return procs.start(args, log, {**env(), **(extra_env or {})}, REPO, ready, timeout)


class Fleet:
    """A router and a server on a free loopback port, logs under ``tmp``; ``stop()`` ends both."""

    def __init__(self, tmp: Path, server_args: tuple[str, ...] = (), server_env: dict[str, str] | None = None) -> None:
        tmp.mkdir(parents=True, exist_ok=True)
        self.tmp, self.port = tmp, free_port()
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        self.store = tmp / "store"
        self.router_log, self.server_log = tmp / "router.log", tmp / "server.log"
        self.server_args, self.server_env = server_args, server_env
        self.router = start(["exploregs", "router", "--listen", self.endpoint], self.router_log, ready="router ready",
                            timeout=30)
        self.server: subprocess.Popen | None = None
        self.start_server()

    def start_server(self) -> None:
        """(Re)start the server and wait for its ``server ready`` (a restart appends to the same log)."""
        n = self.server_log.read_text().count("server ready") if self.server_log.exists() else 0
        self.server = start(["exploregs", "server", "--connect", self.endpoint, "--store", str(self.store),
                             *self.server_args], self.server_log, self.server_env)
        wait_line(self.server_log, "server ready", self.server, 60, count=n + 1)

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
