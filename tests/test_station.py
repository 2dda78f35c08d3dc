"""The distributed system as real processes on loopback: router, server and publishers (scouting off)."""

from __future__ import annotations

import json
import signal
import time

import numpy as np
import pyarrow.parquet as pq
import pytest

from shared.datasets import open_dataset
from shared.pairs import PairSet
from tests.procs import WAREHOUSE, Fleet, stop, wait_line

FAST = ("--train.iterations", "20", "--train.iterations-per-view", "0", "--align.max-size", "128",
        "--train.max-size", "128")


def _keyframes_among(n: int) -> int:
    ps = PairSet.load(WAREHOUSE / "pairs.json")
    ds = open_dataset(WAREHOUSE)
    return sum(1 for f in ds.frames[:n] if f.name in set(ps.keyframes))


@pytest.fixture
def fleet_factory(tmp_path):
    made: list[Fleet] = []

    def make(*server_args: str) -> Fleet:
        f = Fleet(tmp_path, server_args)
        made.append(f)
        return f

    yield make
    for f in made:
        f.stop()


def test_a_mission_streams_in_and_its_results_come_back(fleet_factory, tmp_path):
    """Prefect engine; a forged keyframe and garbage bytes are refused by key and reason, the mission goes on."""
    fleet = fleet_factory(*FAST)
    edge = tmp_path / "edge"
    pub = fleet.publisher(edge, frames=10, extra=("--malformed", "--timeout", "240"))
    assert pub.wait(timeout=280) == 0, (edge / "publisher.log").read_text()[-3000:]
    got = json.loads((edge / "publisher.json").read_text())
    summary = json.loads((edge / "summary.json").read_text())
    assert summary["mission"] == {**summary["mission"], "fleet": "f1", "drone": "d1", "mission": "m1",
                                  "complete": True}
    assert np.isfinite(summary["psnr"]) and summary["n_images"] == 10
    splat = (edge / "splat.splat").read_bytes()
    assert len(splat) == 32 * summary["gaussians"] > 0
    assert got["points"] and got["points"][-1]["n"] > 0
    # refusals: named by key and reason, at the server's log and back at the edge
    reasons = {r["key"]: r["reason"] for r in got["refusal"]}
    assert "orthonormal" in reasons["exploregs/f1/d1/m1/keyframe/9000"]
    assert "not an Arrow IPC stream" in reasons["exploregs/f1/d1/m1/pairs/9001"]
    log = fleet.server_log.read_text()
    assert "refused exploregs/f1/d1/m1/keyframe/9000" in log and "refused exploregs/f1/d1/m1/pairs/9001" in log
    # progress at least once a second while the reconstruction ran (the heartbeat thread ticks at 2 Hz; on an
    # overloaded 2-core machine (load ~10) it was seen stalled up to 3.1 s once, hence the percentile)
    work = [p["stamp"] for p in got["progress"] if p["stage"] not in ("waiting", "in flight")]
    gaps = np.diff(work)
    assert len(work) >= 3 and np.percentile(gaps, 95) <= 1.0 and gaps.max() <= 6.0, gaps
    assert {p["stage"] for p in got["progress"]} >= {"train", "eval", "done"}
    assert got["progress"][-1]["stage"] == "done"
    # the store: a dataset any command reads, with the drone's odometry, and the Parquet tables
    root = fleet.store / "f1" / "d1" / "m1"
    ds, ref = open_dataset(root), open_dataset(WAREHOUSE)
    assert len(ds) == 10 and ds.has_depth
    np.testing.assert_allclose(ds.poses(), ref.poses()[:10], atol=1e-9)
    n_kf = _keyframes_among(10)
    assert len(PairSet.load(root / "pairs.json").keyframes) == n_kf
    tables = {t: pq.read_table(root / "tables" / f"{t}.parquet") for t in ("keyframes", "frames", "features",
                                                                         "telemetry", "pairs", "status")}
    assert tables["keyframes"].num_rows == n_kf and tables["frames"].num_rows == 10 - n_kf
    assert tables["telemetry"].num_rows == 10 and tables["features"].num_rows == n_kf
    assert json.loads((root / "mission.json").read_text())["state"] == "finished"
    assert "9000" not in {str(i) for i in tables["keyframes"].column("index").to_pylist()}
    # each message's publish time (the drone's clock, from the attachment) beside its store time (the server's)
    for t in ("keyframes", "frames", "features", "telemetry", "pairs"):
        rows = tables[t].select(["published", "received"]).to_pylist()
        assert all(r["published"] is not None and 0 <= r["received"] - r["published"] < 60 for r in rows), (t, rows)
    ran = json.loads((root / "run" / "summary.json").read_text())["seconds"]
    assert {"select", "pointmaps", "align", "train", "eval"} <= set(ran)
    assert (root / "run" / "report.html").is_file()
    # presence: the publisher left, the server saw it go
    wait_line(fleet.server_log, "drone f1/d1 offline", fleet.server, 15)


def test_training_starts_in_flight_and_the_final_run_continues_it(fleet_factory, tmp_path):
    """The drone holds its ``finished`` until the server has trained in flight: the final train stage starts from
    that model, says so in the summary, and trains only the rest of the schedule."""
    fleet = fleet_factory(*FAST, "--engine", "local", "--points-every", "2", "--train-steps", "5")
    edge = tmp_path / "edge"
    model = fleet.store / "f1" / "d1" / "m1" / "run" / ".cache" / "in_flight.pkl"
    pub = fleet.publisher(edge, frames=10, extra=("--finish-when", str(model), "--timeout", "240"))
    assert pub.wait(timeout=280) == 0, (edge / "publisher.log").read_text()[-3000:]
    summary = json.loads((edge / "summary.json").read_text())
    w = summary["warm_start"]
    assert w is not None and w["from_iterations"] >= 5 and w["kept"] > 0, summary
    train = json.loads((fleet.store / "f1" / "d1" / "m1" / "run" / "train.json").read_text())
    assert train["warm_start"] == w and train["iterations"] == 20 - w["schedule_step"]
    assert w["schedule_step"] == min(w["from_iterations"], 10)  # at least half the steps after landing
    assert np.isfinite(summary["psnr"])
    assert "warm start from the in-flight model" in fleet.server_log.read_text()


def test_three_drones_at_once_are_kept_apart(fleet_factory, tmp_path):
    fleet = fleet_factory(*FAST, "--engine", "local", "--workers", "2")
    who = [("f1", "d1"), ("f1", "d2"), ("f2", "d1")]
    pubs = [fleet.publisher(tmp_path / f"edge-{f}-{d}", drone=d, fleet=f, mission="m7", frames=8,
                            extra=("--timeout", "300")) for f, d in who]
    for (f, d), p in zip(who, pubs, strict=True):
        assert p.wait(timeout=330) == 0, (tmp_path / f"edge-{f}-{d}" / "publisher.log").read_text()[-3000:]
    for f, d in who:
        edge = tmp_path / f"edge-{f}-{d}"
        s = json.loads((edge / "summary.json").read_text())
        assert (s["mission"]["fleet"], s["mission"]["drone"]) == (f, d)
        assert s["dataset"] == str(fleet.store / f / d / "m7")
        got = json.loads((edge / "publisher.json").read_text())
        assert not got["refusal"] and got["messages"] > 0
        assert len(open_dataset(fleet.store / f / d / "m7")) == 8
        assert (edge / "splat.splat").stat().st_size == 32 * s["gaussians"]


def test_server_restarted_mid_mission_stores_every_message_once(fleet_factory, tmp_path):
    fleet = fleet_factory(*FAST, "--engine", "local")
    edge = tmp_path / "edge"
    pub = fleet.publisher(edge, frames=10, extra=("--rate", "12", "--no-wait", "--timeout", "120"))
    wait_line(fleet.server_log, "f1/d1/m1: 1 keyframe stored", fleet.server, 60)
    stop(fleet.server, signal.SIGKILL)  # mid-mission, nothing flushed on the way out
    time.sleep(1.5)
    fleet.start_server()
    assert pub.wait(timeout=150) == 0, (edge / "publisher.log").read_text()[-3000:]
    got = json.loads((edge / "publisher.json").read_text())
    log = fleet.server_log.read_text()
    assert "resumed f1/d1/m1 from its journal" in log
    assert got["resent"] > 0  # the spool replayed what the dead server never acknowledged
    root = fleet.store / "f1" / "d1" / "m1"
    journal = sorted((root / ".wire").glob("*/*.arrow"))
    assert len(journal) == got["messages"]  # every message once, none twice
    wait_line(fleet.server_log, "reconstruction starts", fleet.server, 30)
    kf = pq.read_table(root / "tables" / "keyframes.parquet").column("index").to_pylist()
    assert len(kf) == len(set(kf)) == _keyframes_among(10)
    assert len(list((root / "images").iterdir())) == 10
    fleet.stop()


@pytest.mark.slow
def test_a_finished_mission_triggers_the_deployment_on_a_worker(prefect_server, tmp_path):
    """Prefect server + `exploregs deploy` + a process worker; the server only emits the event."""
    import os
    import subprocess
    import sys

    from tests.procs import REPO, start

    api = prefect_server
    penv = {"PREFECT_API_URL": api, "PREFECT_HOME": str(tmp_path / "phome")}
    r = subprocess.run([sys.executable, "-m", "exploregs", "deploy", "--pool", "gs-test"], cwd=REPO,
                       env={**os.environ, **penv}, capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr[-3000:]
    worker = start(["prefect", "worker", "start", "--pool", "gs-test", "--name", "w1"], tmp_path / "worker.log",
                   penv)
    fleet = None
    try:
        fleet = Fleet(tmp_path / "gs", (*FAST, "--deployment", "exploregs-mission/missions"), penv)
        edge = tmp_path / "edge"
        pub = fleet.publisher(edge, frames=8, extra=("--timeout", "400"))
        assert pub.wait(timeout=450) == 0, (tmp_path / "worker.log").read_text()[-3000:]
        s = json.loads((edge / "summary.json").read_text())
        assert s["mission"]["drone"] == "d1" and np.isfinite(s["psnr"])
        assert "emitted exploregs.mission.finished" in fleet.server_log.read_text()
    finally:
        if fleet is not None:
            fleet.stop()
        stop(worker)


@pytest.mark.slow
def test_fleet_demo_brings_each_drones_results_back(tmp_path):
    """`exploregs demo --fleet 2`: router, server and two simulated drones (exploregs edge) as processes."""
    import subprocess
    import sys

    from tests.procs import REPO, env

    r = subprocess.run([sys.executable, "-m", "exploregs", "demo", "--fleet", "2", "--max-time", "8", "--out",
                        str(tmp_path / "demo"), "--train.iterations", "20", "--align.max-size", "128", "--engine",
                        "local"],
                       cwd=REPO, env=env(), capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    for d in ("drone1", "drone2"):
        s = json.loads((tmp_path / "demo" / d / "summary.json").read_text())
        assert s["mission"]["drone"] == d and np.isfinite(s["psnr"])
        assert (tmp_path / "demo" / d / "splat.splat").stat().st_size == 32 * s["gaussians"]
    assert "2 drone(s) done" in r.stdout


def test_a_failed_provisional_alignment_is_tried_again_once_views_or_keyframes_grow():
    """The rule behind the in-flight test's one CI failure: the first alignment, on the first keyframes' views
    alone, failed and was retried only at a new keyframe, so attached frames arriving after it never got aligned
    and nothing trained in flight. A failure waits for more data, never for ``points_every`` more keyframes."""
    from flows.station import alignment_due

    assert alignment_due(3, 3, 0, None, 3)  # the first alignment: 3 keyframes
    assert not alignment_due(3, 3, 0, (3, 3), 3)  # it failed on exactly these: not again
    assert alignment_due(3, 9, 0, (3, 3), 3)  # their attached frames arrived: again
    assert alignment_due(4, 3, 0, (3, 3), 3)  # a new keyframe: again
    assert not alignment_due(5, 20, 3, None, 3)  # landed at 3 keyframes: the next at 6
    assert alignment_due(6, 20, 3, None, 3)
