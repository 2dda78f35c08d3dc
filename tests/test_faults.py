"""Faults with real processes on loopback: the router stopped mid-mission and started again (every message up to
the mission's last seq stored exactly once), and a whole mission over the secure router (mutual TLS, access
control) with the real edge agent and server, including a drone that claims another drone's name.

The router is ``exploregs router``, the store ``exploregs server`` (``--store-only`` in the router restart: no
reconstruction), and what is stored is read from the store's Parquet tables and journal. The edge killed
mid-mission (its spool replayed on the next start) is
``tests/test_edge_agent.py::test_spool_survives_kill_9_and_is_replayed``; the server killed mid-mission is
``tests/test_station.py::test_server_restarted_mid_mission_stores_every_message_once``.

The server killed mid-flow (SIGKILL while the mission's Prefect flow trains) resumes from the tasks' persisted
results, read from Prefect's own task-run records; duplicated, reordered and late messages and drones whose
clocks are 5 minutes off are published at the real server (``tests/wire_publisher.py``) and stored once each,
in index order.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from flows.config import StationConfig
from shared import wire
from shared.config import read_config
from shared.fleet_acl import write_router_config
from tests.procs import REPO, WAREHOUSE, env, free_port, start, stop
from tests.test_security import make_certs, read

DEMO = WAREHOUSE
ENV = env()


def stored_tables(store: Path, fleet: str, drone: str, mission: str) -> dict[str, list[dict]]:
    """The mission's Parquet tables in the store of ``exploregs server`` (``{}`` for a table not written yet)."""
    import pyarrow.parquet as pq

    folder = store / fleet / drone / mission / "tables"
    return {t: pq.read_table(folder / f"{t}.parquet").to_pylist() if (folder / f"{t}.parquet").is_file() else []
            for t in ("keyframes", "frames", "features", "pairs", "telemetry", "status")}


def journal_count(store: Path, fleet: str, drone: str, mission: str, topic: str) -> int:
    return len(list((store / fleet / drone / mission / ".wire" / topic).glob("*.arrow")))


def check_complete(got: dict[str, list[dict]]) -> dict:
    """From the store's tables: every seq up to the finished status's last_seq stored (the status itself comes
    after it), each message once, every keyframe once."""
    status = [x for x in got["status"] if x["state"] == "finished"]
    assert status, "no finished status stored"
    last = status[-1]["last_seq"]
    per_message = [x["seq"] for t in ("keyframes", "frames", "features", "telemetry", "status") for x in got[t]]
    pair_seqs = {x["seq"] for x in got["pairs"]}  # one row a pair, one seq a message
    seqs = per_message + sorted(pair_seqs)
    assert len(seqs) == len(set(seqs)), "a message was stored twice"
    assert set(range(last + 1)) <= set(seqs), f"missing seqs {sorted(set(range(last + 1)) - set(seqs))[:20]}"
    assert set(seqs) - set(range(last + 1)) == {x["seq"] for x in status}
    index = [x["index"] for x in got["keyframes"]]
    assert index and index == sorted(set(index)), "keyframes not once each, in index order"
    return {"last_seq": last, "keyframes": len(index)}


TINY_RUN = ("--train.iterations", "5", "--align.max-size", "96", "--train.max-size", "96")


def edge_args(connect: str, out: Path, fleet: str, drone: str, mission: str, *extra: str,
              replay: Path = DEMO) -> list[str]:
    return ["exploregs", "edge", "--connect", connect, "--fleet", fleet, "--drone", drone, "--mission", mission,
            "--replay", str(replay), "--out", str(out), "--quiet", *extra]


def _router_restart(tmp_path: Path, outage_s: float, flight: Path = DEMO, speed: str = "2") -> None:
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    router_cmd = ["exploregs", "router", "--listen", endpoint]
    router = start(router_cmd, tmp_path / "router.log", ready="router ready")
    store = tmp_path / "store"
    server = start(["exploregs", "server", "--connect", endpoint, "--store", str(store), "--store-only"],
                   tmp_path / "server.log", ready="server ready")
    edge = start(edge_args(endpoint, tmp_path / "edge", "f1", "d1", "m1", "--speed", speed, "--timeout", "300",
                           "--no-wait", replay=flight), tmp_path / "edge.log")
    try:
        deadline = time.monotonic() + 90
        while journal_count(store, "f1", "d1", "m1", "keyframe") < 3:
            assert time.monotonic() < deadline and edge.poll() is None, (tmp_path / "edge.log").read_text()[-3000:]
            time.sleep(0.1)
        stop(router, signal.SIGKILL)  # mid-mission: the link to the ground station is gone
        before = journal_count(store, "f1", "d1", "m1", "keyframe")
        time.sleep(outage_s)
        assert edge.poll() is None, "the edge gave up while the router was down"
        router = start(router_cmd, tmp_path / "router2.log", ready="router ready")  # its own log: a fresh line
        rc = edge.wait(360)
        deadline = time.monotonic() + 30  # the tables are rewritten once the finished status is stored
        while not any(x["state"] == "finished" for x in stored_tables(store, "f1", "d1", "m1")["status"]):
            assert time.monotonic() < deadline, (tmp_path / "server.log").read_text()[-3000:]
            time.sleep(0.2)
    finally:
        for p in (edge, server, router):
            stop(p, signal.SIGKILL)
    assert rc == 0, (tmp_path / "edge.log").read_text()[-3000:]
    done = check_complete(stored_tables(store, "f1", "d1", "m1"))
    station = read_config(store, StationConfig)  # the server's settings, as its flags made them
    assert station.store_only and station.store == str(store) and station.connect == [endpoint]
    link = json.loads((tmp_path / "edge" / "link.json").read_text())
    assert link["in_spool"] == 0 and link["acknowledged"] == link["published"], link
    assert done["keyframes"] == link["keyframes"] > before  # keyframes flown while the router was down came later
    assert journal_count(store, "f1", "d1", "m1", "keyframe") == done["keyframes"]
    assert sum(journal_count(store, "f1", "d1", "m1", t) for t in wire.EDGE_TOPICS) == link["published"]


def test_router_restart_mid_mission_stores_every_message_once(tmp_path):
    from tests.procs import short_flight

    # 24 frames at their recorded rate (12 s): the router goes down after the third keyframe is stored
    _router_restart(tmp_path, outage_s=4.0, flight=short_flight(tmp_path / "flight", 24), speed="1")


@pytest.mark.slow
def test_router_down_30_s_mid_mission_stores_every_message_once(tmp_path):
    _router_restart(tmp_path, outage_s=30.0)


def test_a_mission_over_the_secure_router(tmp_path):
    """The product's router with the secure config, server and edge each with its certificate: the whole replayed
    mission is acknowledged and stored under the access control. drone2's certificate claiming drone1's name gets
    nothing through: nothing is stored for its mission and nothing of it is acknowledged."""
    certs = make_certs.make_fleet(tmp_path / "certs", "fleet1", ["drone1", "drone2"])
    port = free_port()
    cfg = write_router_config(tmp_path / "router.json5", "fleet1", ["drone1", "drone2"], certs.server.cn,
                              [f"tls/127.0.0.1:{port}"], certs.ca_cert, certs.router.cert, certs.router.key)
    endpoint = f"tls/localhost:{port}"

    def tls(ident: make_certs.Identity) -> list[str]:
        return ["--tls-root-ca", str(certs.ca_cert), "--tls-cert", str(ident.cert), "--tls-key", str(ident.key)]

    router = start(["exploregs", "router", "--zenoh-config", str(cfg)], tmp_path / "router.log",
                   {"RUST_LOG": "warn,zenoh::net::routing::interceptor::access_control=trace"}, ready="router ready")
    store = tmp_path / "store"
    server = start(["exploregs", "server", "--connect", endpoint, *tls(certs.server), "--store", str(store),
                    "--server-id", "s1", "--engine", "local", "--no-in-flight", "--train.iterations", "5",
                    "--align.max-size", "64", "--train.max-size", "64"], tmp_path / "server.log", ready="server ready")
    try:
        runs = {}
        for name, drone, ident, mission, wait in (("good", "drone1", certs.drones["drone1"], "m1", "120"),
                                                  ("spoof", "drone1", certs.drones["drone2"], "m2", "15")):
            runs[name] = subprocess.run([sys.executable, "-m", *edge_args(endpoint, tmp_path / name, "fleet1", drone,
                                                                          mission, "--speed", "0", "--no-wait",
                                                                          "--timeout", wait, *tls(ident))],
                                        cwd=REPO, env=ENV, capture_output=True, text=True, timeout=180)
    finally:
        stop(server, signal.SIGKILL)  # its reconstruction of m1 is not this test's business
        stop(router, signal.SIGKILL)
    good = json.loads((tmp_path / "good" / "link.json").read_text())
    assert runs["good"].returncode == 0, runs["good"].stderr[-3000:]
    assert good["published"] > 100 and good["acknowledged"] == good["published"] and good["in_spool"] == 0, good
    assert good["ack_pushes"] > 0, good  # the server's pushed acknowledgements pass the access control
    journal = store / "fleet1" / "drone1" / "m1" / ".wire"
    assert len(list((journal / "keyframe").glob("*.arrow"))) == good["keyframes"] > 0  # each keyframe stored once
    assert runs["spoof"].returncode == 3, runs["spoof"].stderr[-3000:]  # nothing acknowledged within --timeout
    spoof = json.loads((tmp_path / "spoof" / "link.json").read_text())
    assert spoof["published"] > 100 and spoof.get("acknowledged", 0) == 0 and spoof["in_spool"] == spoof["published"]
    assert not (store / "fleet1" / "drone1" / "m2").exists()
    log = read(tmp_path / "router.log")
    assert any("CertCommonName(fleet1-drone2)" in ln and "unauthorized to Put (ingress) on exploregs/fleet1/drone1/m2/"
               in ln for ln in log.splitlines())
    # the server's subscriptions and queryable were all accepted (the ACL also logs its verdicts on the bare prefix
    # "exploregs" when it caches them: not a declaration)
    refused = [ln for ln in log.splitlines() if "CertCommonName(exploregs-server)" in ln and "unauthorized" in ln
               and "(ingress)" in ln and ("Subscriber" in ln or "Queryable" in ln) and not ln.endswith(" exploregs")]
    assert not refused, refused[:3]


# ---------------------------------------------------------------------------- the server killed mid-flow

RESUME_FLOW = "exploregs-reconstruct"


def flow_task_runs(home: Path) -> list[dict[str, list[str]]]:
    """Prefect's own records of the server's mission flow runs (the database of the ephemeral API the server runs
    with ``PREFECT_HOME`` ``home``), oldest run first: ``{task name: [state names]}`` per flow run."""
    import sqlite3

    db = home / "prefect.db"
    if not db.is_file():
        return []
    try:
        con = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=5)
        try:
            runs = [r[0] for r in con.execute(
                "SELECT fr.id FROM flow_run fr JOIN flow f ON fr.flow_id = f.id WHERE f.name = ? ORDER BY fr.created",
                (RESUME_FLOW,))]
            out = []
            for rid in runs:
                tasks: dict[str, list[str]] = {}
                for name, state in con.execute("SELECT name, state_name FROM task_run WHERE flow_run_id = ? "
                                               "ORDER BY name", (rid,)):
                    tasks.setdefault(name.rsplit("-", 1)[0], []).append(state)
                out.append(tasks)
            return out
        finally:
            con.close()
    except sqlite3.Error:  # the API is migrating or writing: ask again
        return []


def _wait_runs(home: Path, ok, timeout: float, what: str, log: Path) -> list[dict[str, list[str]]]:
    deadline = time.monotonic() + timeout
    while True:
        runs = flow_task_runs(home)
        if ok(runs):
            return runs
        assert time.monotonic() < deadline, f"{what} within {timeout} s: {runs}\n{log.read_text()[-3000:]}"
        time.sleep(0.3)


def _server_killed_mid_flow(tmp_path: Path, flight: Path, server_args: tuple[str, ...]) -> None:
    """Router, server (Prefect engine) and edge replaying ``flight``; the server is SIGKILLed (its process group,
    the ephemeral Prefect API with it) while the flow trains, then started again on the same store: the edge gets
    its summary, and Prefect's task-run records show that the second flow run took every task the first had
    finished from its persisted result (state Cached) and ran only what had not finished."""
    from tests.procs import Fleet

    home = tmp_path / "prefect-home"  # the server's own (the tests' shared home holds other tests' runs)
    fleet = Fleet(tmp_path, server_args, {"PREFECT_HOME": str(home)})
    out = tmp_path / "edge"
    edge = start(edge_args(fleet.endpoint, out, "f1", "d1", "m1", "--speed", "0", "--timeout", "900",
                                replay=flight), tmp_path / "edge.log")
    try:
        first = _wait_runs(home, lambda r: r and "Running" in r[-1].get("train", []), 600,
                           "the flow's train task never ran", fleet.server_log)[-1]
        stop(fleet.server, signal.SIGKILL)  # mid-flow: nothing flushed, the Prefect API gone with it
        assert not (out / "summary.json").exists() and edge.poll() is None
        fleet.start_server()
        rc = edge.wait(600)
        runs = _wait_runs(home, lambda r: len(r) >= 2 and r[-1].get("evaluate") == ["Completed"], 60,
                          "the resumed flow run's records", fleet.server_log)
    finally:
        stop(edge, signal.SIGKILL)
        fleet.stop()
    assert rc == 0, (tmp_path / "edge.log").read_text()[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["mission"]["complete"] and summary["psnr"] is not None, summary
    assert len(runs) == 2, runs  # the killed run and the resumed one, nothing else
    first, resumed = runs
    done_before = {t for t, states in first.items() if states and all(s == "Completed" for s in states)}
    assert {"select", "align"} <= done_before and "evaluate" not in first, first
    for t in done_before - {"pointmap"}:
        assert resumed[t] == ["Cached"], (t, first, resumed)  # taken from its persisted result, not run again
    assert all(s == "Cached" for s in resumed.get("pointmap", [])), resumed  # (pair files are reused without one)
    assert resumed["train"] == ["Completed"] and resumed["evaluate"] == ["Completed"], resumed
    log = fleet.server_log.read_text()
    assert "f1/d1/m1: finished, no summary sent yet: its reconstruction runs again" in log
    assert log.count("reconstruction starts") == 2


def test_server_killed_mid_flow_resumes_from_persisted_task_results(tmp_path):
    from tests.procs import short_flight

    flight = short_flight(tmp_path / "flight", 10)  # 10 frames, 1 held out; training long enough to be killed in
    _server_killed_mid_flow(tmp_path, flight, ("--no-in-flight", "--train.iterations", "150", "--align.max-size",
                                               "96", "--train.max-size", "96"))


@pytest.mark.slow
def test_server_killed_mid_flow_of_the_whole_flight_resumes(tmp_path):
    _server_killed_mid_flow(tmp_path, DEMO, ("--train.iterations", "200", "--align.max-size", "128",
                                             "--train.max-size", "128"))


# ------------------------------------------------- duplicated, reordered, late messages; a drone's clock off

def _journal_mtime(root: Path, key: str, seq: int) -> float:
    k = wire.parse_key(key)
    return (root / ".wire" / k.topic / f"{k.id if k.id is not None else seq}.arrow").stat().st_mtime


def test_duplicated_reordered_late_and_skewed_messages_are_stored_once_in_order(tmp_path):
    """Four drones at one ``exploregs server``: one puts every message 3 times in a shuffled order, one sends its
    last messages after its ``finished`` status, two have clocks 5 minutes ahead and behind. Every message is
    stored exactly once, keyframes in index order in the dataset and its tables; nothing is dropped for its stamp
    (the drone's stamps are stored as sent, the server's own clock gives ``received``), and the drones'
    publish-to-acknowledged latencies, timed on each drone's own clock, are not shifted by its offset."""
    import pyarrow.parquet as pq

    from shared.datasets import open_dataset
    from shared.pairs import PairSet
    from tests.procs import WAREHOUSE, Fleet

    n = 10
    ps, ds = PairSet.load(WAREHOUSE / "pairs.json"), open_dataset(WAREHOUSE)
    keyframes = [k for k, f in enumerate(ds.frames[:n]) if f.name in set(ps.keyframes)]
    cases = {"dup": ("--duplicate", "3", "--shuffle", "7"), "late": ("--late", "6", "--late-after", "4"),
             "ahead": ("--clock-offset", "300"), "behind": ("--clock-offset", "-300")}
    fleet = Fleet(tmp_path, ("--engine", "local", "--no-in-flight", "--complete-timeout", "300",
                             *TINY_RUN))
    try:
        t0 = time.time()
        pubs = {d: fleet.publisher(tmp_path / d, drone=d, frames=n, extra=("--no-wait", "--timeout", "150", *x))
                for d, x in cases.items()}
        for d, p in pubs.items():
            assert p.wait(timeout=200) == 0, (tmp_path / d / "publisher.log").read_text()[-3000:]
        t1 = time.time()
        got = {d: json.loads((tmp_path / d / "publisher.json").read_text()) for d in cases}
        for d in cases:  # the tables are rewritten once the mission is complete
            path = fleet.store / "f1" / d / "m1" / "tables" / "telemetry.parquet"
            deadline = time.monotonic() + 60
            while not (path.is_file() and pq.read_table(path).num_rows == n):
                assert time.monotonic() < deadline, f"{d}: tables not complete: {fleet.server_log.read_text()[-3000:]}"
                time.sleep(0.3)
        log = fleet.server_log.read_text()
    finally:
        fleet.stop()
    counts = json.loads(fleet.server_log.read_text().split("stopping: ")[-1].splitlines()[0].replace("'", '"'))
    assert counts["stored"] == sum(g["messages"] for g in got.values()), counts  # each message once, none twice
    assert counts["duplicates"] >= 2 * got["dup"]["messages"] and counts["refused"] == 0, counts
    for d, g in got.items():
        root = fleet.store / "f1" / d / "m1"
        assert len(list((root / ".wire").glob("*/*.arrow"))) == g["messages"], d
        tables = {t: pq.read_table(root / "tables" / f"{t}.parquet").to_pylist()
                  for t in ("keyframes", "frames", "telemetry", "status")}
        assert [r["index"] for r in tables["keyframes"]] == keyframes, d  # each keyframe once, in index order
        assert sorted(r["index"] for r in tables["keyframes"] + tables["frames"]) == list(range(n)), d
        names = [f.name for f in open_dataset(root).frames]
        assert names == sorted(names) and len(names) == n, d  # the dataset in flight order, whatever the arrival
        assert len(PairSet.load(root / "pairs.json").keyframes) == len(keyframes), d
        assert f"f1/{d}/m1: complete ({len(keyframes)} keyframes, {n} views)" in log, d
        # time: the drone's stamps as it sent them; arrival by the server's clock; latency on the drone's clock
        rows = tables["keyframes"] + tables["frames"] + tables["telemetry"] + tables["status"]
        assert all(t0 - 1 <= r["received"] <= t1 + 1 for r in rows), d
        assert all(r["stamp"] == g["stamps"][str(r["seq"])] for r in rows), d  # stored as the drone sent them
        skew = np.median([r["stamp"] - r["received"] for r in tables["keyframes"]])
        assert abs(skew - g["clock_offset"]) < 30, (d, skew)
        assert 0 <= g["ack_latency_ms_p50"] <= g["ack_latency_ms_max"] < 30_000, (d, g["ack_latency_ms_max"])
    late = got["late"]
    assert late["late"] and any("/keyframe/" in k or "/frame/" in k for k in late["late"]), late["late"]
    root = fleet.store / "f1" / "late" / "m1"
    t_finished = _journal_mtime(root, "exploregs/f1/late/m1/status", late["finished_seq"])
    assert all(_journal_mtime(root, k, -1) > t_finished for k in late["late"])  # they did arrive after `finished`


# ------------------------------------------------- a settled mission leaves the server's memory, stays exactly-once

def _held(log: Path, after: int) -> str:
    """The server's last memory-trace line (``EXPLOREGS_MEMTRACE``) written after byte ``after`` of its log."""
    lines = [x for x in log.read_text()[after:].splitlines() if x.startswith("[memtrace server]")]
    return lines[-1] if lines else ""


def test_a_settled_mission_leaves_memory_and_its_redeliveries_are_still_dropped(tmp_path):
    """A store-only server with ``--forget-after 1``: once a mission is stored, written and idle for 1 s, its
    worker ends and its state leaves memory. The same mission published again (every message a re-delivery) is
    read back from its journal and every message dropped as a duplicate, no journal file written again; a
    restarted server leaves the settled mission on disk and answers a ``stored`` query for it from the journal
    without keeping it."""
    from shared.transport import open_session
    from tests.procs import Fleet, wait_line

    fleet = Fleet(tmp_path, ("--store-only", "--forget-after", "1"), server_env={"EXPLOREGS_MEMTRACE": "0.3"})
    root = fleet.store / "f1" / "d1" / "m1"
    log = fleet.server_log
    try:
        p = fleet.publisher(tmp_path / "a", frames=6, extra=("--no-wait", "--timeout", "60"))
        assert p.wait(timeout=120) == 0, (tmp_path / "a" / "publisher.log").read_text()[-3000:]
        n = json.loads((tmp_path / "a" / "publisher.json").read_text())["messages"]
        wait_line(log, "f1/d1/m1: settled", fleet.server, 60)
        mark = len(log.read_text())
        deadline = time.monotonic() + 20
        while "0 missions in memory, 0 mission workers" not in _held(log, mark):
            assert time.monotonic() < deadline, log.read_text()[-3000:]
            time.sleep(0.2)
        journal = {f: f.stat().st_mtime_ns for f in root.glob(".wire/*/*.arrow")}
        assert len(journal) == n and json.loads((root / ".settled").read_text()) == {"messages": n}

        p = fleet.publisher(tmp_path / "b", frames=6, extra=("--no-wait", "--timeout", "60"))
        assert p.wait(timeout=120) == 0, (tmp_path / "b" / "publisher.log").read_text()[-3000:]
        wait_line(log, "f1/d1/m1: settled", fleet.server, 60, count=2)
        assert {f: f.stat().st_mtime_ns for f in root.glob(".wire/*/*.arrow")} == journal  # nothing written again

        stop(fleet.server)
        counts = json.loads(log.read_text().split("stopping: ")[-1].splitlines()[0].replace("'", '"'))
        assert counts["stored"] == n and counts["duplicates"] >= n and counts["refused"] == 0, counts
        fleet.start_server()
        text = log.read_text()
        assert "1 settled missions stay on disk" in text and "resumed f1/d1/m1" not in text
        session = open_session("client", [fleet.endpoint])
        try:
            replies = list(session.get(wire.key_expr("f1", "d1", "m1", "stored"), timeout=10.0))
        finally:
            session.close()
        rec = wire.decode("stored", replies[0].ok.payload.to_bytes())
        assert (rec["start"], rec["end"], rec["state"]) == ([0], [n - 1], "finished"), rec
        mark = len(log.read_text())
        deadline = time.monotonic() + 20
        while "0 missions in memory" not in _held(log, mark):  # the answer was read, not kept
            assert time.monotonic() < deadline, log.read_text()[-3000:]
            time.sleep(0.2)
    finally:
        fleet.stop()


def test_router_memory_stays_flat_over_many_drone_sessions(tmp_path):
    """Eight client sessions one after another (a drone's mission each), each putting 120 messages of 60 kB to a
    subscriber through ``exploregs router``: the router's resident memory grows less than 16 MiB over them, and
    it maps none of the senders' shared memory (Zenoh 1.x would, 16 MiB a sender, kept after the sender left:
    ``shared.transport.SHARED_MEMORY``)."""
    import psutil
    import zenoh

    from shared.transport import open_session

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = start(["exploregs", "router", "--listen", endpoint], tmp_path / "router.log", ready="router ready")
    rss = psutil.Process(router.pid).memory_info
    got = []
    sink = open_session("client", [endpoint])
    sub = sink.declare_subscriber("probe/**", lambda s: got.append(len(s.payload.to_bytes())))
    payload = bytes(range(256)) * 235  # 60 kB
    try:
        after: list[float] = []
        for k in range(8):
            s = open_session("client", [endpoint])
            for i in range(120):
                s.put(f"probe/{k}/{i}", payload, congestion_control=zenoh.CongestionControl.BLOCK)
            time.sleep(0.3)
            s.close()
            after.append(rss().rss / 2**20)
        shm = sum("/dev/shm" in line for line in Path(f"/proc/{router.pid}/maps").read_text().splitlines())
    finally:
        sub.undeclare()
        sink.close()
        stop(router)
    assert len(got) >= 0.9 * 8 * 120 and set(got) == {len(payload)}, len(got)
    assert after[-1] - after[0] < 16, f"router RSS after each session, MiB: {[round(x, 1) for x in after]}"
    assert shm <= 1, f"the router maps {shm} shared-memory segments"


def test_soak_memory_verdict_passes_a_plateau_and_fails_a_leak():
    """``benchmarks/soak.py``'s verdict on one life's RSS: a warm-up then a noisy plateau is flat; the same with
    steps of 16 MiB every 48 s (one drone's Zenoh shared-memory pool a mission, the router's old leak) is not, nor
    a slow creep of 2%/min; a life too short is not judged."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("soak", REPO / "benchmarks" / "soak.py")
    soak = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(soak)
    rng = np.random.default_rng(0)
    ts = np.arange(0.0, 240.0)
    plateau = 150 - 60 * np.exp(-ts / 15) + rng.normal(0, 1.5, len(ts))
    flat = soak.life_report(ts, plateau, 60.0)
    assert flat["flat"] is True and abs(flat["growth"]) < 0.03, flat
    steps = plateau + 16 * np.floor(ts / 48)  # +16 MiB every 48 s
    assert soak.life_report(ts, steps, 60.0)["flat"] is False
    creep = plateau * (1 + 0.02 * ts / 60)
    assert soak.life_report(ts, creep, 60.0)["flat"] is False
    assert "flat" not in soak.life_report(ts[:150], plateau[:150], 60.0)


def test_trim_heap_gives_glibc_free_memory_back():
    """Memory freed below a live block stays resident in glibc's heap (what the router's Zenoh threads left) until
    ``shared.memtrace.trim_heap`` returns it, as the router and the server do every ``TRIM_EVERY`` s."""
    import ctypes

    from shared.memtrace import rss_mb, trim_heap

    try:
        libc = ctypes.CDLL("libc.so.6")
        libc.malloc_trim  # noqa: B018 - glibc only
    except (OSError, AttributeError):
        pytest.skip("no glibc")
    libc.malloc.restype = ctypes.c_void_p
    libc.free.argtypes = [ctypes.c_void_p]
    blocks = [libc.malloc(4096) for _ in range(16384)]  # 64 MiB in 4 KiB blocks, under the mmap threshold
    for b in blocks:
        ctypes.memset(b, 1, 4096)
    pin = libc.malloc(4096)  # a live block above them: freeing them cannot shrink the heap's top
    ctypes.memset(pin, 1, 4096)
    for b in blocks:
        libc.free(b)
    before = rss_mb()
    assert trim_heap() is True
    after = rss_mb()
    libc.free(pin)
    assert before - after > 32, (before, after)


ARENA_CHILD = """
import ctypes, sys, threading
from shared.memtrace import arenas, limit_arenas
if sys.argv[1] != "0":
    assert limit_arenas(int(sys.argv[1]))
libc = ctypes.CDLL("libc.so.6")
libc.malloc.restype = ctypes.c_void_p
go = threading.Barrier(8)
def work():
    go.wait()
    for _ in range(200):
        libc.malloc(256)  # each thread's first malloc picks (or makes) its arena
ts = [threading.Thread(target=work) for _ in range(8)]
[t.start() for t in ts]
[t.join() for t in ts]
print(arenas())
"""


def test_limit_arenas_caps_glibc_heaps():
    """Eight threads allocating at once make more than two glibc arenas by default and at most two with
    ``limit_arenas(2)``, as the router starts (Zenoh's threads filled an arena each)."""
    from shared.memtrace import arenas, limit_arenas

    if not arenas():
        pytest.skip("no glibc malloc_info")

    def count(n: int) -> int:
        out = subprocess.run([sys.executable, "-c", ARENA_CHILD, str(n)], capture_output=True, text=True, timeout=60,
                             cwd=Path(__file__).resolve().parents[1], check=True)
        return int(out.stdout.split()[-1])

    assert count(0) > 2
    assert count(2) <= 2
    with pytest.raises(ValueError):
        limit_arenas(0)


ARROW_CHILD = """
import sys, tempfile, threading
from shared.memtrace import rss_mb, steady_heap, trim_heap
if sys.argv[1] == "steady":
    steady_heap()
import pyarrow as pa, pyarrow.parquet as pq
rows = [{"seq": i, "name": f"{i:06d}.jpg", "pose": [float(j) for j in range(16)]} for i in range(160)]
folder = tempfile.mkdtemp()
def work(k, done):
    for _ in range(10):
        pq.write_table(pa.Table.from_pylist(rows), f"{folder}/{k}.parquet")
    done.wait()  # every thread of a wave alive at once, however loaded the machine
out = []
for wave in range(3):
    done = threading.Barrier(12)
    ts = [threading.Thread(target=work, args=(k, done)) for k in range(12)]
    [t.start() for t in ts]
    [t.join() for t in ts]
    trim_heap()
    out.append(rss_mb())
print(pa.default_memory_pool().backend_name, *out)
"""


def test_arrow_tables_on_many_threads_hold_steady():
    """Missions' threads writing Parquet tables, in waves as missions come and go: with ``steady_heap`` (pyarrow on
    glibc, two arenas) the process's memory after each wave is the same to 3 MiB; on pyarrow's default mimalloc it
    holds tens of MiB more (per-thread heaps), which made the soak's server memory move with its missions."""
    def waves(mode: str) -> tuple[str, list[float]]:
        out = subprocess.run([sys.executable, "-c", ARROW_CHILD, mode], capture_output=True, text=True, timeout=120,
                             cwd=Path(__file__).resolve().parents[1], check=True).stdout.split()
        return out[0], [float(x) for x in out[1:]]

    backend, steady = waves("steady")
    assert backend == "system", backend
    assert max(steady) - min(steady) < 3.0, steady
    backend, default = waves("default")
    if backend != "mimalloc":
        pytest.skip(f"pyarrow's default pool here is {backend}")
    assert min(default) > max(steady) + 20, (default, steady)
