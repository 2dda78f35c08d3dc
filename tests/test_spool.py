"""The edge spool: seqs across restarts, pending and re-publishing, acknowledgement, the full-spool policy."""

from __future__ import annotations

import pytest

from edge.spool import Spool
from shared.errors import InputError


def _put(sp: Spool, topic: str, size: int = 10, mission: str = "m") -> int:
    return sp.put(mission, topic, lambda seq: (f"k/{topic}/{seq}", b"x" * size))


def test_seqs_survive_a_restart_and_acks_remove(tmp_path):
    sp = Spool(tmp_path)
    sp.open_mission("f", "d", "m")
    assert [_put(sp, "keyframe"), _put(sp, "telemetry"), _put(sp, "pairs")] == [0, 1, 2]
    sp.close()
    sp = Spool(tmp_path)  # a new process: the same spool file
    sp.open_mission("f", "d", "m")
    assert _put(sp, "status") == 3 and sp.count() == 4 and sp.missions() == [("f", "d", "m")]
    sp.mark_sent(sp.pending())
    assert sp.pending() == [] and sp.count(unsent=True) == 0
    done = sp.acknowledge("m", [0, 3], [1, 3])
    assert sorted(d[0] for d in done) == [0, 1, 3] and done[0][2:] == ("keyframe", 10)
    assert sp.count() == 1 and sp.bytes == 10
    assert sp.resend_all() == 1 and [m.seq for m in sp.pending()] == [2]


def test_unacknowledged_messages_are_published_again_after_the_timeout(tmp_path):
    sp = Spool(tmp_path, resend_after=5.0)
    sp.open_mission("f", "d", "m")
    _put(sp, "keyframe")
    items = sp.pending(now=100.0)
    sp.mark_sent(items, when=100.0)
    assert sp.pending(now=104.0) == []
    again = sp.pending(now=105.5)
    assert [m.seq for m in again] == [0] and again[0].attempts == 1


def test_full_spool_drops_telemetry_then_frames_keyframes_last(tmp_path):
    warned = []
    sp = Spool(tmp_path, max_bytes=100, warn=warned.append)
    sp.open_mission("f", "d", "m")
    for t in ("keyframe", "frame", "telemetry", "keyframe", "telemetry", "frame"):
        _put(sp, t, 20)  # 120 bytes: over the cap by one message
    assert sp.dropped == {"telemetry": 1} and sp.bytes == 100
    _put(sp, "keyframe", 40)  # 140: telemetry, then the oldest frame go
    assert sp.dropped == {"telemetry": 2, "frame": 1} and sp.bytes == 100
    kept = {m.seq: m.topic for m in sp.pending()}
    assert sorted(kept.values()) == ["frame", "keyframe", "keyframe", "keyframe"] and 1 not in kept
    assert warned and "keyframes last" in warned[-1]


def test_bad_spool_is_named(tmp_path):
    (tmp_path / "spool.sqlite").write_bytes(b"not a database" * 100)
    with pytest.raises(InputError, match="spool.sqlite"):
        Spool(tmp_path)
    with pytest.raises(InputError, match="never opened"):
        _put(Spool(tmp_path / "other"), "keyframe")
