"""Soak: a bounded run of drones replaying missions through the router into the server, with faults injected.

    flock /tmp/exploregs-bench.lock .venv/bin/python benchmarks/soak.py [--minutes 10] [--drones 4] [--speed 2]

Processes (each its own, on loopback): ``exploregs router``, ``exploregs server --store-only`` (stores and
acknowledges, no reconstruction: this measures the transport and the store) and per drone a loop of ``exploregs
edge --replay`` missions (the built-in flight, ``--no-wait``), each drone keeping one spool across its missions.
Faults on a schedule over the run (``--faults``, by default :data:`FAULTS`): the router killed (SIGKILL) and started
again 3 s later (at 10% and 55% of the time), the server killed (SIGKILL) and started again on the same store (45%),
and an edge killed mid-mission (20% and 75%: a dropped link; the drone's next mission first replays what its spool
kept). At ``--minutes 10`` the router's second life lasts about 4.5 minutes and its third about 3 (the missions stop
at 85%), the server's about 4.5 and 4: long enough that a slope over a life's second half is past the warm-up (with
the router killed at 30% and 60%, its lives of about 3 minutes were judged on the 90 s after a 90 s start, where
allocator warm-up and a slow leak look alike); the router's first minute is a fault early in the missions, too short
to be judged. At 85% the missions stop, each drone drains its spool (``exploregs edge --drain``) and the counts are
taken:

- sent: every message an edge spooled (the spool's per-mission seqs, ``spool.sqlite``); stored: the distinct
  messages in the store's journal (``.wire/<topic>/<id>.arrow``, decoded for their seq); lost = sent - stored;
  duplicated = messages stored under more than one key (a seq twice, or a frame index twice); the server's own
  count of re-deliveries it dropped as duplicates is printed beside them.
- memory: the resident set size (psutil) of every process, sampled each second; printed per role (router,
  server, edges): the peak, the sum over the role's processes per minute, and whether it is flat after warm-up.
  For each life of the router and the server (they are restarted) that lasts ``--warm-up`` (60 s) + 100 s or
  more: the slope of a least-squares line through its RSS over the second half of the life, and the mean of its
  last 30 s against the mean of its 30 s after the warm-up. Flat: a slope of at most 1% of the after-warm-up
  level per minute (:data:`MAX_SLOPE`) and the last 30 s within 5% of it (:data:`MAX_GROWTH`); a shorter life is
  printed but not judged. For the edges (one process a mission) each mission's peak, in order: flat when the
  last 3 are within 5% of the first 3. (What these thresholds catch: the router keeping every drone's 16 MiB
  Zenoh shared-memory pool, ``shared.transport.SHARED_MEMORY``, was +28-31% over 92 s lives, about +20%/min.)

Targets: 0 lost, 0 duplicated, memory flat after warm-up; the exit code is 0 only when all three hold, with at
least one life of the router and one of the server judged (``--minutes 10`` judges all but the router's first
minute; a shorter run fewer or none).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sqlite3
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import psutil

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from shared import wire  # noqa: E402
from shared.procs import free_port, start_exploregs, stop, wait_line  # noqa: E402

DEMO = REPO / "exploregs" / "data" / "warehouse_flight"
FLEET = "soak"
MAX_SLOPE = 0.01  # per minute, of the after-warm-up level: the second half of a life's least-squares slope
MAX_GROWTH = 0.05  # last 30 s against the 30 s after the warm-up (and the edges' last 3 peaks against the first 3)
LATE = 100.0  # s a life must last past its warm-up to be judged
FAULTS = "router:0.1,router:0.55,server:0.45,edge:0.2,edge:0.75"  # what:fraction of the run, the default schedule


def parse_faults(text: str) -> list[tuple[float, str]]:
    """``what:fraction,...`` (what: router, server or edge; fraction of the run in (0, 0.85)) as sorted pairs."""
    out = []
    for item in filter(None, text.split(",")):
        what, _, at = item.partition(":")
        try:
            frac = float(at)
        except ValueError:
            frac = -1.0
        if what not in ("router", "server", "edge") or not 0 < frac < 0.85:
            raise SystemExit(f"--faults {item!r}: WHAT:FRACTION with WHAT router, server or edge and FRACTION in "
                             "(0, 0.85), when the missions stop")
        out.append((frac, what))
    return sorted(out)


def kill(proc) -> None:  # noqa: ANN001 - subprocess.Popen
    """SIGKILL the process group (nothing flushed, no goodbye)."""
    stop(proc, signal.SIGKILL)


class Soak:
    def __init__(self, out: Path, drones: int, speed: float) -> None:
        self.out, self.speed = out, speed
        self.logs = out / "logs"
        self.logs.mkdir(parents=True, exist_ok=True)
        self.store = out / "store"
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.drones = [f"d{k + 1}" for k in range(drones)]
        self.edges: dict[str, object] = {}
        self.drains: list = []  # the --drain runs at the end (sampled as their own role)
        self.missions: dict[str, int] = {d: 0 for d in self.drones}
        self.stop_missions = threading.Event()
        self.events: list[str] = []
        self.t0 = time.monotonic()
        self.memory: list[tuple[float, str, int, float]] = []
        self.start_router()
        self.start_server()

    def note(self, what: str) -> None:
        line = f"{time.monotonic() - self.t0:6.1f} s  {what}"
        self.events.append(line)
        print(line, flush=True)

    def start_router(self) -> None:
        log = self.logs / "router.log"
        n = log.read_text(errors="replace").count("router ready") if log.exists() else 0
        self.router = start_exploregs(["router", "--listen", self.endpoint], log)
        wait_line(log, "router ready", self.router, 60, count=n + 1)  # a restart appends to the same log

    def start_server(self) -> None:
        log = self.logs / "server.log"
        n = log.read_text(errors="replace").count("server ready") if log.exists() else 0
        self.server = start_exploregs(["server", "--connect", self.endpoint, "--store", str(self.store),
                                       "--store-only"], log)
        wait_line(log, "server ready", self.server, 90, count=n + 1)

    def edge_args(self, drone: str, *extra: str) -> list[str]:
        return ["edge", "--connect", self.endpoint, "--fleet", FLEET, "--drone", drone, "--out",
                str(self.out / drone), "--quiet", *extra]

    def fly(self, drone: str) -> None:
        """Missions one after another until told to stop."""
        while not self.stop_missions.is_set():
            self.missions[drone] += 1
            m = f"m{self.missions[drone]:03d}"
            p = start_exploregs(self.edge_args(drone, "--mission", m, "--replay", str(DEMO), "--speed",
                                               str(self.speed), "--no-wait", "--timeout", "60"),
                                self.logs / f"edge-{drone}.log")
            self.edges[drone] = p
            p.wait()

    def sample(self) -> None:
        """RSS of every process once a second: (t, role, pid, MB)."""
        while not self.stop_sampling.is_set():
            t = time.monotonic() - self.t0
            procs = [("router", self.router), ("server", self.server), *(("edges", p) for p in self.edges.values()),
                     *(("drain", p) for p in self.drains)]
            for role, p in procs:
                try:
                    if p.poll() is None:
                        self.memory.append((t, role, p.pid, psutil.Process(p.pid).memory_info().rss / 2**20))
                except psutil.Error:
                    pass
            time.sleep(1.0)

    def run(self, minutes: float, faults: list[tuple[float, str]]) -> dict:
        total = 60.0 * minutes
        self.stop_sampling = threading.Event()
        threading.Thread(target=self.sample, daemon=True).start()
        flyers = [threading.Thread(target=self.fly, args=(d,), daemon=True) for d in self.drones]
        for f in flyers:
            f.start()
        n_edge_kills = 0
        for at, what in faults:
            time.sleep(max(0.0, self.t0 + at * total - time.monotonic()))
            if what == "router":
                kill(self.router)
                self.note("router killed (SIGKILL)")
                time.sleep(3)
                self.start_router()
                self.note("router started again")
            elif what == "server":
                kill(self.server)
                self.note("server killed (SIGKILL)")
                time.sleep(3)
                self.start_server()
                self.note("server started again")
            else:
                drone = self.drones[n_edge_kills % len(self.drones)]
                n_edge_kills += 1
                p = self.edges.get(drone)
                if p is not None and p.poll() is None:
                    kill(p)  # its loop starts the next mission, whose spool replays this one's leftovers
                    self.note(f"edge {drone} killed (SIGKILL) in mission m{self.missions[drone]:03d}")
        time.sleep(max(0.0, self.t0 + 0.85 * total - time.monotonic()))
        self.stop_missions.set()
        self.note("no new missions; waiting for the flying ones to land")
        for f in flyers:
            f.join(timeout=120)
        drains = {}
        for d in self.drones:
            p = start_exploregs(self.edge_args(d, "--drain", "--timeout", "60"), self.logs / f"drain-{d}.log")
            self.drains.append(p)
            drains[d] = p.wait(timeout=90)
        self.note(f"spools drained (exit codes {drains})")
        time.sleep(2.0)
        self.stop_sampling.set()
        stop(self.server)
        stop(self.router)
        return self.count()

    def count(self) -> dict:
        sent: dict[str, int] = {}
        left = 0
        for d in self.drones:
            db = sqlite3.connect(str(self.out / d / "spool" / "spool.sqlite"))
            for mission, next_seq in db.execute("SELECT mission, next_seq FROM missions"):
                if not mission.startswith("drain-"):
                    sent[f"{d}/{mission}"] = int(next_seq)
            left += int(db.execute("SELECT COUNT(*) FROM messages").fetchone()[0])
            db.close()
        stored = duplicated = 0
        lost: dict[str, int] = {}
        for key, n in sent.items():
            d, mission = key.split("/")
            seqs, frames = [], []
            for f in (self.store / FLEET / d / mission / ".wire").glob("*/*.arrow"):
                rec = wire.decode(f.parent.name, f.read_bytes())
                seqs.append(int(rec["seq"]))
                if f.parent.name in ("keyframe", "frame"):
                    frames.append(int(rec["index"]))
            duplicated += (len(seqs) - len(set(seqs))) + (len(frames) - len(set(frames)))
            stored += len(set(seqs) & set(range(n)))
            missing = n - len(set(seqs) & set(range(n)))
            if missing:
                lost[key] = missing
        counts = {}
        text = (self.logs / "server.log").read_text(errors="replace")
        for part in text.split("stopping: ")[1:]:
            c = json.loads(part.splitlines()[0].replace("'", '"'))
            counts = {k: counts.get(k, 0) + v for k, v in c.items()}
        return {"missions": len(sent), "sent": sum(sent.values()), "stored": stored, "lost": sum(lost.values()),
                "lost_by_mission": lost, "duplicated": duplicated, "left_in_spools": left,
                "server_dropped_duplicates_last_life": counts.get("duplicates"), "events": self.events}

    def memory_report(self, warm_up: float = 60.0) -> dict:
        """Per role: peak RSS, the sum over its processes per minute, and whether it is flat after warm-up: for the
        router and the server, each life's slope over its second half and its last 30 s against its 30 s after
        ``warm_up`` (judged for lives of ``warm_up`` + :data:`LATE` s or more); for the edges (a process a
        mission), each mission's peak, in order. ``flat`` is True, False or None (nothing long enough)."""
        out: dict[str, dict] = {}
        for role in ("router", "server", "edges"):
            rows = [(t, pid, mb) for t, r, pid, mb in self.memory if r == role]
            if not rows:
                continue
            t = np.array([x[0] for x in rows])
            per_second: dict[int, float] = {}
            for ts, _, mb in rows:
                per_second[int(ts)] = per_second.get(int(ts), 0.0) + mb
            sec = np.array(sorted(per_second))
            tot = np.array([per_second[k] for k in sec])
            minutes = [round(float(tot[(sec >= 60 * k) & (sec < 60 * (k + 1))].mean()), 1)
                       for k in range(int(t.max() // 60) + 1) if ((sec >= 60 * k) & (sec < 60 * (k + 1))).any()]
            lives: dict[int, list[tuple[float, float]]] = {}
            for ts, pid, mb in rows:
                lives.setdefault(pid, []).append((ts, mb))
            rep: dict = {"peak_mb": round(max(x[2] for x in rows), 1), "per_minute_mb": minutes}
            if role == "edges":
                peaks = [round(max(mb for _, mb in v), 1) for v in sorted(lives.values(), key=lambda v: v[0][0])]
                rep["mission_peaks_mb"] = peaks
                rep["flat"] = None
                if len(peaks) >= 6:
                    rep["growth"] = round(float(np.mean(peaks[-3:]) / np.mean(peaks[:3]) - 1), 3)
                    rep["flat"] = rep["growth"] <= MAX_GROWTH
            else:
                rep["lives"] = [life_report(np.array([x[0] for x in v]), np.array([x[1] for x in v]), warm_up)
                                for v in sorted(lives.values(), key=lambda v: v[0][0])]
                judged = [life["flat"] for life in rep["lives"] if "flat" in life]
                rep["flat"] = all(judged) if judged else None
            out[role] = rep
        return out


def life_report(ts: np.ndarray, mb: np.ndarray, warm_up: float) -> dict:
    """One process life's RSS (``ts`` s, ``mb`` MiB): its span and peak, and for a life of ``warm_up`` +
    :data:`LATE` s or more, the mean of the 30 s after the warm-up, the mean of the last 30 s, the slope over
    the second half (MiB/min, least squares) and whether both stay under :data:`MAX_GROWTH`, :data:`MAX_SLOPE`."""
    life = {"from_s": round(float(ts[0]), 1), "for_s": round(float(ts[-1] - ts[0]), 1),
            "peak_mb": round(float(mb.max()), 1)}
    early = mb[(ts >= ts[0] + warm_up) & (ts < ts[0] + warm_up + 30)]
    late = mb[ts >= ts[-1] - 30]
    half = ts >= (ts[0] + ts[-1]) / 2
    if ts[-1] - ts[0] < warm_up + LATE or len(early) < 10 or len(late) < 10 or half.sum() < 20:
        return life
    level = float(early.mean())
    slope = 60.0 * float(np.polyfit(ts[half], mb[half], 1)[0])
    growth = float(late.mean()) / level - 1
    life.update(after_warm_up_mb=round(level, 1), last_30_s_mb=round(float(late.mean()), 1),
                growth=round(growth, 3), slope_mb_per_min=round(slope, 2),
                slope_per_min=round(slope / level, 4),
                flat=bool(growth <= MAX_GROWTH and slope / level <= MAX_SLOPE))
    return life


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--minutes", type=float, default=10.0,
                    help="length of the run (at most 10, the default: the length that judges every life's memory)")
    ap.add_argument("--drones", type=int, default=4)
    ap.add_argument("--speed", type=float, default=2.0, help="replay speed of each mission (2: 12 s a mission)")
    ap.add_argument("--warm-up", type=float, default=60.0, help="s of each life before memory is judged (60)")
    ap.add_argument("--out", type=Path, default=None, help="keep logs, spools and store here (default: a temp dir)")
    ap.add_argument("--faults", default=FAULTS,
                    help=f"the fault schedule, WHAT:FRACTION of the run, comma-separated ({FAULTS}); a run with "
                         "another schedule is a diagnosis, not the benchmark")
    a = ap.parse_args(argv)
    faults = parse_faults(a.faults)
    if not 0 < a.minutes <= 10:
        raise SystemExit(f"--minutes {a.minutes}: between 0 and 10")
    if not 0 <= a.warm_up <= 300:
        raise SystemExit(f"--warm-up {a.warm_up}: between 0 and 300 s")
    out = a.out or Path(tempfile.mkdtemp(prefix="exploregs-soak-"))
    print(f"soak: {a.drones} drones replaying {DEMO.name} at speed {a.speed:g} for {a.minutes:g} min into {out}; "
          f"load average {os.getloadavg()[0]:.1f}", flush=True)
    soak = Soak(out, a.drones, a.speed)
    try:
        res = soak.run(a.minutes, faults)
    finally:
        for p in [soak.router, soak.server, *soak.edges.values(), *soak.drains]:
            if p.poll() is None:
                kill(p)
    mem = soak.memory_report(a.warm_up)
    print(f"\nmissions {res['missions']}; messages sent {res['sent']}, stored {res['stored']}, lost {res['lost']}, "
          f"duplicated {res['duplicated']}; left in the spools {res['left_in_spools']}; re-deliveries the server "
          f"dropped as duplicates (its last life) {res['server_dropped_duplicates_last_life']}")
    if res["lost_by_mission"]:
        print(f"lost by mission: {res['lost_by_mission']}")
    verdict = {None: "not judged", True: "flat", False: "NOT flat"}
    for role, m in mem.items():
        print(f"memory {role:6s} peak {m['peak_mb']:6.1f} MB; sum per minute {m['per_minute_mb']} MB; "
              f"{verdict[m['flat']]}")
        for life in m.get("lives", []):
            g = (f"; {life['after_warm_up_mb']} MB after warm-up -> {life['last_30_s_mb']} MB in its last 30 s "
                 f"({100 * life['growth']:+.1f}%), second half {life['slope_mb_per_min']:+.2f} MB/min "
                 f"({100 * life['slope_per_min']:+.2f}%/min): {verdict[life['flat']]}") if "flat" in life else \
                f" (under {a.warm_up + LATE:g} s: not judged)"
            print(f"    life from {life['from_s']} s for {life['for_s']} s: peak {life['peak_mb']} MB{g}")
        if "mission_peaks_mb" in m:
            g = f" (last 3 vs first 3: {100 * m['growth']:+.1f}%)" if "growth" in m else ""
            print(f"    peak of each mission's edge process, in order: {m['mission_peaks_mb']} MB{g}")
    flat = all(mem.get(r, {}).get("flat") for r in ("router", "server")) and mem.get("edges", {}).get("flat") \
        is not False
    print(f"memory flat after warm-up (each judged life: second half <= {100 * MAX_SLOPE:g}%/min, last 30 s within "
          f"{100 * MAX_GROWTH:g}% of after warm-up; edges' peaks within {100 * MAX_GROWTH:g}%): "
          f"{'yes' if flat else 'no'}")
    settled = (out / "logs" / "server.log").read_text(errors="replace").count(": settled (")
    print(f"missions the server let go of once settled: {settled}")
    print(f"load average at the end {os.getloadavg()[0]:.1f}; logs in {out / 'logs'}")
    (out / "soak.json").write_text(json.dumps({**res, "memory": mem, "memory_flat": flat,  # the samples: to judge again
                                               "rss_samples": [[round(t, 1), r, pid, round(mb, 2)]
                                                               for t, r, pid, mb in soak.memory]}))
    return 0 if res["lost"] == 0 and res["duplicated"] == 0 and flat else 1


if __name__ == "__main__":
    sys.exit(main())
