"""The edge agent as real processes on loopback (free ports, scouting off): a router, a storing subscriber
(tests/wire_sink.py) and ``exploregs edge`` replaying a recorded mission; the spool surviving kill -9; the agent
never loading torch or the server."""

from __future__ import annotations

import json
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

from edge.config import AgentConfig
from shared.config import read_config
from tests.procs import REPO, WAREHOUSE, env, start, stop

DEMO = WAREHOUSE
ENV = env()


def lines(folder: Path, topic: str) -> list[dict]:
    path = folder / f"{topic}.jsonl"
    return [json.loads(x) for x in path.read_text().splitlines()] if path.is_file() else []


def edge(endpoint: str, out: Path, *extra: str) -> list[str]:
    return ["exploregs", "edge", "--connect", endpoint, "--fleet", "f1", "--drone", "d1", "--out", str(out),
            "--quiet", *extra]


def test_agent_never_loads_torch_or_the_server():
    code = ("import sys, edge.agent, edge.spool, edge.replay, edge.sim.flight, exploregs.edge_cli; "
            "bad = sorted({m.split('.')[0] for m in sys.modules} & {'torch', 'server', 'flows', 'prefect'}); "
            "print(','.join(bad))")
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"edge agent imported {out.stdout.strip()}"


def test_replayed_mission_streams_through_the_router(router, tmp_path):
    sink = start(["tests.wire_sink", "--connect", router, "--out", str(tmp_path / "store"), "--summary"],
                 tmp_path / "sink.log", ready="sink ready")
    try:
        r = subprocess.run([sys.executable, "-m", *edge(router, tmp_path / "edge", "--replay", str(DEMO), "--speed",
                                                        "0", "--mission", "m1", "--timeout", "60")],
                           cwd=REPO, env=ENV, capture_output=True, text=True, timeout=120)
    finally:
        stop(sink, signal.SIGINT)
    assert r.returncode == 0, r.stderr[-3000:]
    got = tmp_path / "store" / "f1" / "d1" / "m1"
    kf, fr = lines(got, "keyframe"), lines(got, "frame")
    n = len(json.loads((DEMO / "transforms.json").read_text())["frames"])
    idx = sorted(int(x["key"].rsplit("/", 1)[1]) for x in kf + fr)
    assert idx == list(range(n))  # every frame once, as a keyframe or an attached frame
    assert len(kf) >= 10 and {int(x["key"].rsplit("/", 1)[1]) for x in lines(got, "features")} == \
        {int(x["key"].rsplit("/", 1)[1]) for x in kf}
    assert len(lines(got, "telemetry")) == n and lines(got, "pairs")
    states = [x["state"] for x in lines(got, "status")]
    assert states == ["started", "flying", "landed", "finished"]
    seqs = sorted(x["seq"] for t in ("keyframe", "frame", "features", "pairs", "telemetry", "status")
                  for x in lines(got, t))
    assert seqs == list(range(len(seqs)))  # one seq per message, monotonic across topics, none missing
    assert lines(got, "status")[-1]["last_seq"] == seqs[-1] - 1
    assert json.loads((tmp_path / "edge" / "summary.json").read_text())["mission"] == "m1"
    log = (tmp_path / "edge" / "edge.log").read_text()
    assert "server: summary" in log and "landed: 49 frames" in log
    cfg = read_config(tmp_path / "edge", AgentConfig)  # the agent's settings, as the flags made them
    assert (cfg.replay, cfg.speed, cfg.mission, cfg.connect, cfg.quiet, cfg.wait) == (DEMO, 0.0, "m1", [router], True,
                                                                                    True)
    db = sqlite3.connect(tmp_path / "edge" / "spool" / "spool.sqlite")
    assert db.execute("SELECT COUNT(*) FROM messages").fetchone()[0] == 0  # all acknowledged, all dropped
    link = json.loads((tmp_path / "edge" / "link.json").read_text())
    assert link["ack_pushes"] > 0 and link["acknowledged"] == link["published"], link


def test_without_pushed_acknowledgements_the_query_acknowledges_everything(router, tmp_path):
    """A ground station that pushes no ``stored`` record (only answers the queryable): the edge asks after
    ``--ack-interval`` s without an acknowledgement, and every message is still acknowledged."""
    sink = start(["tests.wire_sink", "--connect", router, "--out", str(tmp_path / "store"), "--no-push"],
                 tmp_path / "sink.log", ready="sink ready")
    try:
        r = subprocess.run([sys.executable, "-m", *edge(router, tmp_path / "edge", "--replay", str(DEMO), "--speed",
                                                        "0", "--mission", "m1", "--no-wait", "--timeout", "60",
                                                        "--ack-interval", "0.2")],
                           cwd=REPO, env=ENV, capture_output=True, text=True, timeout=120)
    finally:
        stop(sink, signal.SIGINT)
    assert r.returncode == 0, r.stderr[-3000:]
    link = json.loads((tmp_path / "edge" / "link.json").read_text())
    assert link["ack_pushes"] == 0 and link["ack_replies"] > 0, link
    assert link["acknowledged"] == link["published"] and link["in_spool"] == 0, link


def test_timeout_says_what_is_missing(router, tmp_path):
    r = subprocess.run([sys.executable, "-m", *edge(router, tmp_path / "edge", "--replay", str(DEMO), "--speed", "0",
                                                    "--timeout", "1")],
                       cwd=REPO, env=ENV, capture_output=True, text=True, timeout=120)
    assert r.returncode == 3
    assert "no summary or splat from the server" in r.stderr and "server never seen" in r.stderr


def test_spool_survives_kill_9_and_is_replayed(router, tmp_path):
    spool = tmp_path / "spool"
    # no server yet: nothing is acknowledged, everything stays in the spool
    p = start(edge(router, tmp_path / "e1", "--replay", str(DEMO), "--speed", "8", "--mission", "m1",
                   "--spool", str(spool)), tmp_path / "e1.log")
    db_path = spool / "spool.sqlite"
    deadline = time.monotonic() + 60
    n = 0
    while time.monotonic() < deadline and n < 40:
        time.sleep(0.2)
        if db_path.is_file():
            try:
                n = sqlite3.connect(db_path).execute("SELECT COUNT(*) FROM messages").fetchone()[0]
            except sqlite3.OperationalError:
                pass
    p.send_signal(signal.SIGKILL)
    p.wait()
    assert n >= 40, (tmp_path / "e1.log").read_text()[-2000:]
    left = {r[0] for r in sqlite3.connect(db_path).execute("SELECT seq FROM messages WHERE mission = 'm1'")}
    assert len(left) >= 40
    sink = start(["tests.wire_sink", "--connect", router, "--out", str(tmp_path / "store"), "--summary"],
                 tmp_path / "sink.log", ready="sink ready")
    try:
        r = subprocess.run([sys.executable, "-m", *edge(router, tmp_path / "e2", "--replay", str(DEMO), "--speed",
                                                        "0", "--mission", "m2", "--spool", str(spool), "--timeout",
                                                        "60")],
                           cwd=REPO, env=ENV, capture_output=True, text=True, timeout=120)
    finally:
        stop(sink, signal.SIGINT)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "replaying" in r.stderr and "m1" in r.stderr
    got = tmp_path / "store" / "f1" / "d1" / "m1"
    stored = [x["seq"] for t in ("keyframe", "frame", "features", "pairs", "telemetry", "status")
              for x in lines(got, t)]
    assert set(stored) == left and len(stored) == len(left)  # everything the spool held, each stored once
    db = sqlite3.connect(db_path)
    assert db.execute("SELECT COUNT(*) FROM messages").fetchone()[0] == 0


def test_local_gives_the_outputs_of_run(tmp_path):
    """``edge --local`` (no router, no server) writes what ``exploregs run`` writes on the same mission."""
    from tests.contract import check_contract
    from tests.synthetic import make_plane_dataset

    plane = make_plane_dataset(tmp_path / "plane", n=9, width=64, height=48)
    opts = ["--select.strategy", "swin-2", "--align.backend", "depth", "--train.iterations", "20",
            "--train.test-every", "4"]  # the flags of `exploregs run` (the same generated options)
    r = subprocess.run([sys.executable, "-m", "exploregs", "edge", "--local", "--replay", str(plane), "--speed", "0",
                        "--out", str(tmp_path / "local"), "--quiet", *opts],
                       cwd=REPO, env=ENV, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "no router, no server" in (tmp_path / "local" / "edge.log").read_text()
    check_contract("run", tmp_path / "local")
    r = subprocess.run([sys.executable, "-m", "exploregs", "run", str(plane), "--out", str(tmp_path / "run"),
                        "--align.poses", "prior", "--engine", "local", *opts],
                       cwd=REPO, env=ENV, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]

    def files(d: Path) -> set[str]:
        return {str(p.relative_to(d)) for p in d.rglob("*") if p.is_file() and ".cache" not in p.parts}

    assert files(tmp_path / "run") <= files(tmp_path / "local")
    assert files(tmp_path / "local") - files(tmp_path / "run") == {"edge.log"}
    a = json.loads((tmp_path / "local" / "summary.json").read_text())
    b = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert a["n_images"] == b["n_images"] == 9 and a["poses"] == b["poses"] == "prior"


def test_a_full_spool_drops_by_its_policy_and_says_so(router, tmp_path):
    """A router and no server (nothing is acknowledged) and a 2 MiB spool cap under the flight's 3.2 MB: the
    oldest telemetry goes first, then frames, keyframes last; the edge log warns, link.json and the finished
    status count what was dropped, and the spool stays under its cap."""
    out = tmp_path / "edge"
    r = subprocess.run([sys.executable, *edge(router, out, "--replay", str(DEMO), "--speed", "0", "--no-wait",
                                              "--timeout", "5", "--spool-max-mb", "2")],
                       cwd=REPO, env=ENV, capture_output=True, text=True, timeout=180)
    assert r.returncode == 3, r.stderr[-3000:]  # nothing acknowledged within --timeout: the spool keeps it
    log = (out / "edge.log").read_text()
    assert "--no-wait: timeout after 5 s" in log and "server never seen" in log
    assert f"spool full ({2 << 20} bytes): dropped the oldest" in log and "keyframes last" in log
    link = json.loads((out / "link.json").read_text())
    dropped = link["dropped_by_full_spool"]
    assert dropped.get("telemetry", 0) > 0 and "keyframe" not in dropped, dropped
    db = sqlite3.connect(str(out / "spool" / "spool.sqlite"))
    kept = dict(db.execute("SELECT topic, COUNT(*) FROM messages GROUP BY topic").fetchall())
    size = db.execute("SELECT SUM(size) FROM messages").fetchone()[0]
    finished = [bytes(p) for (p,) in db.execute("SELECT payload FROM messages WHERE topic = 'status'")]
    db.close()
    import re

    from shared import wire

    n_keyframes = int(re.search(r"landed: \d+ frames, (\d+) keyframes", log).group(1))
    assert size <= 2 << 20 and kept["keyframe"] == n_keyframes > 0, (size, kept)  # every keyframe kept
    if dropped.get("frame"):  # frames went only once no telemetry was left
        assert "telemetry" not in kept, kept

    states = {wire.decode("status", p)["state"]: wire.decode("status", p)["message"] for p in finished}
    n = sum(dropped.values())
    assert states["finished"] == f"{n} messages dropped by the full spool", states
