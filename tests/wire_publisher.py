"""A small publisher speaking WIRE.md, for the server's tests: replays a mission folder as an edge would.

``python -m tests.wire_publisher --connect EP --fleet F --drone D --mission M --dataset DIR --out OUT``
sends status ``started``, then per frame in flight order a ``keyframe`` (the frames of the mission's
``pairs.json``) or a ``frame``, ORB features and the pairs whose both keyframes were sent, telemetry, and a
``finished`` status; it keeps every message (its spool, in memory) until the server's ``stored`` queryable
acknowledges it and re-publishes what is not, then waits for ``result/splat`` and ``result/summary`` and writes
them (and every refusal and progress message) into OUT. Not the product's edge (``exploregs edge``).

Faults a flaky link or a drone makes, for the server's tests: ``--duplicate N`` puts every message N times,
``--shuffle SEED`` sends them in a random order, ``--late K --late-after S`` holds the last K data messages back
until S seconds after the ``finished`` status went out, ``--clock-offset S`` is a drone whose clock is S seconds
off (every stamp it sends is wall time + S, and it times its acknowledgements by that clock too).
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from pathlib import Path

import cv2
import numpy as np
import pyarrow as pa
import pyarrow.ipc as ipc

from shared import wire
from shared.datasets import open_dataset
from shared.pairs import PairSet
from shared.transport import open_session


def forged_keyframe(index: int, seq: int) -> bytes:
    """A keyframe whose rotation is not orthonormal, written past :func:`shared.wire.encode` (which refuses it)."""
    img = cv2.imencode(".png", np.zeros((24, 32, 3), np.uint8))[1].tobytes()
    rec = {"version": 1, "seq": seq, "index": index, "stamp": 0.0, "width": 32, "height": 24,
           "intrinsics": [30.0, 30.0, 16.0, 12.0], "c2w": [2.0, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1],
           "encoding": "png", "image": img, "depth": b"", "depth_scale": 1000.0}
    sink = pa.BufferOutputStream()
    with ipc.new_stream(sink, wire.KEYFRAME) as w:
        w.write_batch(pa.RecordBatch.from_pylist([rec], schema=wire.KEYFRAME))
    return sink.getvalue().to_pybytes()


def build_messages(dataset: Path, n_frames: int | None, t0: float = 0.0) -> list[tuple[str, str | None, dict]]:
    """(topic, id, record) in sending order, seqs assigned 0.. (the last one the finished status); stamps are
    ``t0`` + 0.25 s a frame."""
    ds = open_dataset(dataset)
    n = min(len(ds), n_frames or len(ds))
    ps = PairSet.load(dataset / "pairs.json") if (dataset / "pairs.json").is_file() else None
    kf_names = set(ps.keyframes) if ps else {f.name for f in ds.frames}
    index = {f.name: k for k, f in enumerate(ds.frames)}
    pairs = [(index[ps.keyframes[i]], index[ps.keyframes[j]]) for i, j in ps.pairs] if ps else \
        [(k, k + 1) for k in range(n - 1)]
    orb = cv2.ORB_create(300)
    msgs: list[tuple[str, str | None, dict]] = []

    def add(topic: str, item, rec: dict) -> None:
        rec["seq"] = len(msgs)
        msgs.append((topic, None if item is None else str(item), rec))

    add("status", None, {"state": "started", "n_frames": 0, "n_keyframes": 0, "n_pairs": 0, "last_seq": -1,
                         "stamp": t0, "message": "test publisher"})
    sent_kf: set[int] = set()
    n_pairs = 0
    for k in range(n):
        fr = ds.frames[k]
        cam = ds.camera(k)
        raw = fr.path.read_bytes()
        enc = "png" if raw[:4] == b"\x89PNG" else "jpeg"
        depth = fr.depth_path.read_bytes() if fr.depth_path is not None else b""
        topic = "keyframe" if fr.name in kf_names else "frame"
        add(topic, k, {"index": k, "stamp": t0 + 0.25 * k, "width": cam.width, "height": cam.height,
                       "intrinsics": (cam.fx, cam.fy, cam.cx, cam.cy), "c2w": fr.c2w, "encoding": enc,
                       "image": raw, "depth": depth, "depth_scale": fr.depth_scale})
        if topic == "keyframe":
            sent_kf.add(k)
            gray = cv2.imdecode(np.frombuffer(raw, np.uint8), cv2.IMREAD_GRAYSCALE)
            kps, des = orb.detectAndCompute(gray, None)
            des = des if des is not None else np.zeros((0, 32), np.uint8)
            add("features", k, {"index": k, "keypoints": np.array([p.pt for p in kps], np.float32).reshape(-1, 2),
                                "descriptors": des, "bow_words": [], "bow_weights": []})
            new = [(i, j) for i, j in pairs if k in (i, j) and i in sent_kf and j in sent_kf]
            if new:
                n_pairs += len(new)
                add("pairs", len(msgs), {"i": [p[0] for p in new], "j": [p[1] for p in new],
                                         "score": [1.0] * len(new)})
        pos = fr.c2w[:3, 3]
        add("telemetry", len(msgs), {"stamp": t0 + 0.25 * k, "position": pos, "yaw": 0.0, "velocity": [0.0, 0.0, 0.0],
                                     "coverage": float("nan"), "mode": "replay"})
    add("status", None, {"state": "finished", "n_frames": n, "n_keyframes": len(sent_kf), "n_pairs": n_pairs,
                         "last_seq": len(msgs), "stamp": t0 + 0.25 * n, "message": "replayed"})
    return msgs


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--connect", required=True)
    ap.add_argument("--fleet", default="f1")
    ap.add_argument("--drone", default="d1")
    ap.add_argument("--mission", default="m1")
    ap.add_argument("--dataset", required=True)
    ap.add_argument("--frames", type=int, default=None)
    ap.add_argument("--rate", type=float, default=0.0, help="messages per second (0: as fast as possible)")
    ap.add_argument("--out", required=True)
    ap.add_argument("--malformed", action="store_true", help="also send a forged keyframe and garbage bytes")
    ap.add_argument("--timeout", type=float, default=300.0)
    ap.add_argument("--no-wait", action="store_true", help="leave once everything is acknowledged")
    ap.add_argument("--finish-when", default=None, metavar="PATH",
                    help="hold the finished status until PATH exists (e.g. the server's in-flight model)")
    ap.add_argument("--duplicate", type=int, default=1, help="put every message this many times")
    ap.add_argument("--shuffle", type=int, default=None, metavar="SEED", help="send the messages in a random order")
    ap.add_argument("--late", type=int, default=0, help="hold the last K data messages back until after `finished`")
    ap.add_argument("--late-after", type=float, default=3.0, help="seconds after `finished` the late ones go")
    ap.add_argument("--clock-offset", type=float, default=0.0, help="this drone's clock is off by S seconds")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)

    def clock() -> float:  # the drone's own clock
        return time.time() + a.clock_offset

    msgs = build_messages(Path(a.dataset), a.frames, clock())
    payloads = {m[2]["seq"]: (wire.key_expr(a.fleet, a.drone, a.mission, m[0], m[1]),
                              wire.encode(m[0], m[2])) for m in msgs}
    session = open_session("client", [a.connect])
    import zenoh

    token = session.liveliness().declare_token(wire.key_expr(a.fleet, a.drone, a.mission, wire.PRESENCE))
    got: dict[str, list] = {"progress": [], "refusal": [], "points": []}
    done = threading.Event()

    def on_result(sample) -> None:
        k = wire.parse_key(str(sample.key_expr))
        rec = wire.decode(k.topic, sample.payload.to_bytes())
        if k.topic == "result/summary":
            (out / "summary.json").write_text(rec["text"])
            done.set()
        elif k.topic == "result/splat":
            (out / "splat.splat").write_bytes(rec["data"])
        elif k.topic == "result/points":
            got["points"].append({"n": int(rec["n"]), "stage": rec["stage"]})
        elif k.topic == "result/refusal":
            got["refusal"].append({"key": rec["key"], "reason": rec["reason"]})
        elif k.topic == "result/progress":
            got["progress"].append({k2: rec[k2] for k2 in ("stage", "done", "total", "message", "stamp")})

    sub = session.declare_subscriber(f"{wire.PREFIX}/{a.fleet}/{a.drone}/{a.mission}/result/**", on_result)
    time.sleep(0.5)
    t0 = time.time()
    block = zenoh.CongestionControl.BLOCK
    first_put: dict[int, float] = {}  # seq -> when it first went out (the drone's clock)
    acked_at: dict[int, float] = {}  # seq -> when an acknowledgement first covered it (the drone's clock)
    seq_of = {key: seq for seq, (key, _) in payloads.items()}

    def put(key: str, data: bytes) -> None:
        if key in seq_of:
            first_put.setdefault(seq_of[key], clock())
        for _ in range(max(1, a.duplicate)):  # the publish time on the drone's clock, as the edge attaches it
            session.put(key, data, congestion_control=block, attachment=wire.sent_attachment(clock()))

    def acked() -> set[int]:
        for reply in session.get(wire.key_expr(a.fleet, a.drone, a.mission, "stored"), timeout=2.0):
            if reply.ok is not None:
                rec = wire.decode("stored", reply.ok.payload.to_bytes())
                got = {s for s0, s1 in zip(rec["start"], rec["end"], strict=True) for s in range(s0, s1 + 1)}
                now = clock()
                for s in got & set(first_put):
                    acked_at.setdefault(s, now)
                return got
        return set()

    order = sorted(payloads)
    finished = order[-1]  # the finished status
    late = [s for s in order if payloads[s][0].split("/")[4] not in ("status",)][-a.late:] if a.late else []
    order = [s for s in order if s not in set(late)]
    if a.shuffle is not None:
        import random

        random.Random(a.shuffle).shuffle(order)
    for k, seq in enumerate(order):
        while seq == finished and a.finish_when and not Path(a.finish_when).exists():
            if time.time() - t0 > a.timeout:
                print(f"timeout: {a.finish_when} never appeared", file=sys.stderr)
                return 1
            time.sleep(0.2)
        put(*payloads[seq])
        if a.malformed and k == 3:
            put(wire.key_expr(a.fleet, a.drone, a.mission, "keyframe", 9000), forged_keyframe(9000, 9000))
            put(wire.key_expr(a.fleet, a.drone, a.mission, "pairs", 9001), b"\x00garbage, not arrow")
        if a.rate:
            time.sleep(1.0 / a.rate)
    if late:
        time.sleep(a.late_after)
        for seq in late:
            put(*payloads[seq])
    resent = 0
    while True:  # the spool: re-publish what the server has not acknowledged
        missing = sorted(set(payloads) - acked())
        if not missing:
            break
        if time.time() - t0 > a.timeout:
            print(f"timeout: {len(missing)} messages never acknowledged", file=sys.stderr)
            return 1
        time.sleep(1.0)
        missing = sorted(set(payloads) - acked())
        for seq in missing:
            put(*payloads[seq])
        resent += len(missing)
    t_acked = time.time()
    ok = True
    if not a.no_wait:
        ok = done.wait(max(1.0, a.timeout - (time.time() - t0)))
        time.sleep(0.3)
    lat = [1e3 * (acked_at[s] - first_put[s]) for s in acked_at]
    (out / "publisher.json").write_text(json.dumps({
        "messages": len(payloads), "resent": resent, "acked_after_s": t_acked - t0, "summary": ok,
        "late": [payloads[s][0] for s in late], "finished_seq": finished, "clock_offset": a.clock_offset,
        "stamps": {rec["seq"]: rec["stamp"] for _, _, rec in msgs if "stamp" in rec},  # as sent, by seq
        "ack_latency_ms_p50": float(np.percentile(lat, 50)) if lat else None,
        "ack_latency_ms_max": max(lat) if lat else None,
        "t_last_sent": t_acked, "t_summary": time.time(), **got}, indent=1))
    sub.undeclare()
    token.undeclare()
    session.close()
    if not ok:
        print("timeout: no summary came back", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
