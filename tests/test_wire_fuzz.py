"""Fuzz every wire decoder (hypothesis): whatever arrives, :func:`shared.wire.decode` returns a validated record or
raises :class:`~shared.errors.InputError` naming the key, never anything else.

Three kinds of input per topic: random bytes; a valid message mutated (truncated, bytes flipped, bytes inserted,
spliced with another topic's message); and well-formed Arrow IPC with the topic's schema but hostile values
(nulls, NaN/infinity, extreme integers, wrong list lengths, foreign image bytes, unknown versions, 0 or 2 rows).
Keys are fuzzed too. The default suite runs a few hundred cases; ``pytest -m slow tests/test_wire_fuzz.py -s``
runs more than 10,000 and prints how many decoded and how many were refused.
"""

from __future__ import annotations

import collections
import os

import pyarrow as pa
import pyarrow.ipc as ipc
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from shared import wire
from shared.errors import InputError
from tests.test_shared_wire import _records

TOPICS = list(wire.TOPICS)
KEYS = {t: wire.key_expr("fleet1", "drone1", "m1", t, 3 if wire.TOPICS[t][1] else None) for t in TOPICS}
VALID = {t: wire.encode(t, r) for t, r in _records().items()}
ROWS = {t: ipc.open_stream(pa.py_buffer(p)).read_all().to_pylist()[0] for t, p in VALID.items()}
BLOBS = [b"", b"ply\n", bytes(32), bytes(64), ROWS["keyframe"]["image"], ROWS["frame"]["image"],
         ROWS["keyframe"]["depth"], b"\x89PNG\r\n\x1a\n" + bytes(16), b"\xff\xd8\xff\xc0" + bytes(12)]
TEXTS = ["", "{}", "[]", "null", '{"psnr": NaN}', *wire.STATES, *wire.IMAGE_ENCODINGS, *wire.SPLAT_FORMATS]
OUTCOMES: collections.Counter = collections.Counter()


def values(t: pa.DataType) -> st.SearchStrategy:
    """Hostile values of one Arrow type (null included)."""
    if pa.types.is_integer(t):
        bits, signed = t.bit_width, pa.types.is_signed_integer(t)
        lo, hi = (-(1 << (bits - 1)), (1 << (bits - 1)) - 1) if signed else (0, (1 << bits) - 1)
        return st.one_of(st.none(), st.sampled_from([lo, hi, -1, 0, 1, 2, 1 << 20]), st.integers(lo, hi))
    if pa.types.is_floating(t):
        return st.one_of(st.none(), st.floats(width=t.bit_width), st.sampled_from([0.0, -0.0, 1e300, -1e-300]))
    if pa.types.is_string(t):
        return st.one_of(st.none(), st.sampled_from(TEXTS), st.text(max_size=40))
    if pa.types.is_binary(t):
        return st.one_of(st.none(), st.sampled_from(BLOBS), st.binary(max_size=200))
    if pa.types.is_fixed_size_list(t):
        return st.one_of(st.none(), st.lists(values(t.value_type), min_size=t.list_size, max_size=t.list_size))
    if pa.types.is_list(t):
        return st.one_of(st.none(), st.lists(values(t.value_type), max_size=12))
    raise AssertionError(f"no strategy for {t}")


def ipc_bytes(schema: pa.Schema, rows: list[dict]) -> bytes:
    sink = pa.BufferOutputStream()
    with ipc.new_stream(sink, schema) as w:
        w.write_batch(pa.RecordBatch.from_pylist(rows, schema=schema))
    return sink.getvalue().to_pybytes()


@st.composite
def hostile_rows(draw, topic: str) -> bytes:
    """The topic's schema, each field either its valid value or a hostile one; sometimes 0 or 2 rows."""
    schema = wire.TOPICS[topic][0]
    row = {f.name: draw(st.one_of(st.just(ROWS[topic][f.name]), values(f.type))) for f in schema}
    if draw(st.integers(0, 3)):  # mostly a known version, so validation runs
        row["version"] = wire.VERSION
    n = draw(st.sampled_from([1, 1, 1, 1, 0, 2]))
    return ipc_bytes(schema, [row] * n)


@st.composite
def mutated(draw, topic: str) -> bytes:
    """A valid message truncated, with bytes flipped or inserted, or spliced with another topic's message."""
    data = bytearray(VALID[topic])
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(["truncate", "flip", "insert", "splice"]))
        pos = draw(st.integers(0, max(0, len(data) - 1)))
        if op == "truncate":
            del data[pos:]
        elif op == "flip" and data:
            data[pos] ^= draw(st.integers(1, 255))
        elif op == "insert":
            data[pos:pos] = draw(st.binary(min_size=1, max_size=16))
        else:
            other = VALID[draw(st.sampled_from(TOPICS))]
            data = data[:pos] + other[draw(st.integers(0, len(other))):]
    return bytes(data)


def payloads(topic: str) -> st.SearchStrategy:
    return st.one_of(st.binary(max_size=300), mutated(topic), hostile_rows(topic), hostile_rows(topic))


@st.composite
def cases(draw) -> tuple[str, bytes]:
    topic = draw(st.sampled_from(TOPICS))
    where = draw(st.sampled_from([topic, KEYS[topic]]))
    return where, draw(payloads(topic))


def check(where: str, payload: bytes) -> None:
    try:
        rec = wire.decode(where, payload)
    except InputError as e:
        assert where in str(e), f"refusal does not name {where!r}: {e}"
        OUTCOMES["refused"] += 1
        return
    # a record that decodes is one its sender could have encoded: it round-trips through encode
    topic = wire.parse_key(where).topic if where.startswith("exploregs/") else where
    wire.decode(where, wire.encode(topic, rec, key=where))
    OUTCOMES["decoded"] += 1


@st.composite
def keys(draw) -> str:
    parts = ["exploregs", *draw(st.lists(st.one_of(st.sampled_from(["f", "d", "m", "_x", "*", "", "7", "a b"]),
                                                   st.text(max_size=8)), max_size=3))]
    parts += draw(st.lists(st.sampled_from([*TOPICS, "result", "presence", "3", "-1", "x", "0" * 13]), max_size=3))
    return "/".join(parts) if draw(st.booleans()) else draw(st.text(max_size=60))


def check_key(key: str) -> None:
    try:
        k = wire.parse_key(key)
    except InputError as e:
        assert key in str(e)
        return
    assert str(k) == key  # a key that parses is one key_expr builds


FAST = settings(max_examples=300, deadline=None, database=None, suppress_health_check=list(HealthCheck))
MANY = int(os.environ.get("EXPLOREGS_FUZZ_CASES", "12000"))
SLOW = settings(max_examples=MANY, deadline=None, database=None, suppress_health_check=list(HealthCheck))


@FAST
@given(cases())
def test_decoders_refuse_or_decode(case):
    check(*case)


@FAST
@given(keys())
def test_keys_parse_or_are_refused(key):
    check_key(key)


@pytest.mark.parametrize("topic", TOPICS)
def test_every_decoder_refuses_each_kind_of_damage(topic):
    """Deterministic corners of each kind: empty, truncated, a flipped byte in every position of the header."""
    for payload in (b"", VALID[topic][:10], VALID[topic][:-1], VALID[topic] + b"x"):
        check(KEYS[topic], payload)
    data = VALID[topic]
    for pos in range(0, min(len(data), 400), 3):
        check(KEYS[topic], data[:pos] + bytes([data[pos] ^ 0xFF]) + data[pos + 1:])


@pytest.mark.slow
@SLOW
@given(cases())
def test_decoders_fuzzed_at_length(case):
    check(*case)


@pytest.mark.slow
def test_fuzz_totals(capsys):
    """Runs last in this module (pytest keeps file order): what the slow fuzzing saw."""
    total = OUTCOMES["decoded"] + OUTCOMES["refused"]
    with capsys.disabled():
        print(f"\nwire fuzzing: {total} cases, {OUTCOMES['decoded']} decoded, {OUTCOMES['refused']} refused with "
              "InputError naming the key, 0 other exceptions")
    assert total >= MANY
