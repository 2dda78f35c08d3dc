"""The edge's on-disk spool: every message is written here before it is published, and leaves only when the
server acknowledges it stored.

One sqlite file (``DIR/spool.sqlite``, WAL journal, ``synchronous=NORMAL``: a committed message survives the
process being killed; ``durable=True`` gives ``FULL``, which also survives a power cut at an fsync per commit).
Each message has the per-mission ``seq`` the spool assigns (monotonic across topics, kept across restarts), its
key, its encoded payload and when it was last published. :meth:`Spool.pending` lists what to publish (never
published, or published longer than ``resend_after`` seconds ago without an acknowledgement);
:meth:`Spool.acknowledge` deletes what the server's ``stored`` reply covers.

When the spool is over ``max_bytes`` the policy is: drop the oldest messages of the lowest priority first -
telemetry, then attached frames, then pairs and features, then status; keyframes last (a keyframe is dropped only
when nothing else is left) - and say so (:attr:`Spool.dropped`, and a warning through ``warn``).
"""

from __future__ import annotations

import sqlite3
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from shared.errors import InputError

# lower = kept longer when the spool is full
PRIORITY = {"keyframe": 0, "status": 1, "features": 2, "pairs": 2, "frame": 3, "telemetry": 4}

_SCHEMA = """
CREATE TABLE IF NOT EXISTS messages (
    mission TEXT NOT NULL, seq INTEGER NOT NULL, key TEXT NOT NULL, topic TEXT NOT NULL,
    priority INTEGER NOT NULL, payload BLOB NOT NULL, size INTEGER NOT NULL, created REAL NOT NULL,
    sent REAL, attempts INTEGER NOT NULL DEFAULT 0, PRIMARY KEY (mission, seq));
CREATE INDEX IF NOT EXISTS messages_pending ON messages (sent, mission, seq);
CREATE TABLE IF NOT EXISTS missions (
    mission TEXT PRIMARY KEY, fleet TEXT NOT NULL, drone TEXT NOT NULL, next_seq INTEGER NOT NULL,
    created REAL NOT NULL);
"""


@dataclass
class Spooled:
    """A message waiting for its acknowledgement."""

    mission: str
    seq: int
    key: str
    topic: str
    payload: bytes
    sent: float | None
    attempts: int


class Spool:
    """The sqlite spool (see the module docstring); thread-safe."""

    def __init__(self, folder: str | Path, max_bytes: int = 2 << 30, resend_after: float = 5.0,
                 durable: bool = False, warn: Callable[[str], None] | None = None):
        self.folder = Path(folder)
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise InputError(f"--spool {self.folder}: cannot create it: {e}") from e
        self.path = self.folder / "spool.sqlite"
        if max_bytes <= 0:
            raise InputError(f"spool size cap must be positive, got {max_bytes}")
        self.max_bytes = int(max_bytes)
        self.resend_after = float(resend_after)
        self.warn = warn or (lambda msg: None)
        self.dropped: dict[str, int] = {}
        self._lock = threading.Lock()
        try:
            self._db = sqlite3.connect(str(self.path), check_same_thread=False, isolation_level=None)
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute(f"PRAGMA synchronous={'FULL' if durable else 'NORMAL'}")
            self._db.executescript(_SCHEMA)
        except sqlite3.DatabaseError as e:
            raise InputError(f"--spool {self.path}: not a usable spool database: {e}") from e
        self.bytes = int(self._db.execute("SELECT COALESCE(SUM(size), 0) FROM messages").fetchone()[0])

    # ------------------------------------------------------------------ missions
    def open_mission(self, fleet: str, drone: str, mission: str) -> None:
        with self._lock:
            self._db.execute("INSERT OR IGNORE INTO missions VALUES (?, ?, ?, 0, ?)",
                             (mission, fleet, drone, time.time()))

    def next_seq(self, mission: str) -> int:
        """The seq the next message of ``mission`` will get."""
        row = self._db.execute("SELECT next_seq FROM missions WHERE mission = ?", (mission,)).fetchone()
        if row is None:
            raise InputError(f"spool: mission {mission!r} was never opened")
        return int(row[0])

    def missions(self) -> list[tuple[str, str, str]]:
        """(fleet, drone, mission) of every mission with messages still waiting."""
        rows = self._db.execute("SELECT DISTINCT m.fleet, m.drone, m.mission FROM missions m JOIN messages s "
                                "ON s.mission = m.mission ORDER BY m.created").fetchall()
        return [tuple(r) for r in rows]

    # ------------------------------------------------------------------ messages
    def put(self, mission: str, topic: str, encode: Callable[[int], tuple[str, bytes]]) -> int:
        """Assign the mission's next seq, ``encode(seq)`` its (key, payload), store it durably; returns the seq."""
        with self._lock:
            cur = self._db.cursor()
            cur.execute("BEGIN IMMEDIATE")
            try:
                row = cur.execute("SELECT next_seq FROM missions WHERE mission = ?", (mission,)).fetchone()
                if row is None:
                    raise InputError(f"spool: mission {mission!r} was never opened")
                seq = int(row[0])
                key, payload = encode(seq)
                cur.execute("INSERT INTO messages (mission, seq, key, topic, priority, payload, size, created) "
                            "VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
                            (mission, seq, key, topic, PRIORITY.get(topic, 2), payload, len(payload), time.time()))
                cur.execute("UPDATE missions SET next_seq = ? WHERE mission = ?", (seq + 1, mission))
                cur.execute("COMMIT")
            except BaseException:
                cur.execute("ROLLBACK")
                raise
            self.bytes += len(payload)
            if self.bytes > self.max_bytes:
                self._make_room()
            return seq

    def _make_room(self) -> None:
        """Drop the oldest lowest-priority messages until the spool is under its cap (caller holds the lock)."""
        dropped: dict[str, int] = {}
        while self.bytes > self.max_bytes:
            row = self._db.execute("SELECT mission, seq, topic, size FROM messages ORDER BY priority DESC, "
                                   "created ASC, seq ASC LIMIT 1").fetchone()
            if row is None:
                break
            self._db.execute("DELETE FROM messages WHERE mission = ? AND seq = ?", (row[0], row[1]))
            self.bytes -= int(row[3])
            dropped[row[2]] = dropped.get(row[2], 0) + 1
        for t, n in dropped.items():
            self.dropped[t] = self.dropped.get(t, 0) + n
        if dropped:
            self.warn(f"spool full ({self.max_bytes} bytes): dropped the oldest "
                      + ", ".join(f"{n} {t}" for t, n in dropped.items())
                      + " (policy: telemetry, then frames, then pairs/features, keyframes last); "
                      f"{sum(self.dropped.values())} dropped so far")

    def pending(self, limit: int = 256, now: float | None = None) -> list[Spooled]:
        """Messages to publish now: never sent, or sent over ``resend_after`` s ago, oldest seq first."""
        now = time.time() if now is None else now
        with self._lock:
            rows = self._db.execute(
                "SELECT mission, seq, key, topic, payload, sent, attempts FROM messages WHERE sent IS NULL "
                "OR sent < ? ORDER BY sent IS NOT NULL, created, seq LIMIT ?",
                (now - self.resend_after, limit)).fetchall()
        return [Spooled(r[0], int(r[1]), r[2], r[3], bytes(r[4]), r[5], int(r[6])) for r in rows]

    def mark_sent(self, items: list[Spooled], when: float | None = None) -> None:
        when = time.time() if when is None else when
        with self._lock:
            self._db.execute("BEGIN")
            self._db.executemany("UPDATE messages SET sent = ?, attempts = attempts + 1 WHERE mission = ? AND seq = ?",
                                 [(when, m.mission, m.seq) for m in items])
            self._db.execute("COMMIT")

    def resend_all(self, before: float | None = None) -> int:
        """Mark every unacknowledged message published before ``before`` (default: all) unsent, to publish it again
        (a reconnect); returns how many."""
        with self._lock:
            cur = self._db.execute("UPDATE messages SET sent = NULL WHERE sent IS NOT NULL AND sent < ?",
                                   (float("inf") if before is None else before,))
            return cur.rowcount

    def acknowledge(self, mission: str, starts: list[int], ends: list[int]) -> list[tuple[int, float | None, str, int]]:
        """Delete the messages of ``mission`` inside the stored ranges; returns their (seq, sent time, topic,
        bytes)."""
        if not starts:
            return []
        with self._lock:
            out: list[tuple[int, float | None, str, int]] = []
            self._db.execute("BEGIN")
            for a, b in zip(starts, ends, strict=True):
                rows = self._db.execute("SELECT seq, sent, size, topic FROM messages WHERE mission = ? AND seq "
                                        "BETWEEN ? AND ?", (mission, a, b)).fetchall()
                if rows:
                    self._db.execute("DELETE FROM messages WHERE mission = ? AND seq BETWEEN ? AND ?",
                                     (mission, a, b))
                    self.bytes -= sum(int(r[2]) for r in rows)
                    out += [(int(r[0]), r[1], r[3], int(r[2])) for r in rows]
            self._db.execute("COMMIT")
            return out

    def count(self, mission: str | None = None, unsent: bool = False) -> int:
        q = "SELECT COUNT(*) FROM messages WHERE 1 = 1"
        args: list = []
        if mission is not None:
            q += " AND mission = ?"
            args.append(mission)
        if unsent:
            q += " AND sent IS NULL"
        with self._lock:
            return int(self._db.execute(q, args).fetchone()[0])

    def close(self) -> None:
        with self._lock:
            self._db.close()
