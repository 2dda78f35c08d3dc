"""Faults with real processes on loopback: the router stopped mid-mission and started again (every message up to
the mission's last seq stored exactly once), and a whole mission over the secure router (mutual TLS, access
control) with the real edge agent and server, including a drone that claims another drone's name.

The router is ``exploregs router``; the store is ``exploregs server`` in the secure mission and the storing
subscriber ``tests/wire_sink.py`` in the router restart (it answers the ``stored`` acknowledgement and publishes
a summary once a mission is complete, so the edge can wait for it without a reconstruction). The edge killed
mid-mission (its spool replayed on the next start) is
``tests/test_edge_agent.py::test_spool_survives_kill_9_and_is_replayed``; the server killed mid-mission is
``tests/test_station.py::test_server_restarted_mid_mission_stores_every_message_once``.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from shared import wire
from shared.fleet_acl import write_router_config
from tests.procs import REPO, WAREHOUSE, env, free_port, start, stop
from tests.test_security import make_certs, read

DEMO = WAREHOUSE
ENV = env()


def stored(store: Path, fleet: str, drone: str, mission: str) -> dict[str, list[dict]]:
    folder = store / fleet / drone / mission
    out = {}
    for t in wire.EDGE_TOPICS:
        path = folder / f"{t}.jsonl"
        out[t] = [json.loads(x) for x in path.read_text().splitlines()] if path.is_file() else []
    return out


def check_complete(got: dict[str, list[dict]]) -> dict:
    """Every seq up to the finished status's last_seq stored exactly once (the status itself comes after it),
    every keyframe once."""
    status = [x for x in got["status"] if x["state"] == "finished"]
    assert status, "no finished status stored"
    last = status[-1]["last_seq"]
    seqs = [x["seq"] for t in got for x in got[t]]
    assert len(seqs) == len(set(seqs)), "a message was stored twice"
    assert set(range(last + 1)) <= set(seqs), f"missing seqs {sorted(set(range(last + 1)) - set(seqs))[:20]}"
    assert set(seqs) - set(range(last + 1)) == {x["seq"] for x in status}
    keys = [x["key"] for x in got["keyframe"]]
    assert keys and len(keys) == len(set(keys))
    return {"last_seq": last, "keyframes": len(keys)}


def edge_args(connect: str, out: Path, fleet: str, drone: str, mission: str, *extra: str) -> list[str]:
    return ["exploregs", "edge", "--connect", connect, "--fleet", fleet, "--drone", drone, "--mission", mission,
            "--replay", str(DEMO), "--out", str(out), "--quiet", *extra]


def _router_restart(tmp_path: Path, outage_s: float) -> None:
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    router_cmd = ["exploregs", "router", "--listen", endpoint]
    router = start(router_cmd, tmp_path / "router.log", ready="router ready")
    sink = start(["tests.wire_sink", "--connect", endpoint, "--out", str(tmp_path / "store"), "--summary"],
                 tmp_path / "sink.log", ready="sink ready")
    edge = start(edge_args(endpoint, tmp_path / "edge", "f1", "d1", "m1", "--speed", "2", "--timeout", "120"),
                 tmp_path / "edge.log")
    try:
        deadline = time.monotonic() + 90
        while len(stored(tmp_path / "store", "f1", "d1", "m1")["keyframe"]) < 3:
            assert time.monotonic() < deadline and edge.poll() is None, (tmp_path / "edge.log").read_text()[-3000:]
            time.sleep(0.1)
        stop(router, signal.SIGKILL)  # mid-mission: the link to the ground station is gone
        before = len(stored(tmp_path / "store", "f1", "d1", "m1")["keyframe"])
        time.sleep(outage_s)
        assert edge.poll() is None, "the edge gave up while the router was down"
        router = start(router_cmd, tmp_path / "router2.log", ready="router ready")  # its own log: a fresh line
        rc = edge.wait(240)
    finally:
        for p in (edge, sink, router):
            stop(p, signal.SIGKILL)
    assert rc == 0, (tmp_path / "edge.log").read_text()[-3000:]
    got = stored(tmp_path / "store", "f1", "d1", "m1")
    done = check_complete(got)
    assert done["keyframes"] > before  # keyframes flown while the router was down arrived afterwards
    link = json.loads((tmp_path / "edge" / "link.json").read_text())
    assert link["in_spool"] == 0


def test_router_restart_mid_mission_stores_every_message_once(tmp_path):
    _router_restart(tmp_path, outage_s=4.0)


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

    router = start(["exploregs", "router", "--config", str(cfg)], tmp_path / "router.log",
                   {"RUST_LOG": "warn,zenoh::net::routing::interceptor::access_control=trace"}, ready="router ready")
    store = tmp_path / "store"
    server = start(["exploregs", "server", "--connect", endpoint, *tls(certs.server), "--store", str(store),
                    "--server-id", "s1", "--engine", "local", "--no-in-flight", "--train.iterations", "5",
                    "--align.max-size", "64", "--train.max-size", "64"], tmp_path / "server.log", ready="server ready")
    try:
        runs = {}
        for name, drone, ident, mission in (("good", "drone1", certs.drones["drone1"], "m1"),
                                            ("spoof", "drone1", certs.drones["drone2"], "m2")):
            runs[name] = subprocess.run([sys.executable, "-m", *edge_args(endpoint, tmp_path / name, "fleet1", drone,
                                                                          mission, "--speed", "0", "--no-wait",
                                                                          *tls(ident))],
                                        cwd=REPO, env=ENV, capture_output=True, text=True, timeout=180)
    finally:
        stop(server, signal.SIGKILL)  # its reconstruction of m1 is not this test's business
        stop(router, signal.SIGKILL)
    good = json.loads((tmp_path / "good" / "link.json").read_text())
    assert runs["good"].returncode == 0, runs["good"].stderr[-3000:]
    assert good["published"] > 100 and good["acknowledged"] == good["published"] and good["in_spool"] == 0, good
    journal = store / "fleet1" / "drone1" / "m1" / ".wire"
    assert len(list((journal / "keyframe").glob("*.arrow"))) == good["keyframes"] > 0  # each keyframe stored once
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
