"""The ground station's page: the fleet as it flies, followed over Zenoh (``exploregs view --connect``).

:class:`Fleet` holds what the page shows, fed by :meth:`Fleet.on_message` (an edge's ``telemetry`` and ``status``,
the server's ``result/*``) and :meth:`Fleet.on_presence` (liveliness tokens: an edge's
``exploregs/<fleet>/<drone>/<mission>/presence``, a server's ``exploregs/_server/<id>/_/presence``); every
change bumps :attr:`Fleet.version`, and the page is told by server-sent events (``/api/live/events``: the
snapshot as JSON, no reload). The fused cloud and the splat are fetched by the page as binaries when their
version changes. :class:`ZenohFeed` subscribes a client session to the router and feeds a :class:`Fleet`.
"""

from __future__ import annotations

import json
import math
import struct
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from shared.errors import InputError
from shared.transport import TLS

TRACK_POINTS = 4000  # per mission: older telemetry is thinned (every other point) beyond this
TOPICS = ("telemetry", "status", "result/progress", "result/points", "result/splat", "result/summary",
          "result/refusal")


@dataclass
class Mission:
    """One drone's mission as the ground station sees it."""

    fleet: str
    drone: str
    mission: str
    online: bool = False
    seen: float = 0.0
    track: list[list[float]] = field(default_factory=list)  # [t, x, y, z]
    coverage: list[list[float]] = field(default_factory=list)  # [t, coverage]
    telemetry: dict = field(default_factory=dict)
    status: dict = field(default_factory=dict)
    progress: dict[str, dict] = field(default_factory=dict)  # stage -> {done, total, message, stamp}
    stages: list[str] = field(default_factory=list)  # in the order they were first seen
    points: bytes = b""  # n (uint32), xyz float32 (3n), rgb uint8 (3n)
    points_n: int = 0
    points_version: int = 0
    splat: bytes = b""  # .splat records
    splat_n: int = 0
    splat_version: int = 0
    splat_note: str = ""
    summary: dict | None = None
    refusals: list[dict] = field(default_factory=list)

    @property
    def ident(self) -> str:
        return f"{self.fleet}/{self.drone}/{self.mission}"

    def describe(self) -> dict:
        return {"id": self.ident, "fleet": self.fleet, "drone": self.drone, "mission": self.mission,
                "online": self.online, "seen": self.seen, "track": [p[1:] for p in self.track],
                "coverage": self.coverage, "telemetry": self.telemetry, "status": self.status,
                "progress": [{"stage": s, **self.progress[s]} for s in self.stages],
                "points": {"n": self.points_n, "version": self.points_version},
                "splat": {"n": self.splat_n, "version": self.splat_version, "note": self.splat_note},
                "summary": self.summary, "refusals": self.refusals[-5:]}


def _finite(v) -> float | None:  # noqa: ANN001
    return float(v) if v is not None and math.isfinite(float(v)) else None


class Fleet:
    """The state of every mission seen, thread-safe; ``wait(version)`` blocks until something changed."""

    def __init__(self) -> None:
        self.missions: dict[tuple[str, str, str], Mission] = {}
        self.servers: dict[str, bool] = {}
        self.version = 0
        self.errors: list[str] = []
        self._cond = threading.Condition()

    def _mission(self, fleet: str, drone: str, mission: str) -> Mission:
        key = (fleet, drone, mission)
        if key not in self.missions:
            self.missions[key] = Mission(fleet, drone, mission)
        return self.missions[key]

    def _changed(self) -> None:
        self.version += 1
        self._cond.notify_all()

    def wait(self, version: int, timeout: float) -> int:
        """Block until :attr:`version` differs from ``version`` (or ``timeout`` s); returns the version."""
        with self._cond:
            self._cond.wait_for(lambda: self.version != version, timeout)
            return self.version

    def on_presence(self, key: str, alive: bool) -> None:
        """A liveliness token appeared (``alive``) or went away."""
        from shared import wire

        parts = key.split("/")
        with self._cond:
            if len(parts) == 5 and parts[0] == wire.PREFIX and parts[1] == "_server" and parts[4] == wire.PRESENCE:
                self.servers[parts[2]] = alive
            else:
                try:
                    k = wire.parse_key(key)
                except InputError as e:
                    self.errors.append(str(e))
                    return
                if k.topic != wire.PRESENCE:
                    return
                m = self._mission(*k.mission_key)
                m.online, m.seen = alive, time.time()
            self._changed()

    def on_message(self, key: str, payload: bytes) -> None:
        """A message on one of :data:`TOPICS`; one that does not decode is counted in :attr:`errors`."""
        from shared import wire

        try:
            k = wire.parse_key(key)
            rec = wire.decode(key, payload)
        except InputError as e:
            with self._cond:
                self.errors.append(str(e))
                self._changed()
            return
        splat = self._splat_records(rec, key) if k.topic == "result/splat" else None
        with self._cond:
            m = self._mission(*k.mission_key)
            m.seen = time.time()
            if k.topic == "telemetry":
                m.telemetry = {"position": [float(v) for v in rec["position"]], "yaw": float(rec["yaw"]),
                               "velocity": [float(v) for v in rec["velocity"]], "mode": rec["mode"],
                               "coverage": _finite(rec["coverage"]), "stamp": float(rec["stamp"]),
                               "seq": int(rec["seq"])}
                m.track.append([float(rec["stamp"]), *m.telemetry["position"]])
                m.track.sort(key=lambda p: p[0])  # telemetry may arrive out of order (re-published)
                if len(m.track) > TRACK_POINTS:
                    m.track = m.track[::2]
                if m.telemetry["coverage"] is not None:
                    m.coverage.append([float(rec["stamp"]), m.telemetry["coverage"]])
                    m.coverage = m.coverage[::2] if len(m.coverage) > TRACK_POINTS else m.coverage
            elif k.topic == "status":
                m.status = {n: rec[n] for n in ("state", "n_frames", "n_keyframes", "n_pairs", "last_seq", "stamp",
                                                "message")}
            elif k.topic == "result/progress":
                if rec["stage"] not in m.progress:
                    m.stages.append(rec["stage"])
                m.progress[rec["stage"]] = {"done": int(rec["done"]), "total": int(rec["total"]),
                                            "message": rec["message"], "stamp": rec.get("stamp")}
            elif k.topic == "result/points":
                xyz, rgb = rec["xyz"], rec["rgb"]
                m.points = struct.pack("<I", len(xyz)) + xyz.astype("<f4").tobytes() + rgb.tobytes()
                m.points_n, m.points_version = len(xyz), m.points_version + 1
            elif k.topic == "result/splat" and splat is not None:
                m.splat, m.splat_note = splat
                m.splat_n, m.splat_version = len(m.splat) // 32, m.splat_version + 1
            elif k.topic == "result/summary":
                try:
                    m.summary = json.loads(rec["text"])
                except ValueError:
                    m.summary = {"text": rec["text"]}
            elif k.topic == "result/refusal":
                m.refusals.append({"key": rec["key"], "reason": rec["reason"]})
            self._changed()

    def _splat_records(self, rec: dict, key: str) -> tuple[bytes, str] | None:
        from shared.splatfile import decode_splat, ply_to_splat

        try:
            if rec["format"] == "splat":
                decode_splat(rec["data"], key)
                return rec["data"], "sent as .splat records"
            with tempfile.TemporaryDirectory() as tmp:  # the PLY reader takes a file
                path = Path(tmp) / "splat.ply"
                path.write_bytes(rec["data"])
                return ply_to_splat(path), "sent as PLY, converted to .splat records by the viewer"
        except InputError as e:
            with self._cond:
                self.errors.append(str(e))
            return None

    def snapshot(self) -> dict:
        with self._cond:
            return {"version": self.version, "servers": dict(self.servers), "errors": self.errors[-5:],
                    "n_errors": len(self.errors),
                    "missions": [m.describe() for m in sorted(self.missions.values(), key=lambda m: m.ident)]}

    def blob(self, ident: str, what: str) -> bytes | None:
        with self._cond:
            for m in self.missions.values():
                if m.ident == ident:
                    data = m.points if what == "points" else m.splat
                    return data or None
        return None


class ZenohFeed:
    """A Zenoh client session on ``endpoint`` that feeds ``fleet``: subscribers on :data:`TOPICS` and a
    liveliness subscriber with history (tokens already declared count at once)."""

    def __init__(self, fleet: Fleet, endpoint: str, fleet_name: str = "*", tls: TLS | None = None,
                 config_file: str | None = None) -> None:
        from shared import wire
        from shared.transport import open_session

        self.session = open_session("client", [endpoint], config_file=config_file, tls=tls)
        self.decls = []
        for topic in TOPICS:
            self.decls.append(self.session.declare_subscriber(
                wire.pattern(topic, fleet=fleet_name),
                lambda s: fleet.on_message(str(s.key_expr), s.payload.to_bytes())))
        import zenoh

        def presence(sample) -> None:  # noqa: ANN001
            fleet.on_presence(str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT)

        self.decls.append(self.session.liveliness().declare_subscriber(f"{wire.PREFIX}/**", history=True,
                                                                      handler=presence))

    def close(self) -> None:
        for d in self.decls:
            d.undeclare()
        self.session.close()


def live_app(fleet: Fleet, endpoint: str):  # noqa: ANN201 - a FastAPI app
    """The ground station's app: ``/`` the page, ``/api/live/events`` (SSE), ``/api/live/{points,splat}``."""
    import asyncio

    from fastapi import FastAPI, HTTPException
    from fastapi.responses import FileResponse, Response, StreamingResponse
    from fastapi.staticfiles import StaticFiles

    from exploregs.view.server import STATIC

    app = FastAPI(title="ExploreGS ground station", docs_url=None, redoc_url=None, openapi_url=None)
    app.mount("/static", StaticFiles(directory=STATIC), name="static")

    @app.get("/")
    def index() -> FileResponse:
        return FileResponse(STATIC / "live.html", headers={"Cache-Control": "no-store"})

    @app.get("/favicon.ico")
    def favicon() -> Response:
        return Response(status_code=204)

    @app.get("/api/live/state")
    def state() -> dict:
        return {"endpoint": endpoint, **fleet.snapshot()}

    @app.get("/api/live/events")
    async def events() -> StreamingResponse:
        async def stream():
            seen = -1
            while True:
                if seen != fleet.version:
                    seen = fleet.version
                    yield f"data: {json.dumps({'endpoint': endpoint, **fleet.snapshot()})}\n\n"
                else:
                    yield ": keep-alive\n\n"
                await asyncio.to_thread(fleet.wait, seen, 10.0)
                await asyncio.sleep(0.2)  # at most 5 updates a second

        return StreamingResponse(stream(), media_type="text/event-stream", headers={"Cache-Control": "no-store"})

    @app.get("/api/live/{what}/{fleet_name}/{drone}/{mission}")
    def blob(what: str, fleet_name: str, drone: str, mission: str) -> Response:
        if what not in ("points", "splat"):
            raise HTTPException(404, f"no {what}")
        data = fleet.blob(f"{fleet_name}/{drone}/{mission}", what)
        if data is None:
            raise HTTPException(404, f"no {what} for {fleet_name}/{drone}/{mission} yet")
        return Response(data, media_type="application/octet-stream", headers={"Cache-Control": "no-store"})

    return app


def connect(endpoint: str, fleet_name: str, tls: TLS | None = None,
            config_file: str | None = None) -> tuple[Fleet, ZenohFeed]:
    """Check the endpoint, open the feed (with ``tls``: the viewer's certificate, ``exploregs-viewer`` on a secure
    router); an endpoint that cannot be reached raises InputError."""
    from shared import wire
    from shared.transport import check_endpoint

    check_endpoint(endpoint)
    wire.check_chunk("fleet", fleet_name, pattern=True)
    fleet = Fleet()
    feed = ZenohFeed(fleet, endpoint, fleet_name, tls, config_file)
    print(f"ground station: following exploregs/{fleet_name}/** on {endpoint}", file=sys.stderr, flush=True)
    return fleet, feed
