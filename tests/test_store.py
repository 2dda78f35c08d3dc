"""The mission store's group commit: a message counts as stored (and is acknowledged) only once committed; a crash
before the commit loses nothing acknowledged, and the dataset's image files come back from the journal."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from server.store import MissionStore, image_name
from shared import wire
from shared.errors import InputError


def _keyframe(index: int, seq: int, topic: str = "keyframe") -> tuple[str, str, dict, bytes]:
    img = cv2.imencode(".png", np.full((24, 32, 3), index, np.uint8))[1].tobytes()
    rec = {"seq": seq, "index": index, "stamp": float(index), "width": 32, "height": 24,
           "intrinsics": (30.0, 30.0, 16.0, 12.0), "c2w": np.eye(4), "encoding": "png", "image": img}
    key = wire.key_expr("f", "d", "m", topic, index)
    payload = wire.encode(topic, rec, key)
    return topic, str(index), wire.decode(key, payload), payload


def _add(m, msg):  # noqa: ANN001, ANN202 - a test helper
    topic, ident, rec, payload = msg
    return m.add(topic, ident, rec, payload, f"{topic}/{ident}")


def test_a_message_is_stored_and_acknowledged_only_once_committed(tmp_path):
    store = MissionStore(tmp_path)
    m = store.get("f", "d", "m")
    a, b = _keyframe(0, 0), _keyframe(1, 1)
    pa_, pb = _add(m, a), _add(m, b)
    assert pa_ and pb
    assert m.ranges() == ([], [])  # accepted, not yet durable: not acknowledged
    assert not list(m.journal.glob("*/*.arrow"))
    assert _add(m, a) is False  # a re-delivery while its first copy waits for the commit is a duplicate
    with pytest.raises(InputError, match="stored already as a keyframe"):
        _add(m, _keyframe(1, 2, "frame"))
    store.commit([pa_, pb])
    assert m.ranges() == ([0], [1])
    assert sorted(p.name for p in m.journal.glob("*/*.arrow")) == ["0.arrow", "1.arrow"]
    assert not list(m.journal.glob("*/.*.tmp"))
    assert m.keyframe_indices() == [0, 1]


def test_a_crash_before_the_commit_loses_only_what_was_never_acknowledged(tmp_path):
    store = MissionStore(tmp_path)
    m = store.get("f", "d", "m")
    done = _add(m, _keyframe(0, 0))
    store.commit([done])
    _add(m, _keyframe(1, 1))  # accepted, its group never committed: the process dies here
    (m.root / image_name(0, "png")).write_bytes(b"")  # and the page cache lost an un-fsynced image
    restarted = MissionStore(tmp_path)
    again = restarted.get("f", "d", "m")
    assert again.ranges() == ([0], [0])  # the drone still holds seq 1 (never acknowledged) and sends it again
    assert not list(again.journal.glob("*/.*.tmp"))
    img = cv2.imread(str(again.root / image_name(0, "png")))
    assert img is not None and img.shape == (24, 32, 3)  # written again from the journal's bytes
    p = _add(again, _keyframe(1, 1))
    assert p
    restarted.commit([p])
    assert again.ranges() == ([0], [1])
