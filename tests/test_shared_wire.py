"""Wire schemas: messages round-trip; malformed ones are rejected by name."""

import numpy as np
import pytest

from shared.errors import InputError
from shared.wire import KeyframeMsg, decode, encode, key_expr


def test_keyframe_round_trip():
    m = KeyframeMsg("m1", 3, "images/000003.png", 12.5, 320, 240, (200.0, 200.0, 160.0, 120.0), np.eye(4),
                    b"\xff\xd8jpegbytes")
    back = KeyframeMsg.from_bytes(m.to_bytes())
    assert back.name == m.name and back.index == 3 and np.allclose(back.c2w, np.eye(4))
    assert back.image == m.image and back.intrinsics == m.intrinsics


def test_progress_and_pairs_round_trip():
    rec = {"mission": "m", "stage": "pointmaps", "done": 4, "total": 10, "message": "ok"}
    assert decode("progress", encode("progress", rec)) == rec
    pr = {"mission": "m", "i": [0, 1], "j": [1, 2], "score": [0.5, 0.25]}
    assert decode("pairs", encode("pairs", pr)) == pr


def test_malformed_messages_are_named():
    with pytest.raises(InputError, match="malformed progress"):
        decode("progress", b"not arrow at all")
    with pytest.raises(InputError, match="lacks fields"):
        encode("progress", {"mission": "m"})
    with pytest.raises(InputError, match="schema"):
        decode("pairs", encode("progress", {"mission": "m", "stage": "s", "done": 1, "total": 2, "message": ""}))
    with pytest.raises(InputError, match="topic"):
        key_expr("fleet", "d1", "m", "nope")
    assert key_expr("fleet", "d1", "m1", "keyframe", 7) == "exploregs/fleet/d1/m1/keyframe/7"
