"""``exploregs view --connect``: the ground station's aggregator fed by real Zenoh sessions on loopback (a router
process, a publisher speaking the wire contract), and the live page in a real browser following a simulated drone
(``exploregs edge --replay``) through a router and a stand-in server (tests/wire_sink.py)."""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from exploregs.view.live import Fleet, ZenohFeed
from shared import wire
from shared.splatfile import decode_splat, encode_splat
from shared.transport import open_session
from tests.procs import REPO, WAREHOUSE, env, free_port, start, stop
from tests.test_view import gaussians


def until(cond, timeout: float = 30.0, what: str = "condition"):  # noqa: ANN001, ANN201
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        got = cond()
        if got:
            return got
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def ply_bytes(tmp: Path) -> bytes:
    import torch

    from server.splat.export import save_ply
    from server.splat.model import Gaussians, rgb_to_sh

    g = gaussians(50)
    save_ply(Gaussians(means=torch.tensor(g["means"], dtype=torch.float32),
                       scales=torch.tensor(g["log_scales"], dtype=torch.float32),
                       quats=torch.tensor(g["quats"], dtype=torch.float32),
                       opacities=torch.tensor(g["opacity_logits"], dtype=torch.float32),
                       sh0=torch.tensor(rgb_to_sh(g["rgb"])[:, None, :], dtype=torch.float32),
                       shN=torch.zeros(50, 0, 3)), tmp / "g.ply")
    return (tmp / "g.ply").read_bytes()


def test_fleet_follows_the_wire(router, tmp_path):
    """Presence (with history), telemetry, status, progress, points, a PLY splat, summary, a refused message."""
    fleet = Fleet()
    pub = open_session("client", [router])
    token = pub.liveliness().declare_token("exploregs/f1/d1/m1/presence")  # before the feed: history counts it
    feed = ZenohFeed(fleet, router)
    try:
        until(lambda: fleet.snapshot()["missions"], what="presence with history")
        m = fleet.snapshot()["missions"][0]
        assert (m["id"], m["online"]) == ("f1/d1/m1", True)
        key = wire.key_expr("f1", "d1", "m1", "telemetry", 0)
        for k in range(5):
            pub.put(wire.key_expr("f1", "d1", "m1", "telemetry", k),
                    wire.encode("telemetry", {"seq": k, "stamp": float(k), "position": [k, 2 * k, 1.5], "yaw": 0.0,
                                              "velocity": [1, 2, 0], "coverage": 0.1 * k, "mode": "explore"}))
        pub.put(wire.key_expr("f1", "d1", "m1", "status"),
                wire.encode("status", {"seq": 5, "state": "flying", "n_frames": 5, "n_keyframes": 2, "n_pairs": 1,
                                       "last_seq": 4, "stamp": 5.0, "message": ""}))
        for stage, done in (("pointmaps", 1), ("pointmaps", 3), ("train", 10)):
            pub.put(wire.key_expr("f1", "d1", "m1", "result/progress"),
                    wire.encode("result/progress", {"stage": stage, "done": done, "message": "", "stamp": time.time(),
                                                    "total": 3 if stage != "train" else 400}))
        xyz = np.arange(30, dtype=np.float32).reshape(10, 3)
        pub.put(wire.key_expr("f1", "d1", "m1", "result/points"),
                wire.encode("result/points", {"xyz": xyz, "rgb": np.full((10, 3), 200, np.uint8), "stage": "align"}))
        ply = ply_bytes(tmp_path)
        pub.put(wire.key_expr("f1", "d1", "m1", "result/splat"),
                wire.encode("result/splat", {"format": "ply", "data": ply, "n_gaussians": 50}))
        pub.put(wire.key_expr("f1", "d1", "m1", "result/summary"),
                wire.encode("result/summary", {"text": '{"psnr": 20}'}))
        pub.put(key, b"not arrow")  # refused, counted, nothing else lost
        m = until(lambda: (s := fleet.snapshot()["missions"][0])["summary"] and fleet.snapshot()["n_errors"] and s,
                  what="every message")
        assert m["track"] == [[k, 2 * k, 1.5] for k in range(5)]
        assert [c[1] for c in m["coverage"]] == pytest.approx([0.1 * k for k in range(5)])
        assert m["status"]["state"] == "flying" and m["telemetry"]["mode"] == "explore"
        assert [(p["stage"], p["done"], p["total"]) for p in m["progress"]] == [("pointmaps", 3, 3), ("train", 10, 400)]
        assert m["points"]["n"] == 10 and m["splat"]["n"] == 50 and "converted" in m["splat"]["note"]
        assert m["summary"] == {"psnr": 20}
        blob = fleet.blob("f1/d1/m1", "points")
        assert int.from_bytes(blob[:4], "little") == 10
        np.testing.assert_array_equal(np.frombuffer(blob[4:124], np.float32).reshape(10, 3), xyz)
        rec = decode_splat(fleet.blob("f1/d1/m1", "splat"))
        assert len(rec) == 50  # the PLY arrived as .splat records
        assert "not an Arrow IPC stream" in fleet.snapshot()["errors"][-1]
        token.undeclare()
        until(lambda: not fleet.snapshot()["missions"][0]["online"], what="presence DELETE")
    finally:
        feed.close()
        pub.close()


def test_unreachable_router_is_a_clear_error():
    port = free_port()
    p = subprocess.run([sys.executable, "-m", "exploregs", "view", "--connect", f"tcp/127.0.0.1:{port}",
                        "--port", "0"], cwd=REPO, env=env(), capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and f"tcp/127.0.0.1:{port}" in p.stderr and "Traceback" not in p.stderr, p.stderr


def track_pixels(page) -> int:
    """Pixels of the 3D view in the first track's colour (yellow: red and green high, blue low)."""
    import cv2

    img = cv2.imdecode(np.frombuffer(page.locator("#view canvas").screenshot(), np.uint8), cv2.IMREAD_COLOR)
    b, g, r = (img[:, :, k].astype(int) for k in range(3))
    return int(((r > 150) & (g > 120) & (b < 90)).sum())


def test_live_page_follows_a_simulated_drone(browser, router, tmp_path):
    sink = start(["tests.wire_sink", "--connect", router, "--out", str(tmp_path / "store"), "--summary"],
                 tmp_path / "sink.log", ready="sink ready")
    viewer = start(["exploregs", "view", "--connect", router, "--port", "0"], tmp_path / "view.log",
                   ready="viewer: http")
    drone = None
    try:
        url = re.search(r"http://[\d.]+:\d+/", (tmp_path / "view.log").read_text()).group(0)
        page = browser.new_page(viewport={"width": 1100, "height": 750})
        errors: list[str] = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.goto(url)
        page.wait_for_function("window.exploregs.ready", timeout=30_000)
        assert page.locator(".drone").count() == 0
        drone = start(["exploregs", "edge", "--connect", router, "--fleet", "f1", "--drone", "d1",
                       "--mission", "m1", "--out", str(tmp_path / "edge"), "--quiet", "--replay", str(WAREHOUSE),
                       "--speed", "4", "--timeout", "120"], tmp_path / "edge.log")
        card = page.locator('.drone[data-id="f1/d1/m1"]')
        card.wait_for(timeout=30_000)
        page.wait_for_function("""() => { const m = (window.exploregs.live.missions || [])[0];
                                  return m && m.online && m.track.length >= 3 && m.status.state === 'flying'; }""",
                               timeout=60_000)
        assert "online" in card.get_attribute("class") and card.locator(".state").inner_text() == "flying"
        time.sleep(2)
        assert track_pixels(page) > 30  # the track is drawn in the 3D view
        # the server's results for that mission, pushed to the page: the fused cloud, then the splat
        pub = open_session("client", [router])
        try:
            xyz = np.random.default_rng(0).uniform(-2, 2, (500, 3)).astype(np.float32)
            pub.put(wire.key_expr("f1", "d1", "m1", "result/points"),
                    wire.encode("result/points", {"xyz": xyz, "rgb": np.full((500, 3), 180, np.uint8),
                                                  "stage": "align"}))
            page.wait_for_function("window.exploregs.clouds['f1/d1/m1'] === 500", timeout=30_000)
            pub.put(wire.key_expr("f1", "d1", "m1", "result/splat"),
                    wire.encode("result/splat", {"format": "splat", "data": encode_splat(**gaussians(300)),
                                                 "n_gaussians": 300}))
            page.wait_for_function("window.exploregs.splats['f1/d1/m1'] === 1", timeout=60_000)
        finally:
            pub.close()
        # the stand-in server's progress and summary once every message is stored; the drone then leaves
        page.wait_for_function("""() => { const m = window.exploregs.live.missions[0];
                                  return m.progress.some((p) => p.stage === 'stored') && m.summary; }""",
                               timeout=120_000)
        assert card.locator('.stage[data-stage="stored"]').count() == 1
        assert drone.wait(60) == 0, (tmp_path / "edge.log").read_text()[-2000:]
        page.wait_for_function("!window.exploregs.live.missions[0].online", timeout=30_000)
        assert "offline" in card.get_attribute("class") and card.locator(".presence").inner_text() == "offline"
        n = len(json.loads((WAREHOUSE / "transforms.json").read_text())["frames"])
        assert len(page.evaluate("window.exploregs.live.missions[0].track")) == n  # one telemetry per frame
        assert not errors, errors
    finally:
        for p in (drone, viewer, sink):
            if p is not None:
                stop(p, signal.SIGINT)
