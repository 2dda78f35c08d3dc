"""Wire schemas (Arrow IPC) and Zenoh key expressions: the only contract between edge and server.

Every message is a one-row Arrow record batch serialised as an IPC stream (any language with Arrow reads it),
carrying ``version`` (:data:`VERSION`) and, where the edge sends it, ``seq`` (the per-mission sequence number
its spool assigns, monotonic across topics). Keys: ``exploregs/<fleet>/<drone>/<mission>/<topic>[/<id>]``
(:func:`key_expr`, :func:`parse_key`). :func:`encode` and :func:`decode` validate the content (finite,
orthonormal poses, intrinsics inside the image, size limits, known version) and refuse with
:class:`~shared.errors.InputError` naming the key and the reason. The table of topics is :data:`TOPICS`;
README's "Distributed system" section documents it. Sessions are opened in :mod:`shared.transport`.
"""

from __future__ import annotations

import bisect
import io
import json
import math
import struct
from dataclasses import dataclass

import numpy as np
import pyarrow as pa
import pyarrow.ipc as ipc

from shared.errors import InputError

PREFIX = "exploregs"
VERSION = 1
MAX_SIDE = 8192  # pixels, either image side
MIN_SIDE = 8
MAX_IMAGE_BYTES = 32 << 20
MAX_PAYLOAD_BYTES = 256 << 20
MAX_FEATURES = 100_000  # keypoints per frame; also BoW words per frame
MAX_PAIRS = 100_000  # per pairs message
MAX_POINTS = 5_000_000  # per result/points message
STATES = ("started", "flying", "landed", "finished", "aborted")
SPLAT_FORMATS = ("splat", "ply")
IMAGE_ENCODINGS = ("jpeg", "png")
_BAD_CHUNK_CHARS = set("/*?#$@ ")

_f64, _i64, _i32, _f32, _str, _bin = pa.float64(), pa.int64(), pa.int32(), pa.float32(), pa.string(), pa.binary()
_HEAD = [("version", _i32), ("seq", _i64)]

KEYFRAME = pa.schema(_HEAD + [
    ("index", _i32), ("stamp", _f64), ("width", _i32), ("height", _i32),
    ("intrinsics", pa.list_(_f64, 4)),  # fx fy cx cy, pixels of this image
    ("c2w", pa.list_(_f64, 16)),  # OpenCV camera-to-world, row-major: the vehicle's estimated (odometry) pose
    ("encoding", _str), ("image", _bin),  # encoded image bytes (jpeg/png)
    ("depth", _bin), ("depth_scale", _f64),  # 16-bit PNG depth (empty: none), PNG units per metre
])
FEATURES = pa.schema(_HEAD + [
    ("index", _i32), ("keypoints", pa.list_(_f32)),  # x0 y0 x1 y1 ... (pixels)
    ("descriptors", _bin),  # N x 32 bytes (BRIEF-256)
    ("bow_words", pa.list_(_i32)), ("bow_weights", pa.list_(_f32)),
])
PAIRS = pa.schema(_HEAD + [("i", pa.list_(_i32)), ("j", pa.list_(_i32)), ("score", pa.list_(_f32))])
TELEMETRY = pa.schema(_HEAD + [
    ("stamp", _f64), ("position", pa.list_(_f64, 3)), ("yaw", _f64), ("velocity", pa.list_(_f64, 3)),
    ("coverage", _f64),  # 0-1, simulator only; NaN when unknown
    ("mode", _str),
])
STATUS = pa.schema(_HEAD + [
    ("state", _str), ("n_frames", _i64), ("n_keyframes", _i64), ("n_pairs", _i64), ("last_seq", _i64),
    ("stamp", _f64), ("message", _str),
])
PROGRESS = pa.schema([("version", _i32), ("stage", _str), ("done", _i64), ("total", _i64), ("message", _str),
                      ("stamp", _f64)])
POINTS = pa.schema([("version", _i32), ("n", _i64), ("xyz", _bin), ("rgb", _bin), ("stage", _str)])
SPLAT = pa.schema([("version", _i32), ("format", _str), ("data", _bin), ("n_gaussians", _i64)])
SUMMARY = pa.schema([("version", _i32), ("text", _str)])
REFUSAL = pa.schema([("version", _i32), ("key", _str), ("reason", _str), ("stamp", _f64)])
STORED = pa.schema([("version", _i32), ("start", pa.list_(_i64)), ("end", pa.list_(_i64)),  # inclusive ranges
                    ("last_seq", _i64), ("state", _str)])  # server's view: last_seq of the status (-1: none)

# topic -> (schema, has an id, direction); the direction is "edge" (edge -> server) or "server"
TOPICS: dict[str, tuple[pa.Schema, bool, str]] = {
    "keyframe": (KEYFRAME, True, "edge"),
    "frame": (KEYFRAME, True, "edge"),
    "features": (FEATURES, True, "edge"),
    "pairs": (PAIRS, True, "edge"),
    "telemetry": (TELEMETRY, True, "edge"),
    "status": (STATUS, False, "edge"),
    "result/progress": (PROGRESS, False, "server"),
    "result/points": (POINTS, False, "server"),
    "result/splat": (SPLAT, False, "server"),
    "result/summary": (SUMMARY, False, "server"),
    "result/refusal": (REFUSAL, False, "server"),
    "stored": (STORED, False, "server"),  # the reply of the server's queryable
}
EDGE_TOPICS = tuple(t for t, (_, _, d) in TOPICS.items() if d == "edge")
RESULT_TOPICS = tuple(t for t in TOPICS if t.startswith("result/"))
PRESENCE = "presence"  # liveliness token topic (no payload)


# ---------------------------------------------------------------- key expressions

@dataclass(frozen=True)
class Key:
    """A parsed key expression ``exploregs/<fleet>/<drone>/<mission>/<topic>[/<id>]``."""

    fleet: str
    drone: str
    mission: str
    topic: str
    id: str | None = None

    def __str__(self) -> str:
        return key_expr(self.fleet, self.drone, self.mission, self.topic, self.id)

    @property
    def mission_key(self) -> tuple[str, str, str]:
        return (self.fleet, self.drone, self.mission)

    def with_topic(self, topic: str, item: str | int | None = None) -> str:
        """Another topic of the same mission (e.g. its result keys)."""
        return key_expr(self.fleet, self.drone, self.mission, topic, item)


def check_chunk(what: str, value: str, pattern: bool = False) -> str:
    """A fleet/drone/mission name as a key chunk: non-empty, at most 64 characters, none of ``/ * ? # $ @``."""
    if pattern and value in ("*", "**"):
        return value
    if not isinstance(value, str) or not value or len(value) > 64 or _BAD_CHUNK_CHARS & set(value) \
            or not value.isprintable() or value.startswith("_") and what != "server":
        raise InputError(f"{what} {value!r} is not a valid key chunk (1-64 printable characters, none of "
                         f"'/ * ? # $ @' or space, not starting with '_')")
    return value


def key_expr(fleet: str, drone: str, mission: str, topic: str, item: str | int | None = None,
             pattern: bool = False) -> str:
    """The key expression of a message; with ``pattern`` the parts may be ``*`` (subscriptions)."""
    if topic not in TOPICS and topic != PRESENCE and not (pattern and topic in ("*", "**")):
        raise InputError(f"unknown topic {topic!r} (known: {', '.join([*TOPICS, PRESENCE])})")
    parts = [PREFIX] + [check_chunk(w, v, pattern) for w, v in (("fleet", fleet), ("drone", drone),
                                                                 ("mission", mission))] + [topic]
    has_id = topic in TOPICS and TOPICS[topic][1]
    if item is not None:
        if not has_id:
            raise InputError(f"topic {topic!r} takes no id")
        if not (pattern and item == "*"):
            _parse_id(topic, str(item), "key")
        parts.append(str(item))
    elif has_id and not pattern:
        raise InputError(f"topic {topic!r} needs an id")
    return "/".join(parts)


def pattern(topic: str = "**", fleet: str = "*", drone: str = "*", mission: str = "*") -> str:
    """A subscription pattern over every mission (``*`` parts), e.g. ``pattern("keyframe")``."""
    if topic in TOPICS and TOPICS[topic][1]:
        return key_expr(fleet, drone, mission, topic, "*", pattern=True)
    return key_expr(fleet, drone, mission, topic, pattern=True)


def _parse_id(topic: str, item: str, key: str) -> int:
    if not item.isdigit() or len(item) > 12:
        raise InputError(f"{key}: id {item!r} of topic {topic!r} is not a non-negative integer")
    return int(item)


def parse_key(key: str) -> Key:
    """A received key expression -> :class:`Key`; anything else raises InputError naming the key."""
    parts = str(key).split("/")
    if len(parts) < 5 or parts[0] != PREFIX:
        raise InputError(f"{key}: not an ExploreGS key (exploregs/<fleet>/<drone>/<mission>/<topic>[/<id>])")
    for what, v in zip(("fleet", "drone", "mission"), parts[1:4], strict=True):
        try:
            check_chunk(what, v)
        except InputError as e:
            raise InputError(f"{key}: {e}") from None
    rest = parts[4:]
    if len(rest) >= 2 and "/".join(rest[:2]) in TOPICS:
        topic, tail = "/".join(rest[:2]), rest[2:]
    else:
        topic, tail = rest[0], rest[1:]
    if topic not in TOPICS and topic != PRESENCE:
        raise InputError(f"{key}: unknown topic {topic!r}")
    has_id = topic in TOPICS and TOPICS[topic][1]
    if has_id and len(tail) != 1 or not has_id and tail:
        raise InputError(f"{key}: topic {topic!r} {'needs one id' if has_id else 'takes no id'}")
    item = str(_parse_id(topic, tail[0], key)) if has_id else None
    return Key(parts[1], parts[2], parts[3], topic, item)


def server_presence_key(server_id: str) -> str:
    """The liveliness token a server declares: ``exploregs/_server/<server_id>/_/presence``."""
    return f"{PREFIX}/_server/{check_chunk('server', server_id)}/_/{PRESENCE}"


def sent_attachment(t: float) -> bytes:
    """The attachment an edge puts on each message: its publish time (the sender's wall clock, float64 seconds)."""
    return struct.pack("<d", t)


def sent_time(attachment) -> float | None:  # noqa: ANN001 - a zenoh ZBytes or None
    """The publish time of :func:`sent_attachment`, or None for a message without one (or another attachment)."""
    raw = attachment.to_bytes() if attachment is not None else b""
    return struct.unpack("<d", raw)[0] if len(raw) == 8 else None


# ---------------------------------------------------------------- encode / decode

def _arrays_to_lists(topic: str, rec: dict) -> dict:
    out = dict(rec)
    if topic in ("keyframe", "frame"):
        out["c2w"] = np.asarray(rec["c2w"], float).reshape(-1).tolist()
        out["intrinsics"] = [float(v) for v in rec["intrinsics"]]
        out.setdefault("depth", b"")
        out.setdefault("depth_scale", 1000.0)
    elif topic == "features":
        out["keypoints"] = np.asarray(rec["keypoints"], np.float32).reshape(-1).tolist()
        out["descriptors"] = np.ascontiguousarray(rec["descriptors"], np.uint8).tobytes() \
            if not isinstance(rec["descriptors"], bytes | bytearray) else bytes(rec["descriptors"])
        out["bow_words"] = np.asarray(rec["bow_words"], np.int64).reshape(-1).tolist()
        out["bow_weights"] = np.asarray(rec["bow_weights"], np.float32).reshape(-1).tolist()
    elif topic == "pairs":
        for f, dt in (("i", np.int64), ("j", np.int64), ("score", np.float32)):
            out[f] = np.asarray(rec[f], dt).reshape(-1).tolist()
    elif topic == "telemetry":
        out["position"] = np.asarray(rec["position"], float).reshape(-1).tolist()
        out["velocity"] = np.asarray(rec["velocity"], float).reshape(-1).tolist()
    elif topic == "result/points":
        xyz = np.ascontiguousarray(rec["xyz"], np.float32).reshape(-1, 3)
        out["xyz"], out["n"] = xyz.tobytes(), len(xyz)
        out["rgb"] = np.ascontiguousarray(rec["rgb"], np.uint8).reshape(-1, 3).tobytes()
        out.setdefault("stage", "")
    elif topic == "result/progress":
        out.setdefault("stamp", 0.0)
    elif topic == "result/refusal":
        out.setdefault("stamp", 0.0)
    elif topic == "stored":
        out["start"] = [int(v) for v in rec["start"]]
        out["end"] = [int(v) for v in rec["end"]]
    out.setdefault("version", VERSION)
    return out


def encode(topic: str, record: dict, key: str | None = None) -> bytes:
    """One record -> Arrow IPC bytes, validated as :func:`decode` will (so a sender cannot emit what is refused).

    Array fields may be numpy arrays: ``c2w`` (4x4), ``keypoints`` (Nx2), ``descriptors`` (Nx32 uint8),
    ``xyz``/``rgb`` (Nx3); ``version`` defaults to :data:`VERSION`.
    """
    where = key or topic
    schema = _schema(topic, where)
    missing = [f.name for f in schema if f.name not in record and f.name != "version"
               and f.name not in _DEFAULTED.get(topic, ())]
    if missing:
        raise InputError(f"{where}: message lacks fields {missing}")
    rec = _arrays_to_lists(topic, record)
    try:
        batch = pa.RecordBatch.from_pylist([{f.name: rec[f.name] for f in schema}], schema=schema)
    except (pa.ArrowInvalid, pa.ArrowTypeError, TypeError, ValueError, OverflowError) as e:
        raise InputError(f"{where}: message does not fit the {topic} schema: {e}") from e
    _validate(topic, batch.to_pylist()[0], where)
    sink = io.BytesIO()
    with ipc.new_stream(sink, schema) as w:
        w.write_batch(batch)
    return sink.getvalue()


_DEFAULTED = {"keyframe": ("depth", "depth_scale"), "frame": ("depth", "depth_scale"),
              "result/points": ("n", "stage"), "result/progress": ("stamp",), "result/refusal": ("stamp",)}


def _schema(topic: str, where: str) -> pa.Schema:
    if topic not in TOPICS:
        raise InputError(f"{where}: no schema for topic {topic!r}")
    return TOPICS[topic][0]


def decode(topic_or_key: str, payload: bytes | bytearray | memoryview) -> dict:
    """Arrow IPC bytes -> one validated record. ``topic_or_key`` is a topic or a full key (named in errors).

    Array fields come back as numpy: ``c2w`` (4x4 float64), ``keypoints`` (Nx2 float32), ``descriptors``
    (Nx32 uint8), ``xyz`` (Nx3 float32), ``rgb`` (Nx3 uint8). Anything malformed raises InputError.
    """
    where = str(topic_or_key)
    topic = parse_key(where).topic if where.startswith(PREFIX + "/") else where
    schema = _schema(topic, where)
    data = bytes(payload)
    if len(data) > MAX_PAYLOAD_BYTES:
        raise InputError(f"{where}: payload of {len(data)} bytes exceeds {MAX_PAYLOAD_BYTES}")
    try:
        table = ipc.open_stream(pa.py_buffer(data)).read_all()
        table.validate(full=True)  # offsets, lengths, UTF-8: before any value is read
        names = table.schema.names
    except (pa.ArrowException, OSError, ValueError) as e:  # ValueError covers a field name that is not UTF-8
        raise InputError(f"{where}: malformed message ({len(data)} bytes, not an Arrow IPC stream): {e}") from e
    if "version" in names and table.num_rows >= 1:
        v = table.column("version")[0].as_py()
        if v != VERSION:
            raise InputError(f"{where}: unknown schema version {v!r} (this build reads version {VERSION})")
    if not table.schema.equals(schema):
        raise InputError(f"{where}: schema {table.schema.names} does not match {topic} {schema.names}")
    if table.num_rows != 1:
        raise InputError(f"{where}: {table.num_rows} rows, expected 1")
    rec = table.to_pylist()[0]
    _validate(topic, rec, where)
    if topic in ("keyframe", "frame"):
        rec["c2w"] = np.asarray(rec["c2w"], float).reshape(4, 4)
    elif topic == "features":
        rec["keypoints"] = np.asarray(rec["keypoints"], np.float32).reshape(-1, 2)
        rec["descriptors"] = np.frombuffer(rec["descriptors"], np.uint8).reshape(-1, 32)
    elif topic == "result/points":
        rec["xyz"] = np.frombuffer(rec["xyz"], np.float32).reshape(-1, 3)
        rec["rgb"] = np.frombuffer(rec["rgb"], np.uint8).reshape(-1, 3)
    return rec


# ---------------------------------------------------------------- validation

def _finite(where: str, name: str, values) -> None:
    if values is None or any(v is None for v in values) or \
            not np.isfinite(np.asarray(values, np.float64)).all():  # numpy: a feature list holds thousands
        raise InputError(f"{where}: {name} has missing or non-finite values")


def _nonneg_int(where: str, rec: dict, *names: str) -> None:
    for n in names:
        if rec[n] is None or rec[n] < 0:
            raise InputError(f"{where}: {n} {rec[n]!r} must be a non-negative integer")


_LAST_ROW = np.array([0.0, 0.0, 0.0, 1.0])


def check_pose(where: str, c2w) -> None:
    """A camera-to-world 4x4: finite, last row (0 0 0 1), rotation orthonormal with determinant +1."""
    m = np.asarray(c2w, float).reshape(4, 4)
    if not np.all(np.isfinite(m)):
        raise InputError(f"{where}: pose c2w has non-finite values")
    if float(np.abs(m[3] - _LAST_ROW).max()) > 1e-6:
        raise InputError(f"{where}: pose c2w's last row is {m[3].tolist()}, not [0, 0, 0, 1]")
    r = m[:3, :3]
    err = float(np.abs(r.T @ r - np.eye(3)).max())
    if err > 1e-4 or np.linalg.det(r) <= 0:
        raise InputError(f"{where}: pose rotation is not orthonormal with det +1 (|R^T R - I| = {err:.2g})")
    if float(np.abs(m[:3, 3]).max()) > 1e6:
        raise InputError(f"{where}: pose translation {m[:3, 3].tolist()} is beyond 1e6 m")


def _image_header_size(data: bytes) -> tuple[str, tuple[int, int] | None]:
    """(encoding, (width, height) or None) from the magic bytes; PNG's IHDR gives the size."""
    if data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) >= 24:
        return "png", (int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big"))
    if data[:2] == b"\xff\xd8":
        return "jpeg", _jpeg_size(data)
    return "", None


def _jpeg_size(data: bytes) -> tuple[int, int] | None:
    i = 2
    while i + 9 < len(data):
        if data[i] != 0xFF:
            return None
        marker = data[i + 1]
        if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:
            i += 2
            continue
        seg = int.from_bytes(data[i + 2:i + 4], "big")
        if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):
            return int.from_bytes(data[i + 7:i + 9], "big"), int.from_bytes(data[i + 5:i + 7], "big")
        i += 2 + seg
    return None


def _validate_keyframe(rec: dict, where: str) -> None:
    _nonneg_int(where, rec, "index", "seq")
    w, h = rec["width"], rec["height"]
    if not (MIN_SIDE <= w <= MAX_SIDE and MIN_SIDE <= h <= MAX_SIDE):
        raise InputError(f"{where}: image size {w}x{h} outside {MIN_SIDE}-{MAX_SIDE} pixels a side")
    _finite(where, "stamp", [rec["stamp"]])
    _finite(where, "intrinsics", rec["intrinsics"])
    fx, fy, cx, cy = rec["intrinsics"]
    if not (fx > 0 and fy > 0 and 0 <= cx <= w and 0 <= cy <= h and fx < 100 * max(w, h)):
        raise InputError(f"{where}: intrinsics fx={fx} fy={fy} cx={cx} cy={cy} do not fit a {w}x{h} image")
    check_pose(where, rec["c2w"])
    img = rec["image"]
    if rec["encoding"] not in IMAGE_ENCODINGS:
        raise InputError(f"{where}: image encoding {rec['encoding']!r} is not one of {IMAGE_ENCODINGS}")
    if not img or len(img) > MAX_IMAGE_BYTES:
        raise InputError(f"{where}: image of {len(img or b'')} bytes (1 to {MAX_IMAGE_BYTES} allowed)")
    enc, size = _image_header_size(img)
    if enc != rec["encoding"]:
        raise InputError(f"{where}: image bytes are not {rec['encoding']} (magic {img[:4]!r})")
    if size is not None and size != (w, h):
        raise InputError(f"{where}: encoded image is {size[0]}x{size[1]}, message says {w}x{h}")
    if rec["depth"]:
        denc, dsize = _image_header_size(rec["depth"])
        if denc != "png" or dsize != (w, h):
            raise InputError(f"{where}: depth must be a {w}x{h} 16-bit PNG (got {denc or 'unknown'} {dsize})")
        if len(rec["depth"]) > MAX_IMAGE_BYTES:
            raise InputError(f"{where}: depth of {len(rec['depth'])} bytes exceeds {MAX_IMAGE_BYTES}")
        if not (rec["depth_scale"] is not None and math.isfinite(rec["depth_scale"]) and rec["depth_scale"] > 0):
            raise InputError(f"{where}: depth_scale {rec['depth_scale']!r} must be positive")


def _validate_features(rec: dict, where: str) -> None:
    _nonneg_int(where, rec, "index", "seq")
    kp = rec["keypoints"]
    if len(kp) % 2 or len(kp) // 2 > MAX_FEATURES:
        raise InputError(f"{where}: {len(kp)} keypoint coordinates (pairs x y, at most {MAX_FEATURES} points)")
    _finite(where, "keypoints", kp)
    if kp and min(kp) < -1:
        raise InputError(f"{where}: keypoints lie at negative pixels")
    if len(rec["descriptors"]) != 32 * (len(kp) // 2):
        raise InputError(f"{where}: {len(rec['descriptors'])} descriptor bytes for {len(kp) // 2} keypoints "
                         f"(32 each)")
    if len(rec["bow_words"]) != len(rec["bow_weights"]) or len(rec["bow_words"]) > MAX_FEATURES:
        raise InputError(f"{where}: {len(rec['bow_words'])} BoW words but {len(rec['bow_weights'])} weights")
    if any(v is None or v < 0 for v in rec["bow_words"]):
        raise InputError(f"{where}: BoW word ids must be non-negative")
    _finite(where, "bow_weights", rec["bow_weights"])


def _validate_pairs(rec: dict, where: str) -> None:
    _nonneg_int(where, rec, "seq")
    i, j, s = rec["i"], rec["j"], rec["score"]
    if not (len(i) == len(j) == len(s)) or len(i) > MAX_PAIRS:
        raise InputError(f"{where}: pair lists i/j/score have lengths {len(i)}/{len(j)}/{len(s)} "
                         f"(equal, at most {MAX_PAIRS})")
    if any(a is None or b is None or a < 0 or b < 0 or a == b for a, b in zip(i, j, strict=True)):
        raise InputError(f"{where}: pairs must join two different non-negative frame indices")
    _finite(where, "score", s)


def _validate_telemetry(rec: dict, where: str) -> None:
    _nonneg_int(where, rec, "seq")
    _finite(where, "stamp/position/yaw/velocity", [rec["stamp"], *rec["position"], rec["yaw"], *rec["velocity"]])
    c = rec["coverage"]
    if c is None or not math.isnan(c) and not 0 <= c <= 1:
        raise InputError(f"{where}: coverage {c!r} must be in [0, 1] or NaN")


def _validate_status(rec: dict, where: str) -> None:
    _nonneg_int(where, rec, "seq", "n_frames", "n_keyframes", "n_pairs")
    if rec["state"] not in STATES:
        raise InputError(f"{where}: state {rec['state']!r} is not one of {STATES}")
    if rec["last_seq"] is None or rec["last_seq"] < -1:
        raise InputError(f"{where}: last_seq {rec['last_seq']!r} must be >= -1")
    _finite(where, "stamp", [rec["stamp"]])


def _validate_points(rec: dict, where: str) -> None:
    n = rec["n"]
    if n is None or not 0 <= n <= MAX_POINTS or len(rec["xyz"]) != 12 * n or len(rec["rgb"]) != 3 * n:
        raise InputError(f"{where}: {n} points need {12 * (n or 0)} xyz and {3 * (n or 0)} rgb bytes "
                         f"(got {len(rec['xyz'])}, {len(rec['rgb'])}; at most {MAX_POINTS} points)")
    if n and not np.all(np.isfinite(np.frombuffer(rec["xyz"], np.float32))):
        raise InputError(f"{where}: points have non-finite coordinates")


def _validate_splat(rec: dict, where: str) -> None:
    if rec["format"] not in SPLAT_FORMATS:
        raise InputError(f"{where}: splat format {rec['format']!r} is not one of {SPLAT_FORMATS}")
    n, data = rec["n_gaussians"], rec["data"]
    if n is None or n < 0 or rec["format"] == "splat" and len(data) != 32 * n:
        raise InputError(f"{where}: {len(data)} bytes for {n} Gaussians of format {rec['format']}")
    if rec["format"] == "ply" and not data.startswith(b"ply"):
        raise InputError(f"{where}: splat data is not a PLY file")


def _validate_summary(rec: dict, where: str) -> None:
    try:
        if not isinstance(json.loads(rec["text"]), dict):
            raise ValueError("not a JSON object")
    except (TypeError, ValueError) as e:
        raise InputError(f"{where}: summary text is not a JSON object: {e}") from None


def _validate_progress(rec: dict, where: str) -> None:
    if rec["done"] is None or rec["total"] is None or rec["done"] < 0 or rec["total"] < 0:
        raise InputError(f"{where}: progress done/total must be non-negative")


def _validate_stored(rec: dict, where: str) -> None:
    s, e = rec["start"], rec["end"]
    if len(s) != len(e) or any(a is None or b is None or a < 0 or b < a for a, b in zip(s, e, strict=True)):
        raise InputError(f"{where}: stored ranges must be pairs start <= end, non-negative")


_VALIDATORS = {"keyframe": _validate_keyframe, "frame": _validate_keyframe, "features": _validate_features,
               "pairs": _validate_pairs, "telemetry": _validate_telemetry, "status": _validate_status,
               "result/points": _validate_points, "result/splat": _validate_splat,
               "result/summary": _validate_summary, "result/progress": _validate_progress,
               "stored": _validate_stored}


def _validate(topic: str, rec: dict, where: str) -> None:
    nulls = [n for n, v in rec.items() if v is None or isinstance(v, list) and any(x is None for x in v)]
    if nulls:  # no field of any topic is optional: a null is a malformed message, refused before the checks
        raise InputError(f"{where}: null values in {nulls}")
    if rec.get("version") != VERSION:
        raise InputError(f"{where}: unknown schema version {rec.get('version')!r} (this build reads {VERSION})")
    check = _VALIDATORS.get(topic)
    if check is not None:
        check(rec, where)


def warm_up() -> None:
    """Encode and decode one message now: pyarrow loads pandas on its first conversion from Python objects (~0.4 s
    of CPU), which a process should pay before it says it is ready, not on its first message or query."""
    decode("stored", encode("stored", {"start": [0], "end": [0], "last_seq": -1, "state": "unknown"}))


# ---------------------------------------------------------------- seq ranges (the acknowledgement)

def to_ranges(seqs) -> tuple[list[int], list[int]]:
    """Sorted seqs -> inclusive ranges (starts, ends): {0,1,2,5} -> ([0, 5], [2, 5])."""
    starts: list[int] = []
    ends: list[int] = []
    for s in sorted({int(v) for v in seqs}):
        if ends and s == ends[-1] + 1:
            ends[-1] = s
        else:
            starts.append(s)
            ends.append(s)
    return starts, ends


def add_to_ranges(starts: list[int], ends: list[int], seq: int) -> tuple[list[int], list[int]]:
    """The ranges of :func:`to_ranges` with ``seq`` added, as new lists (the old ones are left as they were, so a
    reader without a lock sees either); time linear in the number of ranges, not of seqs."""
    i = bisect.bisect_right(starts, seq)  # starts[i - 1] <= seq < starts[i]
    if i and seq <= ends[i - 1]:
        return starts, ends
    left = i > 0 and ends[i - 1] == seq - 1
    right = i < len(starts) and starts[i] == seq + 1
    if left and right:
        return starts[:i] + starts[i + 1:], ends[:i - 1] + ends[i:]
    if left:
        return list(starts), ends[:i - 1] + [seq] + ends[i:]
    if right:
        return starts[:i] + [seq] + starts[i + 1:], list(ends)
    return starts[:i] + [seq] + starts[i:], ends[:i] + [seq] + ends[i:]


def in_ranges(seq: int, starts: list[int], ends: list[int]) -> bool:
    """Whether ``seq`` lies in one of the inclusive ranges."""
    return any(a <= seq <= b for a, b in zip(starts, ends, strict=True))
