"""Wire schemas (Arrow IPC) and Zenoh key expressions: the only contract between edge and server.

Messages are single-row Arrow record batches serialised as IPC streams, so any language with Arrow reads them.
Key expressions: ``exploregs/<fleet>/<drone>/<mission>/<topic>[/<id>]``; topics are the fields of
:data:`TOPICS`. The transport itself (Zenoh sessions) lives with the code that publishes or subscribes.
"""

from __future__ import annotations

import io
from dataclasses import dataclass

import numpy as np
import pyarrow as pa
import pyarrow.ipc as ipc

from shared.errors import InputError

PREFIX = "exploregs"
TOPICS = ("keyframe", "features", "pairs", "progress", "pointcloud", "splat", "status")

KEYFRAME = pa.schema([
    ("mission", pa.string()), ("index", pa.int32()), ("name", pa.string()), ("stamp", pa.float64()),
    ("width", pa.int32()), ("height", pa.int32()), ("intrinsics", pa.list_(pa.float64(), 4)),
    ("c2w", pa.list_(pa.float64(), 16)),  # OpenCV camera-to-world, row-major; odometry prior, may be NaN
    ("encoding", pa.string()), ("image", pa.binary()),  # encoded image bytes (jpeg/png)
])
FEATURES = pa.schema([
    ("mission", pa.string()), ("index", pa.int32()), ("keypoints", pa.list_(pa.float32())),  # x0 y0 x1 y1 ...
    ("descriptors", pa.binary()),  # N x 32 bytes (BRIEF-256)
    ("bow_words", pa.list_(pa.int32())), ("bow_weights", pa.list_(pa.float32())),
])
PAIRS = pa.schema([("mission", pa.string()), ("i", pa.list_(pa.int32())), ("j", pa.list_(pa.int32())),
                   ("score", pa.list_(pa.float32()))])
PROGRESS = pa.schema([("mission", pa.string()), ("stage", pa.string()), ("done", pa.int64()),
                      ("total", pa.int64()), ("message", pa.string())])
SCHEMAS = {"keyframe": KEYFRAME, "features": FEATURES, "pairs": PAIRS, "progress": PROGRESS}


def key_expr(fleet: str, drone: str, mission: str, topic: str, item: str | int | None = None) -> str:
    """The Zenoh key expression of a message; ``*`` parts make subscription patterns."""
    if topic not in TOPICS and topic != "*":
        raise InputError(f"unknown topic {topic!r} (known: {', '.join(TOPICS)})")
    for part, v in (("fleet", fleet), ("drone", drone), ("mission", mission)):
        if not v or "/" in v or any(c in v for c in "#?$") and v != "*":
            raise InputError(f"{part} {v!r} is not a valid key chunk")
    parts = [PREFIX, fleet, drone, mission, topic] + ([str(item)] if item is not None else [])
    return "/".join(parts)


def encode(topic: str, record: dict) -> bytes:
    """One record -> Arrow IPC bytes, checked against the topic's schema."""
    schema = SCHEMAS.get(topic)
    if schema is None:
        raise InputError(f"no schema for topic {topic!r}")
    missing = [f.name for f in schema if f.name not in record]
    if missing:
        raise InputError(f"{topic} message lacks fields {missing}")
    try:
        batch = pa.RecordBatch.from_pylist([{f.name: record[f.name] for f in schema}], schema=schema)
    except (pa.ArrowInvalid, pa.ArrowTypeError, TypeError, ValueError) as e:
        raise InputError(f"{topic} message does not fit its schema: {e}") from e
    sink = io.BytesIO()
    with ipc.new_stream(sink, schema) as w:
        w.write_batch(batch)
    return sink.getvalue()


def decode(topic: str, payload: bytes) -> dict:
    """Arrow IPC bytes -> one record; a malformed payload or a schema mismatch raises InputError."""
    schema = SCHEMAS.get(topic)
    if schema is None:
        raise InputError(f"no schema for topic {topic!r}")
    try:
        table = ipc.open_stream(pa.py_buffer(bytes(payload))).read_all()
    except (pa.ArrowInvalid, OSError) as e:
        raise InputError(f"malformed {topic} message ({len(payload)} bytes): {e}") from e
    if not table.schema.equals(schema):
        raise InputError(f"{topic} message has schema {table.schema.names}, expected {schema.names}")
    if table.num_rows != 1:
        raise InputError(f"{topic} message has {table.num_rows} rows, expected 1")
    return table.to_pylist()[0]


@dataclass
class KeyframeMsg:
    """A keyframe as it travels: encoded image, intrinsics, odometry pose."""

    mission: str
    index: int
    name: str
    stamp: float
    width: int
    height: int
    intrinsics: tuple[float, float, float, float]
    c2w: np.ndarray
    image: bytes
    encoding: str = "jpeg"

    def to_bytes(self) -> bytes:
        return encode("keyframe", {**self.__dict__, "c2w": np.asarray(self.c2w, float).reshape(16).tolist(),
                                   "intrinsics": list(self.intrinsics)})

    @classmethod
    def from_bytes(cls, payload: bytes) -> KeyframeMsg:
        d = decode("keyframe", payload)
        d["c2w"] = np.asarray(d["c2w"], float).reshape(4, 4)
        d["intrinsics"] = tuple(d["intrinsics"])
        return cls(**d)
