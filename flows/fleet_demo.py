"""``exploregs demo --fleet N``: the distributed system on one machine, every part its own process.

A router and a server on a free loopback port, then N simulated drones (``exploregs edge --world warehouse``,
seeds 0..N-1) at once; each drone's splat and summary come back into ``OUT/drone-K/``. Logs of every process
are in ``OUT/logs/``; the store is ``OUT/store``.
"""

from __future__ import annotations

import json
import subprocess
import time
from pathlib import Path

from shared.errors import InputError
from shared.procs import NotReady, free_port, start_exploregs, stop, wait_line

FLIGHT_S = 20.0
"""each simulated drone's flight time, s"""


def run_fleet_demo(out: Path, n: int, max_time: float = FLIGHT_S, server_args: tuple[str, ...] = (),
                   timeout: float = 1800.0) -> dict:
    """Router, server and ``n`` simulated drones as processes; returns {drone: summary}."""
    if n < 1:
        raise InputError(f"demo --fleet {n}: needs at least one drone")
    out = Path(out)
    logs = out / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    ep = f"tcp/127.0.0.1:{free_port()}"
    procs: list[subprocess.Popen] = []
    t0 = time.perf_counter()
    try:
        router = start_exploregs(["router", "--listen", ep], logs / "router.log")
        procs.append(router)
        _ready(logs / "router.log", "router ready", router, 60)
        server = start_exploregs(["server", "--connect", ep, "--store", str(out / "store"), "--log",
                                  str(logs / "server.log"), *server_args], logs / "server.out")
        procs.append(server)
        _ready(logs / "server.out", "server ready", server, 120)
        print(f"demo: router {ep}, server up; {n} drone(s) take off (logs in {logs})", flush=True)
        drones = {}
        for k in range(n):
            d = f"drone{k + 1}"
            drones[d] = start_exploregs(["edge", "--connect", ep, "--fleet", "demo", "--drone", d, "--world",
                                         "warehouse", "--seed", str(k), "--max-time", str(max_time), "--out",
                                         str(out / d), "--timeout", str(timeout), "--quiet"], logs / f"{d}.log")
            procs.append(drones[d])
        results = {}
        for d, p in drones.items():
            rc = p.wait(timeout=timeout + 600)
            s_path = out / d / "summary.json"
            if rc != 0 or not s_path.is_file():
                raise InputError(f"demo: {d} exited {rc} without a summary (see {logs / (d + '.log')})")
            results[d] = json.loads(s_path.read_text())
            print(f"demo: {d}: splat {out / d / 'splat.splat'} back at the edge; PSNR {results[d].get('psnr')} dB, "
                  f"{results[d].get('n_views')} views, {results[d].get('n_pairs')} pairs", flush=True)
        print(f"demo: {n} drone(s) done in {time.perf_counter() - t0:.0f} s; store {out / 'store'}", flush=True)
        return results
    finally:
        for p in reversed(procs):
            stop(p)


def _ready(log: Path, text: str, proc: subprocess.Popen, timeout: float) -> None:
    try:
        wait_line(log, text, proc, timeout)
    except NotReady as e:
        raise InputError(f"demo: {e.message}") from None
