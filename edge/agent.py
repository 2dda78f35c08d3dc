"""The edge agent: fly (the simulator, a real autopilot over ``--mavlink``, or a recorded mission replayed),
select online, and stream the mission to the ground station over Zenoh.

Per the wire contract (README, "Distributed system"; :mod:`shared.wire`), on ``exploregs/<fleet>/<drone>/<mission>/``:
``keyframe/<index>`` (JPEG + 16-bit depth PNG when the camera has depth, intrinsics, the *estimated* pose,
stamp), ``frame/<index>`` (the frames that are not keyframes: the server attaches them), ``features/<index>``
(BRIEF keypoints and descriptors, BoW words and weights of each keyframe), ``pairs/<seq>`` (new pairs, frame
indices and BoW score), ``telemetry/<seq>`` (one per recorded frame), ``status`` (started, flying, landed,
finished; finished once every message up to its ``last_seq`` was published) and the liveliness token
``presence``.

Every message goes to the :class:`edge.spool.Spool` first, with its seq; a publisher thread puts what is pending
(congestion control BLOCK, the publish wall time as attachment). The server puts its acknowledgement (``stored``:
the seqs it has committed) on the mission's ``stored`` key after each group commit; the edge drops what is
acknowledged, asks the server's ``stored`` queryable when no acknowledgement came for ``ack_interval`` s while
messages are in flight (a push missed), and re-publishes what is not acknowledged after ``resend_after`` s, or
at once when a server's presence token appears (a reconnect: what was published over a second before it and is
not acknowledged goes out again). A restarted agent
first re-publishes what its spool still holds from earlier missions.

Results come back on ``result/*``: progress is logged (terminal and ``OUT/edge.log``), the points, the splat and
the summary are written into ``OUT`` (``points.ply``, ``splat.splat`` or ``splat.ply``, ``summary.json``); exit 0
once the summary has come, 3 when none came within ``--timeout``, 4 when it reports an error. ``--no-wait``
leaves without the results once every message is acknowledged: exit 0, or 3 when some are not within
``--timeout`` (they stay in the spool for the next start).

This module never imports torch, the server or the flows (the drone runs it); ``tests/test_edge_agent.py``
checks that.
"""

from __future__ import annotations

import json
import logging
import math
import os
import secrets
import sys
import threading
import time
from pathlib import Path

import numpy as np

from edge.config import AgentConfig
from edge.mission import RecordedFrame
from edge.spool import Spool
from shared import wire
from shared.errors import InputError

LOG = logging.getLogger("exploregs.edge")
EXIT_TIMEOUT = 3  # no summary within --timeout
EXIT_FAILED = 4  # the server's summary reports an error


def new_mission_id() -> str:
    """A mission name that sorts by start time: ``YYYYMMDDTHHMMSSZ-xxxx``."""
    return time.strftime("%Y%m%dT%H%M%SZ", time.gmtime()) + "-" + secrets.token_hex(2)


def process_cpu() -> float:
    """CPU seconds (user + system, every thread) this process has used so far."""
    t = os.times()
    return t.user + t.system


def setup_logging(out: Path) -> None:
    """INFO lines to stderr and to ``OUT/edge.log``."""
    out.mkdir(parents=True, exist_ok=True)
    LOG.setLevel(logging.INFO)
    LOG.propagate = False
    fmt = logging.Formatter("%(asctime)s edge %(levelname)s %(message)s", "%H:%M:%S")
    for h in list(LOG.handlers):
        LOG.removeHandler(h)
    for h in (logging.StreamHandler(sys.stderr), logging.FileHandler(out / "edge.log")):
        h.setFormatter(fmt)
        LOG.addHandler(h)


class EdgeLink:
    """The wire side of one drone: spool, publisher thread, acknowledgements, presence, results."""

    def __init__(self, session, cfg: AgentConfig, mission: str):  # noqa: ANN001 - zenoh.Session
        import zenoh

        self._z = zenoh
        self.session = session
        self.cfg = cfg
        self.fleet, self.drone, self.mission = cfg.fleet, cfg.drone, mission
        self.spool = Spool(cfg.spool or cfg.out / "spool", int(cfg.spool_max_mb * (1 << 20)), cfg.resend_after,
                           warn=lambda m: LOG.warning("%s", m))
        self.spool.open_mission(self.fleet, self.drone, mission)
        self.stop = threading.Event()
        self.wake = threading.Event()
        self.summary = threading.Event()
        self.splat_received = False
        self.failed: str | None = None  # the server's error when its summary reports one
        self.acked: list[tuple[str, float, float, int]] = []  # this mission's (topic, sent, acknowledged, bytes)
        self._first_put: dict[tuple[str, int], float] = {}  # (mission, seq) -> its first put by this process
        # (the spool's own sent time is reset by a reconnect's re-publishing: latency goes from the first put)
        self.counts = {"published": 0, "republished": 0, "acknowledged": 0, "bytes": 0,
                       "ack_pushes": 0, "ack_replies": 0}  # stored records pushed by the server / replies asked for
        self.server_online = False
        self.results: dict[str, object] = {}
        self._decls = []
        self._last_report = 0.0
        self._last_step: tuple | None = None
        self._last_progress = 0.0
        self._cpu_at_open = process_cpu()
        self._ack_lock = threading.Lock()  # acknowledgements come on the publisher thread and on Zenoh's
        self._last_ack = 0.0  # monotonic time of the last acknowledgement received or asked for

    # ------------------------------------------------------------------ start / stop
    def start(self) -> None:
        s = self.session
        left = [m for m in self.spool.missions() if m[2] != self.mission]
        if left:
            n = sum(self.spool.count(m[2]) for m in left)
            LOG.info("spool %s: replaying %d unacknowledged messages of %d earlier mission(s): %s", self.spool.path,
                     n, len(left), ", ".join(m[2] for m in left))
            self.spool.resend_all()
        self._decls.append(s.liveliness().declare_token(self.key(wire.PRESENCE)))
        base = f"{wire.PREFIX}/{self.fleet}/{self.drone}/{self.mission}/result/*"
        self._decls.append(s.declare_subscriber(base, self._on_result))
        self._decls.append(s.declare_subscriber(wire.key_expr(self.fleet, self.drone, "*", "stored", pattern=True),
                                                self._on_stored))
        self._decls.append(s.liveliness().declare_subscriber(f"{wire.PREFIX}/_server/*/_/{wire.PRESENCE}",
                                                             self._on_server, history=True))
        self._thread = threading.Thread(target=self._publish_loop, name="edge-publisher", daemon=True)
        self._thread.start()

    def close(self) -> None:
        self.stop.set()
        self.wake.set()
        if getattr(self, "_thread", None) is not None:
            self._thread.join(timeout=5)
        for d in reversed(self._decls):
            try:
                d.undeclare()
            except Exception:  # noqa: BLE001 - closing anyway
                pass
        self.spool.close()

    def key(self, topic: str, item: int | None = None, mission: str | None = None) -> str:
        return wire.key_expr(self.fleet, self.drone, mission or self.mission, topic, item)

    # ------------------------------------------------------------------ sending
    def send(self, topic: str, record: dict, item: int | None = None, seq_id: bool = False) -> int:
        """Spool one message (its seq assigned now; ``seq_id``: the seq is also the key's id) and wake the
        publisher; returns the seq."""
        def encode(seq: int) -> tuple[str, bytes]:
            key = self.key(topic, seq if seq_id else item)
            return key, wire.encode(topic, {**record, "seq": seq}, key=key)

        seq = self.spool.put(self.mission, topic, encode)
        self.wake.set()
        return seq

    def _publish_loop(self) -> None:
        while not self.stop.is_set():
            items = self.spool.pending(128)
            for m in items:
                if self.stop.is_set():
                    return
                now = time.time()
                self._first_put.setdefault((m.mission, m.seq), now)
                try:
                    self.session.put(m.key, m.payload, congestion_control=self._z.CongestionControl.BLOCK,
                                     attachment=wire.sent_attachment(now))
                except Exception as e:  # noqa: BLE001 - the session is down: keep the spool, retry later
                    LOG.warning("publish of %s failed: %s", m.key, e)
                    break
                self.counts["republished" if m.attempts else "published"] += 1
                self.counts["bytes"] += len(m.payload)
            if items:
                self.spool.mark_sent(items)
            in_flight = self.spool.count() - self.spool.count(unsent=True)
            if in_flight and time.monotonic() - self._last_ack >= self.cfg.ack_interval:
                self._query_acks()
            self._report()
            if not items:
                self.wake.wait(self.cfg.ack_interval if in_flight else 0.5)
                self.wake.clear()

    def _acknowledge(self, mission: str, rec: dict, how: str) -> None:
        """Drop from the spool what a ``stored`` record (``how``: ``ack_pushes`` or ``ack_replies``) says is
        stored."""
        now = time.time()
        self._last_ack = time.monotonic()
        done = self.spool.acknowledge(mission, rec["start"], rec["end"])
        with self._ack_lock:
            self.counts[how] += 1
            self.counts["acknowledged"] += len(done)
            put = [(t, self._first_put.pop((mission, seq), None), size) for seq, _, t, size in done]
            if mission == self.mission or self.cfg.drain:  # latency from this process's first put
                self.acked += [(t, sent, now, size) for t, sent, size in put if sent is not None]

    def _on_stored(self, sample) -> None:  # noqa: ANN001
        """The server's acknowledgement, pushed after each of its group commits."""
        key = str(sample.key_expr)
        try:
            k = wire.parse_key(key)
            self._acknowledge(k.mission, wire.decode("stored", sample.payload.to_bytes()), "ack_pushes")
        except InputError as e:
            LOG.warning("stored push %s refused: %s", key, e)

    def _query_acks(self) -> None:
        """Ask the server's ``stored`` queryable about every mission in the spool (a push missed, a server that
        came back)."""
        self._last_ack = time.monotonic()
        for fleet, drone, mission in self.spool.missions():
            key = wire.key_expr(fleet, drone, mission, "stored")
            try:
                replies = self.session.get(key, timeout=2.0)
                for r in replies:
                    if r.ok is None:
                        LOG.warning("stored query %s: the server answered an error: %s", key,
                                    r.err.payload.to_bytes().decode(errors="replace"))
                        continue
                    self._acknowledge(mission, wire.decode("stored", r.ok.payload.to_bytes()), "ack_replies")
            except InputError as e:
                LOG.warning("stored reply for %s refused: %s", key, e)
            except Exception as e:  # noqa: BLE001 - no route to a server now; retry later
                LOG.debug("stored query %s failed: %s", key, e)

    def _report(self, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self._last_report < 5.0:
            return
        self._last_report = now
        LOG.info("link: %d published (%d again), %d acknowledged, %d in the spool (%d unsent), server %s",
                 self.counts["published"], self.counts["republished"], self.counts["acknowledged"],
                 self.spool.count(), self.spool.count(unsent=True), "online" if self.server_online else "not seen")

    def wait_sent(self, timeout: float) -> bool:
        """Until every message of this mission was published at least once."""
        deadline = time.monotonic() + timeout
        while self.spool.count(self.mission, unsent=True):
            if time.monotonic() > deadline:
                return False
            self.wake.set()
            time.sleep(0.02)
        return True

    def wait_acked(self, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while self.spool.count():
            if time.monotonic() > deadline:
                return False
            time.sleep(0.05)
        return True

    def write_stats(self, path: Path) -> dict:
        """``link.json``: what this mission sent and how fast it was acknowledged (``benchmarks/transport.py``)."""
        self._report(force=True)
        cpu = process_cpu()
        out: dict = {"mission": self.mission, **self.counts, "in_spool": self.spool.count(self.mission),
                     "dropped_by_full_spool": dict(self.spool.dropped),
                     "cpu_s": round(cpu, 3), "cpu_s_link": round(cpu - self._cpu_at_open, 3)}
        if self.acked:
            lat = np.array([a - s for _, s, a, _ in self.acked]) * 1e3
            kf = [(s, a, b) for t, s, a, b in self.acked if t == "keyframe"]
            out.update({"acknowledged_this_mission": len(self.acked),
                        "ack_latency_ms_p50": round(float(np.percentile(lat, 50)), 2),
                        "ack_latency_ms_p95": round(float(np.percentile(lat, 95)), 2)})
            if kf:
                span = max(a for _, a, _ in kf) - min(s for s, _, _ in kf)
                out.update({"keyframes": len(kf), "keyframe_bytes_mean": round(float(np.mean([b for *_, b in kf]))),
                            "keyframes_per_s": round(len(kf) / span, 2) if span > 0 else None})
            LOG.info("publish-to-acknowledged latency: p50 %.1f ms, p95 %.1f ms over %d messages",
                     out["ack_latency_ms_p50"], out["ack_latency_ms_p95"], len(lat))
        path.write_text(json.dumps(out, indent=1))
        return out

    # ------------------------------------------------------------------ receiving
    def _on_server(self, sample) -> None:  # noqa: ANN001
        online = sample.kind == self._z.SampleKind.PUT
        self.server_online = online
        if online:  # what went out over a second before it was there reached no one: again (what it did store is
            # acknowledged; the last second's messages may be on their way, the ack and resend_after decide)
            self._query_acks()
            n = self.spool.resend_all(before=time.time() - 1.0)
            LOG.info("server %s online%s", str(sample.key_expr).split("/")[2],
                     f": re-publishing {n} unacknowledged messages" if n else "")
            self.wake.set()
        else:
            LOG.warning("server %s offline; the spool keeps everything", str(sample.key_expr).split("/")[2])

    def _on_result(self, sample) -> None:  # noqa: ANN001
        key = str(sample.key_expr)
        try:
            topic = wire.parse_key(key).topic
            rec = wire.decode(topic, sample.payload.to_bytes())
        except InputError as e:
            LOG.warning("refused result %s: %s", key, e)
            return
        out = self.cfg.out
        if topic == "result/progress":  # a line when the stage moves, else every 10 s (it comes >= 1 Hz)
            step, now = (rec["stage"], rec["done"], rec["total"]), time.monotonic()
            if step != self._last_step or now - self._last_progress >= 10.0:
                self._last_step, self._last_progress = step, now
                LOG.info("server: %s %d/%d %s", rec["stage"], rec["done"], rec["total"], rec["message"])
        elif topic == "result/points":
            from shared.datasets import write_points_ply

            write_points_ply(out / "points.ply", rec["xyz"], rec["rgb"].astype(np.float32) / 255.0)
            LOG.info("server: %d points so far (%s) -> %s", rec["n"], rec["stage"], out / "points.ply")
        elif topic == "result/splat":
            path = out / ("splat.splat" if rec["format"] == "splat" else "splat.ply")
            path.write_bytes(rec["data"])
            self.splat_received = True
            LOG.info("server: splat of %d Gaussians -> %s", rec["n_gaussians"], path)
        elif topic == "result/summary":
            (out / "summary.json").write_text(rec["text"])
            s = json.loads(rec["text"])
            self.failed = s.get("error")
            if self.failed:
                LOG.error("server: the mission's reconstruction failed: %s", self.failed)
            else:
                LOG.info("server: summary -> %s (PSNR %s, ATE %s)", out / "summary.json", s.get("psnr"), s.get("ate"))
            self.summary.set()
        elif topic == "result/refusal":
            LOG.warning("server refused %s: %s", rec["key"], rec["reason"])
        self.results[topic] = time.time()


class MissionPublisher:
    """Turns the flight's frames into wire messages (see the module docstring). A frame's keyframe verdict comes
    one frame later (the selector may admit the previous frame), so each frame waits one frame before it goes
    out as ``keyframe`` or ``frame``."""

    def __init__(self, link: EdgeLink, cfg: AgentConfig):
        self.link = link
        self.cfg = cfg
        self.pending: dict[int, RecordedFrame] = {}
        self.keyframes: set[int] = set()
        self.n_frames = 0
        self.n_pairs = 0
        self.flying = False

    def status(self, state: str, message: str = "") -> int:
        last = self.link.spool.next_seq(self.link.mission) - 1
        return self.link.send("status", {"state": state, "n_frames": self.n_frames,
                                         "n_keyframes": len(self.keyframes), "n_pairs": self.n_pairs,
                                         "last_seq": last, "stamp": time.time(), "message": message})

    def on_frame(self, rf: RecordedFrame) -> None:
        if not self.flying:
            self.flying = True
            self.status("flying")
        self.n_frames += 1
        self.pending[rf.index] = rf
        for k in rf.new_keyframes:
            self.keyframes.add(k)
            self._view("keyframe", self.pending.pop(k))
        for f in rf.features:
            self.link.send("features", {"index": f.index, "keypoints": f.keypoints, "descriptors": f.descriptors,
                                        "bow_words": f.bow_words, "bow_weights": f.bow_weights}, f.index)
        if rf.new_pairs:
            self.n_pairs += len(rf.new_pairs)
            i, j, sc = zip(*rf.new_pairs, strict=True)
            self.link.send("pairs", {"i": list(i), "j": list(j), "score": [s if math.isfinite(s) else 0.0 for s in sc]},
                           seq_id=True)
        for k in sorted(self.pending):
            if k < rf.index:  # decided: the selector admits only the current or the previous frame
                self._view("frame", self.pending.pop(k))
        s = rf.state
        self.link.send("telemetry", {"stamp": rf.stamp, "position": s.position, "yaw": s.yaw,
                                     "velocity": s.velocity, "coverage": rf.coverage, "mode": s.mode}, seq_id=True)

    def flush(self) -> None:
        """The last frames, once the flight is over (their verdict is final)."""
        for k in sorted(self.pending):
            self._view("keyframe" if k in self.keyframes else "frame", self.pending.pop(k))

    def _view(self, topic: str, rf: RecordedFrame) -> None:
        import cv2

        cam, cap = rf.camera, rf.capture
        if cap.encoded is not None:  # a replay sends the recorded file as it is
            encoding, image = cap.encoded
        else:
            rgb8 = np.clip(cap.rgb * 255.0 + 0.5, 0, 255).astype(np.uint8)
            ok, jpg = cv2.imencode(".jpg", cv2.cvtColor(rgb8, cv2.COLOR_RGB2BGR),
                                   [cv2.IMWRITE_JPEG_QUALITY, self.cfg.jpeg_quality])
            if not ok:
                raise InputError(f"frame {rf.name}: JPEG encoding failed")
            encoding, image = "jpeg", jpg.tobytes()
        depth = b""
        if self.cfg.depth and rf.has_depth:
            if cap.depth_png is not None:
                depth = cap.depth_png
            else:
                mm = np.clip(np.nan_to_num(cap.depth) * 1000.0 + 0.5, 0, 65535).astype(np.uint16)
                ok, png = cv2.imencode(".png", mm, [cv2.IMWRITE_PNG_COMPRESSION, 1])  # fast; 0.6x level 3's time
                depth = png.tobytes() if ok else b""
        self.link.send(topic, {"index": rf.index, "stamp": rf.stamp, "width": cam.width, "height": cam.height,
                               "intrinsics": [cam.fx, cam.fy, cam.cx, cam.cy], "c2w": cap.c2w,
                               "encoding": encoding, "image": image, "depth": depth, "depth_scale": 1000.0},
                       rf.index)


def fly(cfg: AgentConfig, on_frame, stop=None) -> dict:  # noqa: ANN001
    """The flight part: the simulator (writing its record into ``OUT/mission``) or a replay; its summary."""
    if cfg.replay is not None:
        from edge.replay import replay_mission

        return replay_mission(cfg.replay, on_frame, cfg.speed, stop=stop, log=LOG.info)
    from edge.sim.flight import run_mission

    vehicle = None
    if cfg.mavlink:
        from edge.autopilot import RealtimeVehicle

        vehicle = RealtimeVehicle(cfg.mavlink)
        LOG.info("vehicle: the autopilot on %s (real time); the simulated camera renders at its reported pose",
                 cfg.mavlink)
    res = run_mission(cfg.sim, cfg.out / "mission", progress=not cfg.quiet, on_frame=on_frame, vehicle=vehicle)
    return res.summary


def drain(link: EdgeLink, cfg: AgentConfig) -> int:
    """``--drain``: publish what the spool holds (earlier missions) until the server acknowledges all of it."""
    n = link.spool.count()
    LOG.info("--drain: %d messages in the spool %s", n, link.spool.path)
    if link.wait_acked(cfg.timeout):
        LOG.info("--drain: all %d acknowledged", n)
        return 0
    LOG.error("timeout after %.0f s: %d of %d messages not acknowledged (server %s)", cfg.timeout,
              link.spool.count(), n, "online" if link.server_online else "never seen")
    return EXIT_TIMEOUT


def run_agent(cfg: AgentConfig) -> int:
    """``exploregs edge`` with a link: fly, publish, wait for the results; the exit status."""
    from shared.config import write_config
    from shared.transport import open_session

    if not cfg.connect and cfg.zenoh_config is None:
        raise InputError("--connect tcp/HOST:7447 (the ground station's router) is needed; or --local")
    setup_logging(cfg.out)
    write_config(cfg, cfg.out)
    mission = cfg.mission or ("drain-" if cfg.drain else "") + new_mission_id()
    session = open_session("client", cfg.connect, (), cfg.zenoh_config, cfg.tls, cfg.lease_ms)
    link = EdgeLink(session, cfg, mission)
    pub = MissionPublisher(link, cfg)
    LOG.info("mission %s/%s/%s: %s, out %s (settings in config.json), spool %s", cfg.fleet, cfg.drone, mission,
             cfg.flight, cfg.out, link.spool.path)
    rc = 0
    try:
        link.start()
        if cfg.drain:
            return drain(link, cfg)
        pub.status("started", f"edge agent; {'replay' if cfg.replay else 'simulator'}")
        try:
            flight = fly(cfg, pub.on_frame)
        except BaseException as e:
            pub.flush()
            pub.status("aborted", f"{type(e).__name__}: {e}")
            link.wait_sent(5.0)
            raise
        pub.flush()
        pub.status("landed", json.dumps({k: flight.get(k) for k in ("n_frames", "n_keyframes", "coverage",
                                                                    "flight_time_s") if k in flight}))
        LOG.info("landed: %d frames, %d keyframes, %d pairs", pub.n_frames, len(pub.keyframes), pub.n_pairs)
        if not link.wait_sent(max(30.0, cfg.timeout if cfg.wait else 30.0)):
            LOG.warning("not every message could be published yet; the spool keeps them for the next start")
        dropped = sum(link.spool.dropped.values())
        pub.status("finished", f"{dropped} messages dropped by the full spool" if dropped else "")
        link.wait_sent(10.0)
        if not cfg.wait:  # the results are not waited for; the data's safe arrival is (a link down at landing)
            if link.wait_acked(cfg.timeout):
                LOG.info("--no-wait: every message acknowledged; leaving without the results")
                return 0
            LOG.error("--no-wait: timeout after %.0f s: %d of this mission's messages not acknowledged stay in the "
                      "spool for the next start (server %s)", cfg.timeout, link.spool.count(mission),
                      "online" if link.server_online else "never seen")
            rc = EXIT_TIMEOUT
            return rc
        deadline = time.monotonic() + cfg.timeout
        while not link.summary.wait(0.5):
            if time.monotonic() > deadline:
                missing = ["summary"] + ([] if link.splat_received else ["splat"])
                LOG.error("timeout after %.0f s: no %s from the server (%d of this mission's messages not "
                          "acknowledged; server %s)", cfg.timeout, " or ".join(missing), link.spool.count(mission),
                          "online" if link.server_online else "never seen")
                rc = EXIT_TIMEOUT
                break
        if link.failed:
            rc = EXIT_FAILED
    finally:
        if rc == 0 or link.acked:
            link.wait_acked(5.0)
        link.write_stats(cfg.out / "link.json")
        link.close()
        session.close()
    return rc
