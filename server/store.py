"""The ground station's mission store: what arrived over the wire, kept durably and as a dataset.

``STORE/<fleet>/<drone>/<mission>/`` is a mission dataset every command reads (``images/NNNNNN.<ext>``,
``depth/`` for RGB-D, ``transforms.json`` with the drone's odometry, ``pairs.json``, ``mission.json``) plus
``tables/*.parquet`` (keyframes, frames, features, pairs, telemetry, status: what arrived, one row a message, the
drone's ``stamp`` as sent, ``received``, when it was stored by this server's clock, and ``published``, when the
drone published it by the drone's clock: their difference is the link's latency where the clocks agree, and None for
messages read back from the journal by a restarted server).

The journal ``.wire/<topic>/<id>.arrow`` holds each accepted message as it came, so a message is stored at most
once per (fleet, drone, mission, topic, id) and a restarted server rebuilds every mission's state from its journal:
the store *is* the server's state. Messages are committed in groups (:meth:`MissionStore.commit`): a burst's
journal files are written to temporary names, fsynced together (in parallel: the file system joins them into few
journal commits), renamed and their folders fsynced, and only then do they count as stored and are acknowledged.
The dataset's image and depth files are written without an fsync of their own: the journal holds their bytes, and
:meth:`Mission.load` writes any that a crash left missing or short. A mission
the server is done with leaves its memory (:meth:`MissionStore.forget`, its ``.settled`` mark counting the
messages stored) and is read back from its journal by its next message or query, so the server holds the missions
under way, not every mission it ever stored.
"""

from __future__ import annotations

import json
import os
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from shared import wire
from shared.camera import Camera
from shared.datasets import write_transforms
from shared.errors import InputError
from shared.pairs import PairSet

EXT = {"jpeg": ".jpg", "png": ".png"}
SETTLED = ".settled"  # a mission's mark: the messages its journal held when it left the server's memory


def _tmp(path: Path) -> Path:
    """A temporary name beside ``path``, this thread's own (``.*.tmp``: never read as a journal file)."""
    return path.with_name(f".{path.name}.{os.getpid()}.{threading.get_ident()}.tmp")


def _atomic_write(path: Path, data: bytes) -> None:
    """Replace ``path`` whole, no fsync (a file rewritten from the state: the mission record, the settled mark)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _tmp(path)
    with open(tmp, "wb") as f:
        f.write(data)
    os.replace(tmp, path)


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _write(path: Path, data: bytes) -> None:
    """Write ``path`` in place, no fsync (a dataset file the journal can write again); its folder is made when
    missing (tried first: the folder is there for every message but a mission's first of a kind)."""
    try:
        f = open(path, "wb")
    except FileNotFoundError:
        path.parent.mkdir(parents=True, exist_ok=True)
        f = open(path, "wb")
    with f:
        f.write(data)


@dataclass
class Pending:
    """One accepted message between :meth:`Mission.add` and its group's :meth:`MissionStore.commit`."""

    mission: Mission
    topic: str
    ident: str
    rec: dict
    sent: float | None
    tmp: Path
    path: Path


def image_name(index: int, encoding: str) -> str:
    """The dataset name of frame ``index``: ``images/NNNNNN.png`` (``.jpg`` for jpeg)."""
    return f"images/{index:06d}{EXT[encoding]}"


@dataclass
class Mission:
    """One mission's state, rebuilt from its journal; every mutation goes through :meth:`add` under ``lock``."""

    root: Path
    fleet: str
    drone: str
    mission: str
    seqs: set[int] = field(default_factory=set)
    stored: dict[tuple[str, str], int] = field(default_factory=dict)  # (topic, id) -> seq
    views: dict[int, dict] = field(default_factory=dict)  # frame index -> keyframe/frame record (no image bytes)
    features: dict[int, dict] = field(default_factory=dict)
    pairs: dict[int, dict] = field(default_factory=dict)  # seq -> pairs record
    telemetry: dict[int, dict] = field(default_factory=dict)
    status: dict | None = None  # the newest status (by seq)
    statuses: dict[int, dict] = field(default_factory=dict)
    lock: threading.RLock = field(default_factory=threading.RLock, repr=False)
    dirty: bool = False
    tables_dirty: bool = False
    _ranges: tuple[list[int], list[int]] = ([], [])  # a snapshot the acknowledgement reads without the lock
    generation: int = 0  # bumped on every stored message (workers wait on it)
    forgotten: bool = False  # the server let go of this state (its journal has everything): add() refuses
    loaded: tuple[int, float] = (0, 0.0)  # messages read back from the journal at start, seconds it took
    pending: set[tuple[str, str]] = field(default_factory=set)  # accepted, waiting for their group commit
    pending_views: dict[int, str] = field(default_factory=dict)  # frame index -> topic of a pending view

    @property
    def name(self) -> str:
        return f"{self.fleet}/{self.drone}/{self.mission}"

    @property
    def key(self) -> tuple[str, str, str]:
        return (self.fleet, self.drone, self.mission)

    @property
    def journal(self) -> Path:
        return self.root / ".wire"

    # ------------------------------------------------------------------ ingest

    def add(self, topic: str, item: str | None, rec: dict, payload: bytes, key: str,
            sent: float | None = None) -> Pending | bool | None:
        """Accept one decoded message: its journal file written (not yet durable) and its dataset files; returns the
        :class:`Pending` to hand to :meth:`MissionStore.commit`, False when (topic, id) was stored or accepted
        before (a duplicate), None when this state was forgotten (:attr:`forgotten`: read the mission again and add
        there). ``sent``: when the drone published it, by the drone's clock (the tables' ``published``; None when
        not attached). The message counts as stored, and is acknowledged, once committed.

        A message that contradicts what is stored or accepted (a frame index sent as keyframe and frame) raises
        InputError.
        """
        ident = item if item is not None else str(rec["seq"])
        with self.lock:
            if self.forgotten:
                return None
            if (topic, ident) in self.stored or (topic, ident) in self.pending:
                return False
            if topic in ("keyframe", "frame"):
                idx = int(rec["index"])
                if idx != int(item):
                    raise InputError(f"{key}: payload index {idx} differs from the key's id {item}")
                old = self.views.get(idx, {}).get("topic") or self.pending_views.get(idx)
                if old is not None and old != topic:
                    raise InputError(f"{key}: frame {idx} is stored already as a {old}")
                self._write_view(rec)
                self.pending_views[idx] = topic
            elif topic == "features" and int(rec["index"]) != int(item):
                raise InputError(f"{key}: payload index {rec['index']} differs from the key's id {item}")
            elif topic in ("pairs", "telemetry") and int(rec["seq"]) != int(item):
                raise InputError(f"{key}: payload seq {rec['seq']} differs from the key's id {item}")
            path = self.journal / topic / f"{ident}.arrow"
            tmp = _tmp(path)
            _write(tmp, payload)
            self.pending.add((topic, ident))
            return Pending(self, topic, ident, rec, sent, tmp, path)

    def committed(self, p: Pending, received: float) -> None:
        """Index a message its group commit made durable (:meth:`MissionStore.commit`)."""
        with self.lock:
            self._unpend(p)
            self._apply(p.topic, p.ident, p.rec, received, p.sent)

    def abandon(self, p: Pending) -> None:
        """Forget an accepted message whose group commit failed (its drone sends it again)."""
        with self.lock:
            self._unpend(p)
            p.tmp.unlink(missing_ok=True)
            if (p.topic, p.ident) not in self.stored:
                p.path.unlink(missing_ok=True)

    def _unpend(self, p: Pending) -> None:
        self.pending.discard((p.topic, p.ident))
        if p.topic in ("keyframe", "frame"):
            self.pending_views.pop(int(p.rec["index"]), None)

    def _write_view(self, rec: dict) -> None:
        idx = int(rec["index"])
        _write(self.root / image_name(idx, rec["encoding"]), rec["image"])
        if rec["depth"]:
            _write(self.root / "depth" / f"{idx:06d}.png", rec["depth"])

    def _apply(self, topic: str, ident: str, rec: dict, received: float, sent: float | None = None) -> None:
        """Index a stored message; ``received`` is when it was stored by this server's clock, ``sent`` when the
        drone published it by the drone's (the drone's ``stamp`` stays as sent: ordering goes by seq and frame
        index, never by either clock)."""
        seq = int(rec["seq"])
        rec = {**rec, "received": received, "published": sent}
        self.stored[(topic, ident)] = seq
        self.seqs.add(seq)
        self._ranges = wire.add_to_ranges(*self._ranges, seq)
        if topic in ("keyframe", "frame"):
            meta = {k: v for k, v in rec.items() if k not in ("image", "depth")}
            meta.update(topic=topic, name=image_name(int(rec["index"]), rec["encoding"]),
                        has_depth=bool(rec["depth"]), image_bytes=len(rec["image"]))
            self.views[int(rec["index"])] = meta
        elif topic == "features":
            self.features[int(rec["index"])] = {"seq": seq, "index": int(rec["index"]), "received": received,
                                                "published": sent,
                                                "n_keypoints": len(rec["keypoints"]),
                                                "n_words": len(rec["bow_words"])}
        elif topic == "pairs":
            self.pairs[seq] = rec
        elif topic == "telemetry":
            self.telemetry[seq] = rec
        elif topic == "status":
            self.statuses[seq] = rec
            if self.status is None or seq >= self.status["seq"]:
                self.status = rec
        self.dirty = True
        self.generation += 1

    def load(self) -> int:
        """Rebuild the state from the journal (a restarted server); returns the number of messages read. A view's
        image or depth file that a crash left missing or short is written again from the journal's bytes."""
        n = 0
        with self.lock:
            for f in self.journal.glob("*/.*.tmp"):  # a group a crash cut short: never acknowledged, sent again
                f.unlink(missing_ok=True)
            for f in sorted(self.journal.glob("*/*.arrow")):
                topic = f.parent.name
                rec = wire.decode(topic, f.read_bytes())
                if topic in ("keyframe", "frame"):
                    self._restore_view(rec)
                self._apply(topic, f.stem, rec, f.stat().st_mtime)  # the journal file was written on arrival
                n += 1
            self.dirty = True
        return n

    def _restore_view(self, rec: dict) -> None:
        idx = int(rec["index"])
        for path, data in ((self.root / image_name(idx, rec["encoding"]), rec["image"]),
                           (self.root / "depth" / f"{idx:06d}.png", rec["depth"])):
            if data and (not path.is_file() or path.stat().st_size != len(data)):
                _write(path, data)

    # ------------------------------------------------------------------ what is stored

    def ranges(self) -> tuple[list[int], list[int]]:
        """The stored seqs as inclusive ranges (lock-free: the queryable must answer while ingest writes)."""
        return self._ranges

    @property
    def state(self) -> str:
        return self.status["state"] if self.status else "unknown"

    @property
    def last_seq(self) -> int:
        return int(self.status["last_seq"]) if self.status else -1

    def missing(self) -> list[int]:
        """Seqs up to the status's last_seq that have not arrived."""
        with self.lock:
            return [s for s in range(self.last_seq + 1) if s not in self.seqs]

    def complete(self) -> bool:
        """The edge said ``finished`` and every seq up to its last_seq is stored."""
        return self.state == "finished" and not self.missing()

    def written(self) -> bool:
        """Everything stored is in the dataset files (or there is no view yet, so nothing to write)."""
        with self.lock:
            return not self.views or not (self.dirty or self.tables_dirty)

    def mark_settled(self) -> None:
        """Write the settled mark (``.settled``: the number of messages stored) as the mission leaves memory."""
        with self.lock:
            _atomic_write(self.root / SETTLED, json.dumps({"messages": len(self.stored)}).encode())

    def keyframe_indices(self) -> list[int]:
        with self.lock:
            return sorted(i for i, v in self.views.items() if v["topic"] == "keyframe")

    # ------------------------------------------------------------------ the dataset

    def write_dataset(self, tables: bool = True) -> bool:
        """(Re)write ``transforms.json``, ``pairs.json``, ``mission.json`` (and with ``tables`` the Parquet
        tables) from the state when it changed; returns whether it wrote (False also before the first view)."""
        with self.lock:
            if tables and self.tables_dirty and self.views and not self.dirty:
                self._write_tables()
                self.tables_dirty = False
                return True
            if not self.dirty or not self.views:
                return False
            order = sorted(self.views)
            recs = [self.views[i] for i in order]
            names = [r["name"] for r in recs]
            cams = [Camera(int(r["width"]), int(r["height"]), *map(float, r["intrinsics"])) for r in recs]
            c2w = np.stack([np.asarray(r["c2w"], float).reshape(4, 4) for r in recs])
            depth = [f"depth/{i:06d}.png" for i in order] if all(r["has_depth"] for r in recs) else None
            extra = {"source": f"exploregs server: mission {self.name} as it arrived over the wire",
                     "poses": "the drone's odometry (estimated c2w, as sent)"}
            if depth is not None:
                extra["depth_unit_scale_factor"] = 1.0 / float(recs[0]["depth_scale"])
            tmp = self.root / ".transforms.json.tmp"
            write_transforms(tmp, names, c2w, cams, extra, depth)
            os.replace(tmp, self.root / "transforms.json")
            self._write_pairs(order)
            self._write_mission_json()
            if tables:
                self._write_tables()
            self.dirty, self.tables_dirty = False, not tables
            return True

    def _write_pairs(self, order: list[int]) -> None:
        kf = [i for i in order if self.views[i]["topic"] == "keyframe"]
        pos = {i: k for k, i in enumerate(kf)}
        pairs, waiting = [], 0
        for seq in sorted(self.pairs):
            p = self.pairs[seq]
            for i, j in zip(p["i"], p["j"], strict=True):
                if i in pos and j in pos:
                    pairs.append((pos[i], pos[j]))
                else:
                    waiting += 1
        ps = PairSet([self.views[i]["name"] for i in kf], pairs, "bow", {}, 0.0,
                     {"source": "onboard selector (over the wire)", "pairs_waiting_for_keyframes": waiting})
        tmp = self.root / ".pairs.json.tmp"
        ps.save(tmp)
        os.replace(tmp, self.root / "pairs.json")

    def mission_record(self) -> dict:
        st = self.status or {}
        return {"fleet": self.fleet, "drone": self.drone, "mission": self.mission, "state": self.state,
                "n_frames": sum(1 for v in self.views.values() if v["topic"] == "frame"),
                "n_keyframes": len(self.keyframe_indices()), "n_features": len(self.features),
                "n_pair_messages": len(self.pairs), "n_telemetry": len(self.telemetry),
                "n_messages": len(self.stored), "last_seq": self.last_seq, "missing_seqs": self.missing()[:100],
                "edge_status": {k: st.get(k) for k in ("n_frames", "n_keyframes", "n_pairs", "stamp", "message")},
                "source": "exploregs server"}

    def _write_mission_json(self) -> None:
        _atomic_write(self.root / "mission.json", json.dumps(self.mission_record(), indent=1).encode())

    def _write_tables(self) -> None:
        rows = {
            "keyframes": [{k: v for k, v in r.items() if k != "topic"} for i, r in sorted(self.views.items())
                          if r["topic"] == "keyframe"],
            "frames": [{k: v for k, v in r.items() if k != "topic"} for i, r in sorted(self.views.items())
                       if r["topic"] == "frame"],
            "features": [self.features[i] for i in sorted(self.features)],
            "pairs": [{"seq": s, "i": i, "j": j, "score": sc, "received": self.pairs[s]["received"],
                       "published": self.pairs[s]["published"]}
                      for s in sorted(self.pairs)
                      for i, j, sc in zip(self.pairs[s]["i"], self.pairs[s]["j"], self.pairs[s]["score"],
                                          strict=True)],
            "telemetry": [self.telemetry[s] for s in sorted(self.telemetry)],
            "status": [self.statuses[s] for s in sorted(self.statuses)],
        }
        folder = self.root / "tables"
        folder.mkdir(parents=True, exist_ok=True)
        for name, rs in rows.items():
            if not rs:
                continue
            clean = [{k: (np.asarray(v).reshape(-1).tolist() if isinstance(v, np.ndarray) else v)
                      for k, v in r.items()} for r in rs]
            tmp = folder / f".{name}.parquet.tmp"
            pq.write_table(pa.Table.from_pylist(clean), tmp)
            os.replace(tmp, folder / f"{name}.parquet")


class MissionStore:
    """``STORE/<fleet>/<drone>/<mission>/`` folders and their :class:`Mission` states (loaded on first use)."""

    def __init__(self, root: str | Path, sync_threads: int = 8) -> None:
        self.root = Path(root)
        self.root.mkdir(parents=True, exist_ok=True)
        self._missions: dict[tuple[str, str, str], Mission] = {}
        self._lock = threading.Lock()
        self._sync = ThreadPoolExecutor(sync_threads, thread_name_prefix="fsync")
        self._synced: set[Path] = set()  # folders whose own entry is durable (made before, or fsynced once)

    def commit(self, group: list[Pending]) -> None:
        """Make a group of accepted messages durable and count them as stored: their journal files fsynced (in
        parallel), renamed to their names, their folders fsynced; the commit's time is their ``received`` in the
        tables. A crash before the renames leaves only temporary files, which :meth:`Mission.load` skips:
        those messages were never acknowledged, so their drones send them again."""
        if group:
            try:
                list(self._sync.map(_fsync, [p.tmp for p in group]))
                for p in group:
                    os.replace(p.tmp, p.path)
                renamed = {p.path.parent for p in group}
                folders = set(renamed)  # the renames, and (once) the folders above them up to the store's root
                for d in renamed:
                    while d != self.root and d.parent not in self._synced:
                        d = d.parent
                        folders.add(d)
                list(self._sync.map(_fsync, sorted(folders)))
                self._synced |= folders
            except OSError:
                for p in group:
                    p.mission.abandon(p)
                raise
        now = time.time()
        for p in group:
            p.mission.committed(p, now)

    def get(self, fleet: str, drone: str, mission: str, keep: bool = True) -> Mission:
        """The mission's state; on first use rebuilt from its journal when the folder exists. ``keep=False``: a
        mission not in memory is read for the caller only (an answer to a query), not kept."""
        k = (fleet, drone, mission)
        with self._lock:
            m = self._missions.get(k)
            if m is None:
                for what, v in zip(("fleet", "drone", "mission"), k, strict=True):
                    wire.check_chunk(what, v)
                m = Mission(self.root / fleet / drone / mission, fleet, drone, mission)
                if m.journal.is_dir():
                    t0 = time.perf_counter()
                    n = m.load()
                    m.loaded = (n, time.perf_counter() - t0)
                if keep:
                    self._missions[k] = m
            return m

    def forget(self, key: tuple[str, str, str]) -> None:
        """Drop a mission's state from memory (its journal stays: the next :meth:`get` reads it back)."""
        with self._lock:
            self._missions.pop(key, None)

    def loaded(self) -> list[tuple[str, str, str]]:
        """The missions whose state is in memory now."""
        with self._lock:
            return list(self._missions)

    def settled(self, key: tuple[str, str, str]) -> bool:
        """Whether the mission's settled mark (:meth:`Mission.mark_settled`) counts every message of its journal:
        nothing came since it left memory, so a restarted server need not read it back."""
        m = Mission(self.root.joinpath(*key), *key)
        try:
            n = json.loads((m.root / SETTLED).read_text())["messages"]
        except (OSError, ValueError, KeyError, TypeError):
            return False
        return n == sum(1 for _ in m.journal.glob("*/*.arrow"))

    def known(self) -> list[tuple[str, str, str]]:
        """Every mission with a journal on disk (a restarted server resumes them)."""
        return sorted(tuple(p.parent.relative_to(self.root).parts) for p in self.root.glob("*/*/*/.wire"))
