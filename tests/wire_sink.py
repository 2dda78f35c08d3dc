"""A stand-in ground station for tests and ``benchmarks/transport.py``: a storing subscriber, not the server.

    python -m tests.wire_sink --connect tcp/127.0.0.1:PORT --out DIR [--summary] [--no-push]
        [--router tcp/127.0.0.1:PORT]

Subscribes to every edge topic, validates each message with :func:`shared.wire.decode`, appends it to
``DIR/<fleet>/<drone>/<mission>/<topic>.jsonl`` (key, seq, bytes, receive time, the edge's publish time from the
attachment; flushed before it counts as stored), drops duplicates by key, pushes and answers ``.../stored`` with the
seqs stored (``--no-push``: answers only, as a server that never pushes) and declares the server presence token.
``--summary`` publishes a ``result/summary`` (and progress) once a mission's status is ``finished`` and every seq up
to its ``last_seq`` is stored, so an edge can exit 0. ``--router ENDPOINT`` also runs the Zenoh router in this
process (listening there)."""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from pathlib import Path

from shared import wire
from shared.errors import InputError
from shared.transport import open_session


class Sink:
    def __init__(self, session, out: Path, summary: bool, push: bool = True):  # noqa: ANN001
        import zenoh

        self.push = push
        self.z = zenoh
        self.s = session
        self.out = out
        self.summary = summary
        self.lock = threading.Lock()
        self.seqs: dict[tuple[str, str, str], set[int]] = {}
        self.keys: set[str] = set()
        self.status: dict[tuple[str, str, str], dict] = {}
        self.answered: set[tuple[str, str, str]] = set()
        self.decls = [session.declare_subscriber(wire.pattern(t), self.on_sample) for t in wire.EDGE_TOPICS]
        self.decls.append(session.declare_queryable(wire.pattern("stored"), self.on_query))
        self.decls.append(session.liveliness().declare_token(wire.server_presence_key("sink")))

    def on_sample(self, sample) -> None:  # noqa: ANN001
        t_recv = time.time()
        key = str(sample.key_expr)
        payload = sample.payload.to_bytes()
        t_pub = wire.sent_time(sample.attachment)
        try:
            k = wire.parse_key(key)
            rec = wire.decode(k.topic, payload)
        except InputError as e:
            print(f"sink: refused {key}: {e}", file=sys.stderr, flush=True)
            return
        ident = key if wire.TOPICS[k.topic][1] else f"{key}#{rec['seq']}"  # status: one per seq
        with self.lock:
            if ident in self.keys:
                return
            folder = self.out.joinpath(*k.mission_key)
            folder.mkdir(parents=True, exist_ok=True)
            line = {"key": key, "seq": rec["seq"], "bytes": len(payload), "t_recv": t_recv, "t_pub": t_pub}
            if k.topic == "status":
                line.update(state=rec["state"], last_seq=rec["last_seq"])
                self.status[k.mission_key] = rec
            with open(folder / f"{k.topic}.jsonl", "a") as f:
                f.write(json.dumps(line) + "\n")
                f.flush()
            self.keys.add(ident)
            self.seqs.setdefault(k.mission_key, set()).add(int(rec["seq"]))
        if self.push:  # the acknowledgement, pushed as the server does
            self.s.put(k.with_topic("stored"), self.stored(k))
        self.maybe_answer(k)

    def maybe_answer(self, k: wire.Key) -> None:
        if not self.summary:
            return
        with self.lock:
            st = self.status.get(k.mission_key)
            have = self.seqs.get(k.mission_key, set())
            if (st is None or st["state"] != "finished" or k.mission_key in self.answered
                    or not all(s in have for s in range(st["last_seq"] + 1))):
                return
            self.answered.add(k.mission_key)
            n = len(have)
        self.s.put(k.with_topic("result/progress"),
                   wire.encode("result/progress", {"stage": "stored", "done": n, "total": n, "message": "sink"}))
        text = json.dumps({"mission": k.mission, "stored": n, "note": "tests.wire_sink: storing subscriber"})
        self.s.put(k.with_topic("result/summary"), wire.encode("result/summary", {"text": text}))

    def stored(self, k: wire.Key) -> bytes:
        """The mission's ``stored`` record: what a query gets, and what is pushed after each message."""
        with self.lock:
            starts, ends = wire.to_ranges(self.seqs.get(k.mission_key, set()))
            st = self.status.get(k.mission_key)
        return wire.encode("stored", {"start": starts, "end": ends, "last_seq": st["last_seq"] if st else -1,
                                      "state": st["state"] if st else ""})

    def on_query(self, query) -> None:  # noqa: ANN001
        key = str(query.key_expr)
        try:
            k = wire.parse_key(key)
        except InputError as e:
            query.reply_err(str(e).encode())
            return
        query.reply(key, self.stored(k))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--connect", default=None)
    ap.add_argument("--router", default=None, help="also run the router, listening on this endpoint")
    ap.add_argument("--out", type=Path, default=None, help="storing folder (without: only the router runs)")
    ap.add_argument("--summary", action="store_true")
    ap.add_argument("--no-push", action="store_true", help="answer stored queries only (no acknowledgement pushed)")
    ap.add_argument("--zenoh-config", default=None, help="a Zenoh json5 config for the storing client (its TLS files)")
    a = ap.parse_args(argv)
    router = open_session("router", (), [a.router]) if a.router else None
    session = None
    if a.out is not None:
        session = open_session("client", [a.connect or a.router], config_file=a.zenoh_config)
        Sink(session, a.out, a.summary, push=not a.no_push)
    print("sink ready" if session is not None else "router ready", flush=True)
    try:
        while True:
            time.sleep(1)
    except KeyboardInterrupt:
        pass
    if session is not None:
        session.close()
    if router is not None:
        router.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
