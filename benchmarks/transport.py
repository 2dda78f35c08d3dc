"""Transport: 1 and 4 drones replaying a mission at once through the router to a storing ground station.

    flock /tmp/exploregs-bench.lock .venv/bin/python benchmarks/transport.py [--drones 1,4] [--replay DIR]
        [--target sink|server] [--modes rate,burst,drain,store]

Per run: a router process, the ground station (``--target server``: ``exploregs server --store-only``,
storing and acknowledging, no reconstruction, so that it measures the transport and the store, edges leaving at
landing once acknowledged, latency and rate from the server's own tables; ``sink``,
the default: ``tests/wire_sink.py``, a storing
subscriber that validates and appends each message and answers ``stored``) and N ``exploregs edge --replay DIR``
processes, in three modes: ``rate`` (``--speed 1``, the recorded frame rate: the latency a flying drone sees),
``burst`` (``--speed 0``: as fast as each edge can select and encode, so bound by the Match Selectors sharing the
cores) and ``drain`` (each spool filled first, untimed, then published at once: the transport's capacity).

Printed per run: keyframes/s per drone (first keyframe published to last keyframe stored, from the sink's
records; ``server``: to the last keyframe acknowledged, the edge's ``link.json``), bytes per keyframe (encoded
JPEG + 16-bit depth PNG + header) and per keyframe with its features,
publish-to-stored latency p50/p95 (the sink's receive time minus the publish time the edge attaches; ``server``:
publish-to-acknowledged, which adds the acknowledgement's way back), CPU seconds per keyframe by role (every
process of a role together, from the edges' start to their exit, divided by all drones' keyframes: the edges from
their ``link.json`` ``cpu_s``, whole process and the part after start-up, the router and the ground station by
psutil; the figure that does not depend on the machine's load, with the keyframes/s those CPU seconds allow on its
cores) and the ratio of the 4-drone figures to the 1-drone ones measured in the same run. Targets with 4 drones:
>= 20 keyframes/s per drone, read as the
capacity (``drain``: a drone records 2-3 keyframes a second, so what matters is how fast the link clears a backlog),
and p95 <= 50 ms, read at the recorded rate (``rate``: in a drained burst the latency is the queue's length, not
the link's). Each mode also prints the literal reading (both figures of that mode against both targets).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import psutil

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
DEMO = REPO / "exploregs" / "data" / "warehouse_flight"

from shared.procs import free_port, start, stop  # noqa: E402


def edge_cmd(ep: str, k: int, n: int, out: Path, *extra: str) -> list[str]:
    return ["exploregs", "edge", "--connect", ep, "--fleet", "bench", "--drone", f"d{k}",
            "--mission", f"n{n}", "--out", str(out), "--spool", str(out / "spool"), "--quiet", *extra]


def run(n: int, replay: Path, target: str, tmp: Path, mode: str) -> dict:
    drain = mode == "drain"
    port = free_port()
    ep = f"tcp/127.0.0.1:{port}"
    router = start(["tests.wire_sink", "--router", ep], tmp / "router.log", cwd=REPO, ready="router ready")
    if drain:  # fill each drone's spool first (no ground station: nothing is acknowledged), untimed
        fill = [start(edge_cmd(ep, k, n, tmp / f"edge{k}", "--replay", str(replay), "--speed", "0", "--no-wait",
                               "--timeout", "0.5"), tmp / f"fill{k}.log", cwd=REPO) for k in range(n)]
        for p in fill:
            p.wait(300)
    store = tmp / "store"
    if target == "server":
        gs = start(["exploregs", "server", "--connect", ep, "--store", str(store), "--store-only"],
                   tmp / "server.log", cwd=REPO, ready="ready")
    else:
        gs = start(["tests.wire_sink", "--connect", ep, "--out", str(store), "--summary"], tmp / "sink.log",
                   cwd=REPO, ready="sink ready")
    edges = []
    cpu0 = {"router": process_cpu(router), "ground": process_cpu(gs)}
    t0 = time.perf_counter()
    for k in range(n):
        out = tmp / f"edge{k}"
        speed = "1" if mode == "rate" else "0"
        how = (["--drain", "--mission", f"drain{n}"] if drain else
               ["--replay", str(replay), "--speed", speed, *(["--no-wait"] if target == "server" else [])])
        edges.append((out, start(edge_cmd(ep, k, n, out, "--timeout", "120", *how), tmp / f"edge{k}.log",
                                 cwd=REPO)))
    try:
        rcs = [p.wait(300) for _, p in edges]
        wall = time.perf_counter() - t0
        cpu = {role: process_cpu(p) - cpu0[role] for role, p in (("router", router), ("ground", gs))}
        if target == "server" and not any(rcs):
            stored = server_tables(store, [ln["keyframes"] for ln in links_of(edges)])
    finally:  # a failed run leaves no router or ground station behind
        for _, p in edges:
            if p.poll() is None:
                stop(p, signal.SIGKILL)
        stop(gs, signal.SIGINT)
        stop(router, signal.SIGINT)
    if any(rcs):
        raise SystemExit(f"edge exit codes {rcs}; see {tmp}")
    links = links_of(edges)
    row = {"drones": n, "wall_s": wall, "kf_per_s": [ln["keyframes_per_s"] for ln in links],
           "keyframes": [ln["keyframes"] for ln in links], "kf_bytes": float(np.mean([ln["keyframe_bytes_mean"]
                                                                                   for ln in links])),
           "ack_p50": float(np.mean([ln["ack_latency_ms_p50"] for ln in links])),
           "ack_p95": float(max(ln["ack_latency_ms_p95"] for ln in links)),
           "cpu_s": {"edges": sum(ln["cpu_s"] for ln in links),
                     "edges_after_start": sum(ln["cpu_s_link"] for ln in links), **cpu}}
    if target == "server":  # the store's own tables: the drone's publish time beside the server's store time
        row.update(stored)
    if target == "sink":  # keyframes/s from the first keyframe published to the last one stored, per drone
        lat, fb, kb, kf_times = [], [], [], []
        for k in range(n):
            folder = store / "bench" / f"d{k}" / f"n{n}"
            kf_times.append([])
            for f in folder.glob("*.jsonl"):
                for line in f.read_text().splitlines():
                    x = json.loads(line)
                    if x["t_pub"] is not None:
                        lat.append(1e3 * (x["t_recv"] - x["t_pub"]))
                    if f.stem == "keyframe":
                        kb.append(x["bytes"])
                        kf_times[-1].append((x["t_pub"], x["t_recv"]))
                    elif f.stem == "features":
                        fb.append(x["bytes"])
        row.update(stored_figures(lat, kf_times), kf_feat_bytes=float(np.mean(kb) + np.mean(fb)),
                   kf_bytes=float(np.mean(kb)))
    return row


def process_cpu(proc) -> float:  # noqa: ANN001 - a subprocess.Popen
    """CPU seconds (user + system, every thread, children included) the process has used so far."""
    t = psutil.Process(proc.pid).cpu_times()
    return t.user + t.system + t.children_user + t.children_system


def stored_figures(lat_ms: list[float], kf_times: list[list[tuple[float, float]]]) -> dict:
    """Publish-to-stored p50/p95 over every message (``lat_ms``) and, per drone, keyframes/s from its first
    keyframe published to its last one stored (``kf_times``: (published, stored) per keyframe)."""
    return {"stored_p50": float(np.percentile(lat_ms, 50)), "stored_p95": float(np.percentile(lat_ms, 95)),
            "n_messages": len(lat_ms), "keyframes": [len(kf) for kf in kf_times],
            "kf_per_s": [len(kf) / (max(r for _, r in kf) - min(p for p, _ in kf)) for kf in kf_times]}


def links_of(edges: list) -> list[dict]:
    return [json.loads((out / "link.json").read_text()) for out, _ in edges]


def server_tables(store: Path, expected: list[int], timeout: float = 30.0) -> dict:
    """Latency and rate from ``exploregs server``'s Parquet tables (``published``: the drone's publish time,
    ``received``: when the server stored it; one clock on loopback), once each drone's ``expected`` keyframes (its
    ``link.json`` count) are in them."""
    import pyarrow.parquet as pq

    n = len(expected)
    deadline = time.monotonic() + timeout
    while True:
        tabs = {}
        for k in range(n):
            folder = store / "bench" / f"d{k}" / f"n{n}" / "tables"
            tabs[k] = {f.stem: pq.read_table(f).to_pylist() for f in folder.glob("*.parquet")} \
                if folder.is_dir() else {}
        if all(len(tabs[k].get("keyframes", [])) == e for k, e in enumerate(expected)):
            break
        if time.monotonic() > deadline:
            raise SystemExit(f"the server's tables under {store} did not fill within {timeout} s")
        time.sleep(0.5)
    lat = [1e3 * (r["received"] - r["published"]) for t in tabs.values() for rows in t.values() for r in rows
           if r.get("published") is not None]
    return stored_figures(lat, [[(r["published"], r["received"]) for r in t["keyframes"]
                                 if r.get("published") is not None] for t in tabs.values()])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--drones", default="1,4")
    ap.add_argument("--replay", type=Path, default=DEMO, help="the mission every drone replays (the demo flight)")
    ap.add_argument("--target", choices=("sink", "server"), default="sink")
    ap.add_argument("--modes", default="rate,burst,drain", help="which runs, of " + ", ".join(MODES))
    a = ap.parse_args(argv)
    drones = [int(x) for x in a.drones.split(",")]
    rows = {}
    for mode in a.modes.split(","):
        print("-- " + MODES[mode], flush=True)
        if mode == "store":
            store_alone(a.replay)
            continue
        rows[mode] = [measure(n, a, mode) for n in drones]
        report(rows[mode], a.target)
    if {"rate", "drain"} <= set(rows):  # the targets: capacity from the drained spools, latency at the flight's rate
        cap, lat = rows["drain"][-1], rows["rate"][-1]
        p95 = lat.get("stored_p95", lat["ack_p95"])
        ok = min(cap["kf_per_s"]) >= 20 and p95 <= 50
        print(f"targets with {cap['drones']} drones: capacity {min(cap['kf_per_s']):.1f} keyframes/s per drone "
              f"(>= 20, spools drained at once) and p95 {p95:.1f} ms at the recorded frame rate (<= 50): "
              f"{'met' if ok else 'NOT met'}", flush=True)
    return 0


MODES = {"rate": "at the flight's rate: replay at the recorded frame rate (--speed 1) + online selector + encoding + "
                 "spool + transport (the latency a flying drone sees)",
         "burst": "as fast as the edge goes: replay at --speed 0 + online selector + encoding + spool + transport",
         "drain": "transport alone: each drone's spool filled first, then published at once (--drain)",
         "store": "the server's store alone, in this process: decode, validate and store the flight's messages, "
                  "one group commit per message (fsync each) against groups of 64 (the server's batch)"}


def store_alone(replay: Path, reps: int = 3) -> None:
    """The store's capacity without the link or the other processes: wall and CPU per message, side by side for
    commit groups of 1 and of the server's ``INGEST_BATCH``, alternating (the machine's load changes meanwhile)."""
    from flows.station import INGEST_BATCH
    from server.store import MissionStore
    from shared import wire
    from tests.wire_publisher import build_messages

    enc = []
    for topic, item, rec in build_messages(replay, None):
        key = wire.key_expr("bench", "d0", "m", topic, item)
        enc.append((key, wire.encode(topic, rec, key)))
    per_kf = len(enc) / sum(1 for k, _ in enc if wire.parse_key(k).topic == "keyframe")
    res: dict[int, list[tuple[float, float]]] = {1: [], INGEST_BATCH: []}
    for _ in range(2):
        for batch in res:
            tmp = Path(tempfile.mkdtemp(prefix="exploregs-store-"))
            try:
                store, t0, c0 = MissionStore(tmp), time.perf_counter(), time.process_time()
                for r in range(reps):
                    m = store.get("bench", "d0", f"m{r}")
                    for s in range(0, len(enc), batch):
                        group = []
                        for key, payload in enc[s:s + batch]:
                            k = wire.parse_key(key)
                            group.append(m.add(k.topic, k.id, wire.decode(key, payload), payload, key))
                        store.commit(group)
                n = reps * len(enc)
                res[batch].append(((time.perf_counter() - t0) / n, (time.process_time() - c0) / n))
            finally:
                shutil.rmtree(tmp, ignore_errors=True)
    for batch, rs in res.items():
        wall, cpu = min(w for w, _ in rs), min(c for _, c in rs)
        print(f"store, groups of {batch}: {1 / wall:.0f} messages/s wall, {1e3 * cpu:.2f} ms CPU a message "
              f"(best of {len(rs)}); {per_kf:.1f} messages a keyframe in this flight: at most "
              f"{1 / wall / per_kf:.1f} keyframes/s in all", flush=True)
    ratio = min(w for w, _ in res[1]) / min(w for w, _ in res[INGEST_BATCH])
    print(f"ratio groups of {INGEST_BATCH} / 1: {ratio:.2f}x messages/s", flush=True)


def measure(n: int, a: argparse.Namespace, mode: str) -> dict:
    tmp = Path(tempfile.mkdtemp(prefix=f"exploregs-transport-{n}-"))
    try:
        r = run(n, a.replay, a.target, tmp, mode)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    report_row(r, a.target)
    return r


def report_row(r: dict, target: str) -> None:
    n = r["drones"]
    lat = (f"publish-to-stored p50 {r['stored_p50']:.1f} ms p95 {r['stored_p95']:.1f} ms "
           f"({r['n_messages']} messages); " if "stored_p50" in r else "")
    print(f"{n} drone(s) -> {target}: keyframes/s per drone min {min(r['kf_per_s']):.1f} mean "
          f"{np.mean(r['kf_per_s']):.1f} ({r['keyframes'][0]} keyframes each), {r['kf_bytes'] / 1024:.1f} KiB "
          f"per keyframe" + (f" ({r['kf_feat_bytes'] / 1024:.1f} KiB with its features)" if "kf_feat_bytes" in r
                             else "") + f"; {lat}publish-to-acknowledged p50 {r['ack_p50']:.1f} ms p95 "
          f"{r['ack_p95']:.1f} ms; wall {r['wall_s']:.1f} s", flush=True)
    kf = sum(r["keyframes"])
    c = r["cpu_s"]
    total, ncpu = c["edges"] + c["router"] + c["ground"], os.cpu_count() or 1
    running = total - c["edges"] + c["edges_after_start"]  # the edges' start-up left out
    print(f"  CPU per keyframe (all {kf} keyframes; the edges' messages per keyframe included): edges "
          f"{1e3 * c['edges'] / kf:.1f} ms ({1e3 * c['edges_after_start'] / kf:.1f} of it after start-up), "
          f"router {1e3 * c['router'] / kf:.1f} ms, {target} {1e3 * c['ground'] / kf:.1f} ms; total "
          f"{1e3 * total / kf:.1f} ms, {1e3 * running / kf:.1f} without the edges' start-up: {ncpu} cores carry "
          f"at most {ncpu * kf / total / n:.1f} keyframes/s per drone, {ncpu * kf / running / n:.1f} with edges "
          f"already running", flush=True)




def report(rows: list[dict], target: str) -> None:
    if len(rows) >= 2:
        a1, an = rows[0], rows[-1]
        print(f"ratio {an['drones']} drones / {a1['drones']}: keyframes/s per drone "
              f"{np.mean(an['kf_per_s']) / np.mean(a1['kf_per_s']):.2f}x, p95 "
              + (f"{an['stored_p95'] / a1['stored_p95']:.2f}x" if "stored_p95" in an else
                 f"{an['ack_p95'] / a1['ack_p95']:.2f}x"))
    last = rows[-1]
    p95 = last.get("stored_p95", last["ack_p95"])
    ok = min(last["kf_per_s"]) >= 20 and p95 <= 50
    print(f"targets (>= 20 keyframes/s per drone, p95 <= 50 ms) with {last['drones']} drones: "
          f"{'met' if ok else 'NOT met'}")


if __name__ == "__main__":
    sys.exit(main())
