"""Wire schemas and key expressions: every topic round-trips; malformed messages are refused by key and reason."""

import json
import math

import cv2
import numpy as np
import pyarrow as pa
import pyarrow.ipc as ipc
import pytest

from shared import wire
from shared.errors import InputError
from shared.transport import TLS, check_endpoint, open_session, zenoh_config
from shared.wire import decode, encode, key_expr, parse_key

KEY = "exploregs/f1/d1/m1/keyframe/3"


def _png(w=32, h=24, depth=False) -> bytes:
    img = np.zeros((h, w), np.uint16) + 1500 if depth else np.full((h, w, 3), 128, np.uint8)
    return cv2.imencode(".png", img)[1].tobytes()


def _keyframe(**over) -> dict:
    rec = {"seq": 7, "index": 3, "stamp": 1.5, "width": 32, "height": 24, "intrinsics": (30.0, 30.0, 15.5, 11.5),
           "c2w": np.eye(4), "encoding": "png", "image": _png()}
    rec.update(over)
    return rec


def _records() -> dict[str, dict]:
    rot = cv2.Rodrigues(np.array([0.1, -0.2, 0.3]))[0]
    c2w = np.eye(4)
    c2w[:3, :3], c2w[:3, 3] = rot, [1.0, 2.0, 3.0]
    jpg = cv2.imencode(".jpg", np.full((24, 32, 3), 90, np.uint8))[1].tobytes()
    return {
        "keyframe": _keyframe(c2w=c2w, depth=_png(depth=True), depth_scale=1000.0),
        "frame": _keyframe(encoding="jpeg", image=jpg),
        "features": {"seq": 8, "index": 3, "keypoints": np.array([[1.0, 2.0], [3.0, 4.0]], np.float32),
                     "descriptors": np.arange(64, dtype=np.uint8).reshape(2, 32), "bow_words": [5, 9],
                     "bow_weights": [0.5, 0.25]},
        "pairs": {"seq": 9, "i": [0, 1], "j": [1, 3], "score": [0.5, 0.25]},
        "telemetry": {"seq": 10, "stamp": 2.0, "position": [1.0, 2.0, 1.5], "yaw": 0.3,
                      "velocity": [0.1, 0.0, 0.0], "coverage": float("nan"), "mode": "OFFBOARD"},
        "status": {"seq": 11, "state": "finished", "n_frames": 5, "n_keyframes": 3, "n_pairs": 2, "last_seq": 11,
                   "stamp": 3.0, "message": "landed and sent"},
        "result/progress": {"stage": "train", "done": 40, "total": 400, "message": "loss 0.05", "stamp": 4.0},
        "result/points": {"xyz": np.ones((4, 3), np.float32), "rgb": np.full((4, 3), 7, np.uint8), "stage": "align"},
        "result/splat": {"format": "splat", "data": bytes(64), "n_gaussians": 2},
        "result/summary": {"text": json.dumps({"psnr": 20.0})},
        "result/refusal": {"key": KEY, "reason": "bad pose", "stamp": 5.0},
        "stored": {"start": [0, 5], "end": [3, 9], "last_seq": 11, "state": "finished"},
    }


@pytest.mark.parametrize("topic", list(wire.TOPICS))
def test_every_topic_round_trips(topic):
    rec = _records()[topic]
    back = decode(topic, encode(topic, rec))
    assert back["version"] == wire.VERSION
    for k, v in rec.items():
        got = back[k]
        if isinstance(v, np.ndarray) or isinstance(v, list | tuple) and v and isinstance(v[0], float):
            np.testing.assert_allclose(np.asarray(got, float), np.asarray(v, float))
        elif isinstance(v, float) and math.isnan(v):
            assert math.isnan(got)
        elif isinstance(v, tuple):
            assert tuple(got) == v
        else:
            assert got == v, k
    assert set(back) == set(wire.TOPICS[topic][0].names)


def test_keys_build_and_parse():
    assert key_expr("f1", "d1", "m1", "keyframe", 7) == "exploregs/f1/d1/m1/keyframe/7"
    k = parse_key("exploregs/f1/d1/m1/keyframe/7")
    assert (k.fleet, k.drone, k.mission, k.topic, k.id) == ("f1", "d1", "m1", "keyframe", "7")
    assert str(k) == "exploregs/f1/d1/m1/keyframe/7"
    assert k.with_topic("result/splat") == "exploregs/f1/d1/m1/result/splat"
    r = parse_key("exploregs/f1/d1/m1/result/progress")
    assert r.topic == "result/progress" and r.id is None
    assert parse_key("exploregs/f1/d1/m1/presence").topic == "presence"
    assert wire.pattern("keyframe") == "exploregs/*/*/*/keyframe/*"
    assert wire.pattern("stored") == "exploregs/*/*/*/stored"
    assert wire.server_presence_key("s1") == "exploregs/_server/s1/_/presence"
    for bad in ("exploregs/f1/d1/m1/nope", "exploregs/f1/d1/keyframe/3", "other/f1/d1/m1/status",
                "exploregs/f1/d1/m1/keyframe", "exploregs/f1/d1/m1/keyframe/-1", "exploregs/f1/d1/m1/status/3",
                "exploregs/f*/d1/m1/status", "exploregs/_x/d1/m1/status", "exploregs/f1/d1/m1/keyframe/3/4"):
        with pytest.raises(InputError, match="exploregs|topic|chunk"):
            parse_key(bad)
    for chunk in ("a/b", "a*", "a?", "a#", "a$", "a@", "", "x" * 65):
        with pytest.raises(InputError, match="key chunk"):
            key_expr("f", chunk, "m", "status")
    with pytest.raises(InputError, match="needs an id"):
        key_expr("f", "d", "m", "keyframe")
    with pytest.raises(InputError, match="takes no id"):
        key_expr("f", "d", "m", "status", 3)


def _refused(topic: str, rec: dict, match: str):
    with pytest.raises(InputError, match=match) as e:
        encode(topic, rec, key=KEY)
    assert KEY in str(e.value)


def test_keyframe_refusals_name_key_and_reason():
    bad_rot = np.eye(4)
    bad_rot[0, 0] = 2.0
    nan_pose = np.eye(4)
    nan_pose[0, 3] = np.nan
    mirror = np.diag([1.0, 1.0, -1.0, 1.0])
    _refused("keyframe", _keyframe(c2w=nan_pose), "non-finite")
    _refused("keyframe", _keyframe(c2w=bad_rot), "orthonormal")
    _refused("keyframe", _keyframe(c2w=mirror), "orthonormal")
    _refused("keyframe", _keyframe(intrinsics=(30.0, 30.0, 300.0, 11.5)), "intrinsics")
    _refused("keyframe", _keyframe(intrinsics=(-1.0, 30.0, 15.5, 11.5)), "intrinsics")
    _refused("keyframe", _keyframe(width=20000, height=24), "image size")
    _refused("keyframe", _keyframe(width=64, height=48, intrinsics=(30.0, 30.0, 31.5, 23.5)), "encoded image is 32x24")
    _refused("keyframe", _keyframe(image=b"GIF89a...."), "not png")
    _refused("keyframe", _keyframe(encoding="webp"), "encoding")
    _refused("keyframe", _keyframe(depth=_png(16, 16, depth=True)), "depth")
    _refused("keyframe", _keyframe(index=-2), "index")
    _refused("keyframe", {"seq": 1}, "lacks fields")


def test_other_refusals():
    r = _records()
    _refused("features", {**r["features"], "descriptors": bytes(10)}, "descriptor bytes")
    _refused("features", {**r["features"], "bow_weights": [0.5]}, "BoW words")
    _refused("pairs", {**r["pairs"], "j": [0, 3]}, "different")
    _refused("pairs", {**r["pairs"], "score": [0.5]}, "lengths")
    _refused("status", {**r["status"], "state": "crashed"}, "state")
    _refused("telemetry", {**r["telemetry"], "coverage": 1.5}, "coverage")
    _refused("telemetry", {**r["telemetry"], "position": [0.0, float("inf"), 0.0]}, "non-finite")
    _refused("result/splat", {**r["result/splat"], "n_gaussians": 3}, "Gaussians")
    _refused("result/summary", {"text": "not json"}, "JSON")
    _refused("stored", {**r["stored"], "end": [3, 4]}, "ranges")
    _refused("features", {**r["features"], "version": 2}, "version")


def test_decode_refuses_garbage_schema_mismatch_and_versions():
    with pytest.raises(InputError, match=f"{KEY}: malformed"):
        decode(KEY, b"not arrow at all")
    progress = encode("result/progress", _records()["result/progress"])
    with pytest.raises(InputError, match="does not match keyframe"):
        decode(KEY, progress)
    # a version-2 payload of the right shape, written by hand (encode refuses it)
    rec = {"version": 2, "text": "{}"}
    sink = pa.BufferOutputStream()
    with ipc.new_stream(sink, wire.SUMMARY) as w:
        w.write_batch(pa.RecordBatch.from_pylist([rec], schema=wire.SUMMARY))
    with pytest.raises(InputError, match="unknown schema version 2"):
        decode("exploregs/f/d/m/result/summary", sink.getvalue().to_pybytes())
    # two rows
    sink = pa.BufferOutputStream()
    with ipc.new_stream(sink, wire.SUMMARY) as w:
        w.write_batch(pa.RecordBatch.from_pylist([{"version": 1, "text": "{}"}] * 2, schema=wire.SUMMARY))
    with pytest.raises(InputError, match="2 rows"):
        decode("result/summary", sink.getvalue().to_pybytes())
    # a keyframe that a sender forged past encode (bad rotation) is refused on receipt too
    good = encode("keyframe", _keyframe())
    table = ipc.open_stream(pa.py_buffer(good)).read_all().to_pylist()
    table[0]["c2w"] = [2.0] + [0.0] * 4 + [1.0] + [0.0] * 4 + [1.0] + [0.0] * 4 + [1.0]
    sink = pa.BufferOutputStream()
    with ipc.new_stream(sink, wire.KEYFRAME) as w:
        w.write_batch(pa.RecordBatch.from_pylist(table, schema=wire.KEYFRAME))
    with pytest.raises(InputError, match="orthonormal"):
        decode(KEY, sink.getvalue().to_pybytes())


def test_ranges():
    assert wire.to_ranges([5, 0, 1, 2, 2, 9, 8]) == ([0, 5, 8], [2, 5, 9])
    s, e = wire.to_ranges(range(10))
    assert (s, e) == ([0], [9]) and wire.in_ranges(4, s, e) and not wire.in_ranges(10, s, e)


def test_ranges_grow_one_seq_at_a_time_as_to_ranges_gives_them():
    rng = np.random.default_rng(0)
    for _ in range(300):
        seqs = rng.integers(0, 40, rng.integers(0, 60)).tolist()  # repeats and gaps
        s, e = [], []
        for q in seqs:
            before = (list(s), list(e))
            s2, e2 = wire.add_to_ranges(s, e, q)
            assert (s, e) == before  # the old snapshot is left as it was (the queryable reads it without a lock)
            s, e = s2, e2
        assert (s, e) == wire.to_ranges(seqs)


def test_transport_config(tmp_path):
    cfg = zenoh_config("router", listen=["tcp/127.0.0.1:0"])
    assert json.loads(cfg.get_json("mode")) == "router"
    assert json.loads(cfg.get_json("scouting/multicast/enabled")) is False
    assert json.loads(cfg.get_json("scouting/gossip/enabled")) is False
    assert json.loads(cfg.get_json("transport/shared_memory/enabled")) is False  # see transport.SHARED_MEMORY
    f = tmp_path / "z.json5"
    f.write_text('{ // a comment\n mode: "peer", connect: { endpoints: ["tcp/127.0.0.1:9"] },\n'
                 ' transport: { link: { tx: { lease: 3000 } } } }\n')
    cfg = zenoh_config("client", config_file=f)
    assert json.loads(cfg.get_json("transport/link/tx/lease")) == 3000  # the file's setting kept
    assert json.loads(cfg.get_json("connect/endpoints")) == ["tcp/127.0.0.1:9"]
    assert json.loads(cfg.get_json("mode")) == "client"  # the caller's mode on top
    ca = tmp_path / "ca.pem"
    ca.write_text("x")
    cfg = zenoh_config("client", connect=["tls/127.0.0.1:7447"], tls=TLS(root_ca=str(ca)))
    assert json.loads(cfg.get_json("transport/link/tls/root_ca_certificate")) == str(ca)
    with pytest.raises(InputError, match="does not exist"):
        zenoh_config("client", tls=TLS(root_ca=str(tmp_path / "none.pem")))
    with pytest.raises(InputError, match="endpoint"):
        check_endpoint("127.0.0.1:7447")
    bad = tmp_path / "bad.json5"
    bad.write_text("{ mode: ")
    with pytest.raises(InputError, match="bad.json5"):
        zenoh_config("client", config_file=bad)


def test_two_clients_meet_through_a_router():
    import time

    from shared.procs import free_port

    ep = f"tcp/127.0.0.1:{free_port()}"
    router = open_session("router", listen=[ep])
    try:
        a, b = open_session("client", connect=[ep]), open_session("client", connect=[ep])
        got = []
        sub = b.declare_subscriber("exploregs/f/d/m/status", lambda s: got.append(decode(str(s.key_expr),
                                                                                           s.payload.to_bytes())))
        time.sleep(0.3)
        a.put("exploregs/f/d/m/status", encode("status", _records()["status"]))
        for _ in range(50):
            if got:
                break
            time.sleep(0.05)
        assert got and got[0]["state"] == "finished"
        sub.undeclare()
        a.close()
        b.close()
    finally:
        router.close()
