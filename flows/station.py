"""The streaming server: every drone's messages into the mission store, work while they fly, results back.

One Zenoh client session (through the ground station's router) subscribes to the edge topics of every mission
(``exploregs/*/*/*/{keyframe,frame,features,pairs,telemetry,status}``), validates each message
(:mod:`shared.wire`), stores it at most once (:mod:`server.store`, whose journal is this server's state, so a
restarted server resumes) and answers ``.../stored`` queries with the seqs stored. A refused message is
logged and published on the drone's ``result/refusal``; the mission goes on.

Each mission under way has a worker thread (it ends, and the mission's state leaves memory, once the mission
is settled: :attr:`StationConfig.forget_after`). While the drone flies it runs the batch chain's own stage
functions on the views so far (:mod:`server.pipeline`: the pair graph, and each pair's pointmaps, cached by image
files so the final run reuses them; every ``points_every`` keyframes a provisional alignment whose cloud goes out on
``result/points``). When the edge's status says ``finished`` and every seq up to its ``last_seq`` is stored,
the mission's reconstruction runs as a Prefect flow run (:func:`flows.pipeline.run_flow`), or with a Prefect
server and a deployment, as an event that the deployment's trigger turns into a run on a worker
(:mod:`flows.fleet`); ``result/progress`` goes out at least once a second, then ``result/points``,
``result/splat`` and ``result/summary``, only on that drone's keys. At most ``workers`` missions do heavy work
at once.
"""

from __future__ import annotations

import json
import logging
import queue
import threading
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from flows.config import StationConfig
from server import pipeline
from server.store import Mission, MissionStore, Pending
from shared import wire
from shared.errors import InputError
from shared.transport import open_session

LOG = logging.getLogger("exploregs.server")
STAGES = (*(pipeline.CONTRACT_NAMES.get(s.name, s.name) for s in pipeline.STAGES), "report")
"""The stages ``result/progress`` names: the chain's, then the report (``flows.summary.finish_run``)."""
MAX_POINTS_SENT = 20_000
INGEST_THREADS = 4
INGEST_BATCH = 64  # messages waiting in the inbox taken into one group commit
DATASET_EVERY = 1.0
"""s between rewrites of a streaming mission's dataset files (transforms.json, pairs.json: each rewrite is the whole
mission's; the journal, not these, is what a message's acknowledgement rests on)"""


class Station:
    """The server process: sessions, ingest, acknowledgement, presence, mission workers, results."""

    def __init__(self, cfg: StationConfig) -> None:
        import zenoh

        self.cfg = cfg
        self.store = MissionStore(cfg.store)
        self.stop = threading.Event()
        self.prefect_ready = threading.Event()
        self.prefect_ready.set()
        self.heavy = threading.Semaphore(max(1, cfg.workers))
        self.workers: dict[tuple[str, str, str], MissionWorker] = {}
        self._lock = threading.Lock()
        self._settled: queue.SimpleQueue = queue.SimpleQueue()  # (worker, generation): missions to forget
        self._inbox: queue.Queue = queue.Queue(maxsize=2000)  # a full inbox blocks the callbacks: backpressure
        self.counts = {"stored": 0, "duplicates": 0, "refused": 0}
        self.session = open_session("client", cfg.connect, config_file=cfg.zenoh_config, tls=cfg.tls,
                                    lease_ms=cfg.lease_ms)
        self._zenoh = zenoh
        self._decls = []

    # ------------------------------------------------------------------ start / stop

    def start(self) -> None:
        s = self.session
        wire.warm_up()  # the one-time imports behind Arrow's conversions, before the first message or query
        for topic in wire.EDGE_TOPICS:
            self._decls.append(s.declare_subscriber(wire.pattern(topic), self._on_sample))
        self._decls.append(s.declare_queryable(wire.pattern("stored"), self._on_stored_query))
        self._decls.append(s.liveliness().declare_subscriber(wire.pattern(wire.PRESENCE), self._on_presence,
                                                             history=True))
        self._decls.append(s.liveliness().declare_token(wire.server_presence_key(self.cfg.server_id)))
        # a few ingest threads (one mission's messages serialised by its lock; order never matters, seq does), each
        # taking what waits in the inbox as one group commit. Measured before the group commit (one fsync a file):
        # 230 messages/s with one thread, 246 with four; kept so one slow commit does not hold every drone behind it
        self._ingest = [threading.Thread(target=self._ingest_loop, name=f"ingest-{k}", daemon=True)
                        for k in range(INGEST_THREADS)]
        for t in self._ingest:
            t.start()
        settled = 0
        for k in self.store.known():  # a restarted server resumes every mission on disk it was not done with
            if self.store.settled(k):
                settled += 1
                continue
            m = self.store.get(*k)
            n, secs = m.loaded
            LOG.info("resumed %s from its journal: %d messages, state %s, %d seqs stored (%.2f s)", m.name, n,
                     m.state, len(m.seqs), secs)
            w = self._worker(m)
            if m.state == "finished" and not w.done_flag.is_file():
                how = "every stage runs again (--engine local keeps no task results)" if self.cfg.run.engine == \
                    "local" else "the tasks a run before finished come from their persisted results (" + \
                    str(self.cfg.result_storage or pipeline.cache_dir(w.run_dir) / "results") + ")"
                LOG.info("%s: finished, no summary sent yet: its reconstruction runs again; %s", m.name, how)
        if settled:
            LOG.info("%d settled missions stay on disk (read back on their next message or query)", settled)
        if self.cfg.store_only:
            LOG.info("--store-only: missions are stored and acknowledged, not reconstructed (exploregs reprocess "
                     "%s later)", self.store.root)
        LOG.info("server %s ready: store %s, connected to %s", self.cfg.server_id, self.store.root,
                 ", ".join(self.cfg.connect) or self.cfg.zenoh_config)

    def close(self) -> None:
        self.stop.set()
        for w in list(self.workers.values()):
            w.wake.set()
        for w in list(self.workers.values()):
            w.join(timeout=5)
        for d in reversed(self._decls):
            try:
                d.undeclare()
            except Exception:  # noqa: BLE001 - closing anyway
                pass
        try:
            self.session.close()
        except Exception as e:  # noqa: BLE001 - zenoh's close can time out with the router gone; we exit anyway
            LOG.warning("zenoh session close: %s", e)

    # ------------------------------------------------------------------ ingest

    def _on_sample(self, sample) -> None:
        self._inbox.put((str(sample.key_expr), sample.payload.to_bytes(), wire.sent_time(sample.attachment)))

    def _ingest_loop(self) -> None:
        while not self.stop.is_set():
            self._forget_settled()
            try:
                batch = [self._inbox.get(timeout=0.2)]
            except queue.Empty:
                continue
            while len(batch) < INGEST_BATCH:  # what waits in the inbox goes into the same group commit
                try:
                    batch.append(self._inbox.get_nowait())
                except queue.Empty:
                    break
            self.ingest(batch)

    def ingest(self, batch: list[tuple[str, bytes, float | None]]) -> int:
        """Validate and store messages ``(key, payload, sent)`` as one group commit (:meth:`MissionStore.commit`);
        returns how many were stored. Duplicates are dropped, refusals logged and published; ``sent`` is the drone's
        publish time (its clock; the attachment the edge puts), stored beside the server's own."""
        group, workers, again = [], [], {}
        for key, payload, sent in batch:
            try:
                p, w = self._accept(key, payload, sent)
            except Exception as e:  # noqa: BLE001 - one bad message must not stop the server
                LOG.exception("ingest of %s failed: %s", key, e)
                continue
            if p is not None:
                group.append(p)
                workers.append(w)
            elif w is not None:  # a duplicate: its drone missed the acknowledgement, which goes out again
                again[w.m.key] = w.m
        try:
            self.store.commit(group)
        except OSError as e:  # nothing of the group is acknowledged: the drones send it again
            LOG.error("storing %d messages failed (%s); they are not acknowledged", len(group), e)
            return 0
        for m in {**again, **{p.mission.key: p.mission for p in group}}.values():
            self._push_stored(m)
        new_kf: dict[tuple[str, str, str], tuple[Mission, int]] = {}
        for p, w in zip(group, workers, strict=True):
            self._count("stored")
            m, rec = p.mission, p.rec
            if p.topic == "status":
                LOG.info("%s: status %s (last_seq %d, %s)", m.name, rec["state"], rec["last_seq"], rec["message"])
            elif p.topic == "keyframe":
                new_kf[m.key] = (m, new_kf.get(m.key, (m, 0))[1] + 1)
            if w is not None:
                w.wake.set()
        for m, k in new_kf.values():  # a line every 10 keyframes a mission
            n = len(m.keyframe_indices())
            if n // 10 > (n - k) // 10 or n == k:
                LOG.info("%s: %d keyframe%s stored (%d messages)", m.name, n, "" if n == 1 else "s", len(m.stored))
        return len(group)

    def _accept(self, key: str, payload: bytes, sent: float | None) -> tuple[Pending | None, MissionWorker | None]:
        """One message accepted for the next group commit; (None, worker) for a duplicate or a refusal."""
        try:
            k = wire.parse_key(key)
            rec = wire.decode(key, payload) if k.topic in wire.EDGE_TOPICS else None
            if rec is None:
                raise InputError(f"{key}: topic {k.topic!r} is not an edge topic")
            while True:
                m = self.store.get(*k.mission_key)
                added = m.add(k.topic, k.id, rec, payload, key, sent)
                if added is not None:
                    break  # None: the mission left memory meanwhile (forgotten); read it back and add again
            w = self._worker(m)  # a re-delivery to a mission read back from its journal: it settles again
        except InputError as e:
            self.refuse(key, str(e))
            return None, None
        if not added:
            self._count("duplicates")
            LOG.debug("duplicate dropped: %s", key)
            return None, w
        return added, w

    def refuse(self, key: str, reason: str) -> None:
        """Log a refused message and tell its drone on ``result/refusal`` (when the key names a mission)."""
        self._count("refused")
        LOG.warning("refused %s: %s", key, reason)
        try:
            k = wire.parse_key(key)
        except InputError:
            return
        self.publish(k.mission_key, "result/refusal", {"key": key, "reason": reason, "stamp": time.time()})

    def _count(self, what: str) -> None:
        with self._lock:
            self.counts[what] += 1

    @staticmethod
    def _stored(m: Mission) -> bytes:
        """The mission's acknowledgement (``stored``): the seqs committed, as ranges, and its newest status."""
        starts, ends = m.ranges()
        return wire.encode("stored", {"start": starts, "end": ends, "last_seq": m.last_seq, "state": m.state})

    def _on_stored_query(self, query) -> None:
        key = str(query.key_expr)
        try:
            k = wire.parse_key(key)
            m = self.store.get(*k.mission_key, keep=False)  # a settled mission is read, not kept
            query.reply(key, self._stored(m))
        except InputError as e:
            query.reply_err(str(e).encode())

    def _push_stored(self, m: Mission) -> None:
        """Put the mission's acknowledgement on its ``stored`` key after a group commit, so that its drone need
        not ask (its query, answered by :meth:`_on_stored_query`, covers a push it missed)."""
        key = wire.key_expr(*m.key, "stored")
        try:
            self.session.put(key, self._stored(m), congestion_control=self._zenoh.CongestionControl.BLOCK)
        except Exception as e:  # noqa: BLE001 - the session is closing or the router gone: the drone asks
            LOG.debug("stored push %s failed: %s", key, e)

    def _on_presence(self, sample) -> None:
        key = str(sample.key_expr)
        online = sample.kind == self._zenoh.SampleKind.PUT
        try:
            k = wire.parse_key(key)
            LOG.info("drone %s/%s %s (mission %s)", k.fleet, k.drone, "online" if online else "offline", k.mission)
        except InputError:
            LOG.info("presence %s: %s", "online" if online else "offline", key)

    # ------------------------------------------------------------------ results

    def publish(self, mission_key: tuple[str, str, str], topic: str, record: dict) -> None:
        """Put a result on the mission's own key (congestion control BLOCK except progress)."""
        key = wire.key_expr(*mission_key, topic)
        cc = self._zenoh.CongestionControl.DROP if topic == "result/progress" else self._zenoh.CongestionControl.BLOCK
        self.session.put(key, wire.encode(topic, record, key=key), congestion_control=cc)

    def _worker(self, m: Mission) -> MissionWorker | None:
        """The mission's worker, started on first use; None when ``m`` was forgotten meanwhile (a newer read of
        the mission has or gets its own)."""
        with self._lock:
            if m.forgotten:
                return None
            w = self.workers.get(m.key)
            if w is None or w.m is not m:
                w = MissionWorker(self, m)
                self.workers[m.key] = w
                w.start()
            return w

    def settled(self, w: MissionWorker) -> None:
        """A worker found its mission settled (:attr:`StationConfig.forget_after`): forget it on the ingest
        thread, between two messages."""
        self._settled.put((w, w.m.generation))

    def _forget_settled(self) -> None:
        """Forget the missions whose workers found them settled, unless a message came since (checked under the
        mission's lock; an ingest thread holding the forgotten state reads it back: :meth:`Mission.add`)."""
        while True:
            try:
                w, generation = self._settled.get_nowait()
            except queue.Empty:
                return
            m = w.m
            with self._lock, m.lock:  # no message is being added to it meanwhile (Mission.add holds its lock)
                if self.workers.get(m.key) is not w or m.generation != generation:
                    continue
                del self.workers[m.key]
                self.store.forget(m.key)
                m.forgotten = True
            m.mark_settled()
            w.retired.set()
            w.wake.set()
            LOG.info("%s: settled (%d messages, state %s): out of memory until its next message", m.name,
                     len(m.stored), m.state)

    def held(self) -> str:
        """What this server holds in memory now (the memory trace's line, :mod:`shared.memtrace`)."""
        return (f"inbox {self._inbox.qsize()} messages, {len(self.store.loaded())} missions in memory, "
                f"{sum(w.is_alive() for w in list(self.workers.values()))} mission workers")

    def serve_forever(self) -> None:
        while not self.stop.wait(0.5):
            pass


def alignment_due(keyframes: int, views: int, aligned_at: int, failed_at: tuple[int, int] | None,
                  every: int) -> bool:
    """Whether a mission's next provisional alignment is due: ``every`` keyframes past the last one that landed
    (``aligned_at``), unless the last try failed on these very keyframes and views (``failed_at``); it is tried
    again once either has grown, so a failure on the first keyframes alone, before their attached frames
    arrived, is retried when they do."""
    return keyframes - aligned_at >= every and (keyframes, views) != failed_at


class MissionWorker(threading.Thread):
    """One mission: keep its dataset current, work in flight, run the reconstruction once complete."""

    def __init__(self, station: Station, m: Mission) -> None:
        super().__init__(name=f"mission-{m.name}", daemon=True)
        self.station, self.m = station, m
        self.wake = threading.Event()
        self.cfg = station.cfg.run_config(m)
        self.run_dir = m.root / "run"
        self.done_flag = m.root / "run" / ".done"
        self._kf_at_align = 0  # keyframes at the last provisional alignment that succeeded
        # (keyframes, views) at the last one that failed: tried again once either has grown (a failure on the first
        # keyframes' views alone, before their attached frames arrived, was never retried while the keyframe count
        # stood still, so nothing trained in flight; tests/test_station.py caught it once in CI)
        self._failed_at: tuple[int, int] | None = None
        self._aligned = 0  # provisional alignments so far
        self._waits = ""  # why the in-flight work last waited
        self._scene: tuple[int, object] | None = None  # (alignment number, its training scene)
        self._tables_t = 0.0
        self._dataset_t = 0.0
        self._finished_seen: float | None = None
        self._progress = {"stage": "waiting", "done": 0, "total": len(STAGES), "message": ""}
        self._beat = {"stage": "select", "t": time.time(), "msg": ""}
        self._splat_sent = False
        self._last_pass = 0.0
        self.retired = threading.Event()  # set by the station when it forgot this mission: the thread ends
        self._idle = (m.generation, time.monotonic())  # the generation last seen and since when
        self._asked = -1  # the generation the station was last told settled at

    def progress(self, stage: str, done: int, total: int, message: str) -> None:
        self._progress = {"stage": stage, "done": int(done), "total": int(total), "message": message[:500]}
        self.station.publish(self.m.key, "result/progress", {**self._progress, "stamp": time.time()})

    def settled(self) -> bool:
        """No message for ``forget_after`` s, the dataset written and (reconstructing) the results sent (its done
        flag) or the mission aborted."""
        m = self.m
        if m.generation != self._idle[0]:
            self._idle = (m.generation, time.monotonic())
            return False
        if time.monotonic() - self._idle[1] < self.station.cfg.forget_after or not m.written():
            return False
        return self.station.cfg.store_only or m.state == "aborted" or self.done_flag.is_file()

    def run(self) -> None:
        m = self.m
        while not self.station.stop.is_set() and not self.retired.is_set():
            self.wake.wait(timeout=1.0)
            self.wake.clear()
            if self.retired.is_set():
                return
            if self._asked != m.generation and self.settled():
                self._asked = m.generation
                self.station.settled(self)
            final = False  # an error of the final run fails the mission; one of the in-flight work waits
            try:
                # the dataset at most every DATASET_EVERY s and the Parquet tables every 5 s while messages stream
                # in (both on every wake once the drone has landed): each rewrite costs the whole mission's size
                flown = m.state in ("landed", "finished", "aborted")
                tables = time.time() - self._tables_t > 5.0 or flown
                if flown or time.time() - self._dataset_t >= DATASET_EVERY:
                    self._dataset_t = time.time()
                    if m.write_dataset(tables=tables) and tables:
                        self._tables_t = time.time()
                if self.done_flag.is_file() or self.station.cfg.store_only:
                    continue
                if m.state == "finished":
                    self._finished_seen = self._finished_seen or time.time()
                    waited = time.time() - self._finished_seen
                    if m.complete() or waited > self.station.cfg.complete_timeout:
                        final = True
                        self.finish(incomplete=not m.complete())
                        continue
                    self.progress("waiting", 0, len(STAGES),
                                  f"finished; waiting for {len(m.missing())} missing seqs ({waited:.0f} s)")
                elif m.state == "aborted":
                    continue
                elif self.station.cfg.in_flight and time.time() - self._last_pass > 1.0:
                    self.in_flight()
                    self._last_pass = time.time()
            except InputError as e:
                if not final:  # in flight, not enough yet (e.g. fewer than 2 keyframes): wait for more
                    if str(e) != self._waits:  # each reason once, not once a second
                        self._waits = str(e)
                        LOG.info("%s: in-flight work waits: %s", m.name, e)
                    continue
                LOG.error("%s: failed: %s", m.name, e)  # the final run: the data cannot make a splat; said once
                self.failed(str(e))
            except Exception as e:  # noqa: BLE001 - the mission failed, the server goes on
                LOG.exception("%s: failed: %s", m.name, e)
                if not final:
                    continue  # in-flight work failed: the final run will say more
                self.failed(f"{type(e).__name__}: {e}")

    def failed(self, reason: str) -> None:
        """The final run failed: tell the drone (progress ``failed``, a summary with the error) and never retry."""
        m = self.m
        self.progress("failed", 0, len(STAGES), reason)
        self.station.publish(m.key, "result/summary", {"text": json.dumps({"error": reason, "mission": {
            "fleet": m.fleet, "drone": m.drone, "mission": m.mission}})})
        self.done_flag.parent.mkdir(parents=True, exist_ok=True)
        self.done_flag.write_text(json.dumps({"failed": reason}))

    # ------------------------------------------------------------------ in flight

    def in_flight(self) -> None:
        """The stage functions on the views so far: pair graph, every new pair's pointmaps, every
        ``points_every`` keyframes a provisional alignment whose cloud goes out on ``result/points``, and when
        no pair waits, ``train_steps`` steps of the in-flight model on the views aligned so far, which the final
        train stage starts from (:func:`server.pipeline.train_in_flight`)."""
        from flows.summary import selector
        from shared.config import write_config

        m, cfg, run_dir = self.m, self.cfg, self.run_dir
        if len(m.keyframe_indices()) < 2:
            return
        m.write_dataset(tables=False)  # the views stored so far (the loop rewrites it at most once a second)
        with self.station.heavy:
            if not (run_dir / "config.json").is_file():  # the in-flight files are made with these settings too
                run_dir.mkdir(parents=True, exist_ok=True)
                write_config(cfg, run_dir)
            ds = pipeline.open_run_dataset(cfg)
            route, _ = pipeline.resolve(cfg, ds)
            pipeline.select(cfg, run_dir, selector=selector)
            from shared.pairs import PairSet

            ps = PairSet.load(run_dir / "pairs.json")
            files, new = [], 0
            if route == "pointmaps":
                for i, j in ps.pairs:
                    if self.station.stop.is_set() or self.wake.is_set() and m.state == "finished":
                        return
                    before = pipeline.pointmap_path(cfg, run_dir, ds, ps.keyframes[i], ps.keyframes[j]).is_file()
                    files.append(pipeline.pointmap(cfg, run_dir, i, j))
                    new += not before
            nkf = len(m.keyframe_indices())
            self.progress("in flight", len(files), len(ps.pairs),
                          f"{nkf} keyframes, {len(ds)} views; pointmaps of {len(files)}/{len(ps.pairs)} pairs "
                          f"({new} new)" if route == "pointmaps" else f"{nkf} keyframes; route {route}: "
                          "the pair work runs at landing")
            due = alignment_due(nkf, len(ds), self._kf_at_align, self._failed_at, self.station.cfg.points_every)
            if due and (route != "pointmaps" or files):
                try:
                    pipeline.align(cfg, run_dir)
                except Exception:
                    self._failed_at = (nkf, len(ds))  # e.g. too few points yet: not a reason to wait points_every
                    raise
                self._kf_at_align = nkf
                self._aligned += 1
                self.send_points("provisional alignment")
            elif new == 0 and self._aligned and self.station.cfg.train_steps > 0 and pipeline.anchored(cfg, ds):
                if self.wake.is_set() and m.state == "finished":
                    return
                scene = self._scene[1] if self._scene and self._scene[0] == self._aligned else None
                done, scene = pipeline.train_in_flight(cfg, run_dir, self.station.cfg.train_steps, scene)
                self._scene = (self._aligned, scene)
                LOG.debug("%s: in-flight training: %s", m.name, done)
                self.progress("in flight", done["iterations"], cfg.train.iterations,
                              f"{nkf} keyframes; in-flight model: {done['iterations']} steps on {done['views']} "
                              f"views, {done['gaussians']} Gaussians")

    def send_points(self, stage: str) -> None:
        from shared.datasets import read_points_ply

        p = self.run_dir / "points.ply"
        if not p.is_file():
            return
        pts, cols = read_points_ply(p)
        if len(pts) > MAX_POINTS_SENT:
            keep = np.random.default_rng(0).choice(len(pts), MAX_POINTS_SENT, replace=False)
            pts, cols = pts[keep], cols[keep] if cols is not None else None
        rgb = (np.clip(cols, 0, 1) * 255).round().astype(np.uint8) if cols is not None \
            else np.full((len(pts), 3), 200, np.uint8)
        self.station.publish(self.m.key, "result/points", {"xyz": pts.astype(np.float32), "rgb": rgb,
                                                                         "stage": stage})
        LOG.info("%s: sent %d points (%s)", self.m.name, len(pts), stage)

    # ------------------------------------------------------------------ at the end

    def finish(self, incomplete: bool) -> None:
        """Run (or trigger) the mission's reconstruction, then send points, splat and summary."""
        m, cfg = self.m, self.cfg
        m.write_dataset()
        if incomplete:
            LOG.warning("%s: %d seqs never arrived within %.0f s of `finished`; reconstructing what is stored",
                        m.name, len(m.missing()), self.station.cfg.complete_timeout)
        LOG.info("%s: complete (%d keyframes, %d views); reconstruction starts", m.name, len(m.keyframe_indices()),
                 len(m.views))
        t0 = time.time()
        self._beat = {"stage": "select", "t": t0, "msg": "started", "n": None, "total": None}
        self._splat_sent = False
        stop = threading.Event()
        hb = threading.Thread(target=self.heartbeat, args=(stop,), name=f"progress-{m.name}", daemon=True)
        hb.start()
        try:
            with self.station.heavy:
                if self.station.cfg.deployment:
                    from flows.fleet import emit_mission_finished, wait_for_summary

                    emit_mission_finished(self.station.cfg, m, cfg, self.run_dir)
                    summary = wait_for_summary(self.run_dir, self.on_stage, self.station.stop)
                else:
                    summary = self._run_here()
            if summary is None:
                return
            summary = dict(summary)
            summary["mission"] = {"fleet": m.fleet, "drone": m.drone, "mission": m.mission,
                                  "complete": not incomplete, "missing_seqs": len(m.missing()),
                                  "server_seconds_after_finished": round(time.time() - t0, 3)}
            (self.run_dir / "summary.json").write_text(json.dumps(summary, indent=2))
            self._beat.update(stage="report", msg="sending results")
            self.send_results(summary)
        finally:
            stop.set()
            hb.join()
        # the last progress message, once the heartbeat has stopped: a beat of "report" could otherwise follow it
        self.progress("done", len(STAGES), len(STAGES), f"PSNR {summary.get('psnr')} dB")
        self.done_flag.write_text(json.dumps({"finished": time.time()}))
        LOG.info("%s: done in %.1f s: PSNR %s dB", m.name, time.time() - t0, summary.get("psnr"))

    def _run_here(self) -> dict:
        cfg = self.cfg
        self.run_dir.mkdir(parents=True, exist_ok=True)
        from shared.progress import _OBSERVER, observe

        token = pipeline.listen(self.on_stage)
        ptoken = observe(self.on_progress)
        try:
            if cfg.engine == "local":
                from flows.local import run_local

                return run_local(cfg, self.run_dir)
            self.station.prefect_ready.wait(timeout=180)
            from flows.pipeline import run_flow

            return run_flow(replace(cfg), self.run_dir, result_storage=self.station.cfg.result_storage)
        finally:
            _OBSERVER.reset(ptoken)
            pipeline.unlisten(token)

    def on_progress(self, desc: str, n: float, total: float | None, line: str) -> None:
        """A progress bar's update inside a stage (training iterations, pairs, views): the heartbeat's message."""
        self._beat["msg"] = line.removeprefix("[progress] ")
        self._beat["n"], self._beat["total"] = n, total

    def on_stage(self, msg: str) -> None:
        """A stage message (``"<stage>: ..."``) from the running chain: the heartbeat's stage and message."""
        stage = msg.partition(":")[0].strip()
        stage = {**pipeline.CONTRACT_NAMES, "pointmap": "pointmaps"}.get(stage, stage)
        if stage == "eval" and msg.endswith("started") and not self._splat_sent:
            self.send_trained_splat()  # the splat goes back as soon as it is trained; the evaluation follows
        changed = stage in STAGES and stage != self._beat["stage"]
        if stage in STAGES:
            if changed:
                self._beat.update(t=time.time(), n=None, total=None)
            self._beat["stage"] = stage
        self._beat["msg"] = msg
        if changed:  # at once, not only on the next heartbeat: a stage shorter than 0.5 s is still reported
            self.progress(stage, STAGES.index(stage), len(STAGES), msg)

    def heartbeat(self, stop: threading.Event) -> None:
        """``result/progress`` twice a second until ``stop``: the current stage, stages done, last message."""
        while not stop.wait(0.5):
            b = self._beat
            st = b["stage"]
            msg = f"{b['msg']} ({time.time() - b['t']:.0f} s in {st})"
            if b.get("total"):  # done/total of the stage's own work (iterations, pairs) when it reports them
                self.progress(st, int(b["n"]), int(b["total"]), msg)
            else:
                self.progress(st, STAGES.index(st) if st in STAGES else 0, len(STAGES), msg)

    def send_trained_splat(self) -> None:
        """Export the model the train stage just saved (``.cache/trained.pkl``) and send it on ``result/splat``."""
        import pickle

        from server.splat.export import save_splat

        path = pipeline.trained_path(self.run_dir)
        if not path.is_file():
            return
        with open(path, "rb") as f:
            outcome = pickle.load(f)
        save_splat(outcome.gaussians, self.run_dir / "splat.splat")
        self.send_splat("trained; evaluation follows")

    def send_splat(self, note: str) -> None:
        splat = self.run_dir / "splat.splat"
        if splat.is_file():
            data = splat.read_bytes()
            self.station.publish(self.m.key, "result/splat", {"format": "splat", "data": data,
                                                              "n_gaussians": len(data) // 32})
            self._splat_sent = True
            LOG.info("%s: sent the splat (%d Gaussians, %d bytes; %s)", self.m.name, len(data) // 32, len(data),
                     note)

    def send_results(self, summary: dict) -> None:
        key = self.m.key
        self.send_points("final alignment")
        if not self._splat_sent:
            self.send_splat("with the summary")
        self.station.publish(key, "result/summary", {"text": json.dumps(summary, default=str)})


def configure_logging(log_file: str | None) -> None:
    """Terminal and (optionally) a log file, one line each event."""
    fmt = logging.Formatter("[server %(asctime)s] %(levelname)s %(message)s", "%H:%M:%S")
    root = logging.getLogger("exploregs")
    root.setLevel(logging.INFO)
    root.propagate = False  # Prefect configures the root logger too: one line per event
    handlers: list[logging.Handler] = [logging.StreamHandler()]
    if log_file:
        Path(log_file).parent.mkdir(parents=True, exist_ok=True)
        handlers.append(logging.FileHandler(log_file))
    for h in handlers:
        h.setFormatter(fmt)
        root.addHandler(h)


def _warm_prefect(ready: threading.Event) -> None:
    """Start Prefect's API (ephemeral, or reach the configured server) before the first mission lands, so a
    mission's flow run does not wait for it after landing; flow runs wait for ``ready`` (starting the
    ephemeral API from two threads at once fails)."""
    t0 = time.perf_counter()
    try:
        from prefect.client.orchestration import get_client

        with get_client(sync_client=True) as client:
            client.api_healthcheck()
        LOG.info("Prefect API up (%.1f s)", time.perf_counter() - t0)
    except Exception as e:  # noqa: BLE001 - the flow run will try again and report
        LOG.warning("Prefect API not reachable yet: %s", e)
    finally:
        ready.set()


def run_station(cfg: StationConfig) -> int:
    """Serve until SIGINT/SIGTERM."""
    import signal

    from flows.env import configure_prefect
    from shared.config import write_config
    from shared.memtrace import start_from_env, steady_heap

    steady_heap()  # before the sessions' and the missions' threads start
    store = Path(cfg.store)
    store.mkdir(parents=True, exist_ok=True)
    write_config(cfg, store)  # this server's settings (a restart with other flags rewrites it)
    configure_prefect(store / ".prefect")
    st = Station(cfg)
    start_from_env("server", st.held)
    if cfg.run.engine == "prefect" and not cfg.deployment and not cfg.store_only:
        st.prefect_ready.clear()
        threading.Thread(target=_warm_prefect, args=(st.prefect_ready,), name="prefect-warm-up", daemon=True).start()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: st.stop.set())
    st.start()
    print(f"server ready: {cfg.server_id}", flush=True)
    try:
        st.serve_forever()
    finally:
        LOG.info("stopping: %s", st.counts)
        st.close()
    return 0
