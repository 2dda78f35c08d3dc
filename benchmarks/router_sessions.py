"""The router's memory over many drone sessions: ``exploregs router`` alone, client sessions one after another.

    .venv/bin/python benchmarks/router_sessions.py [--sessions 3000] [--puts 5] [--size 60000] [--missions K]

A long-lived session stands in for the server (a subscriber on every mission's keyframes, a ``stored`` queryable,
its presence token); each drone session, as an edge's mission does, declares its presence token and a subscriber
on its own mission's results, puts ``--puts`` keyframe-sized messages on its mission's keys, asks ``stored``,
and closes. Each session is its own mission (its own key expressions, as in the field), or with ``--missions K``
the sessions cycle through K mission keys (telling growth per session from growth per key expression the router
has seen). Printed ten times over the run: the sessions so far, the messages the stand-in received and the
router's resident set size; at the end the shared-memory segments the router maps (``/dev/shm`` in its maps).
Sessions are opened by ``shared.transport`` (so with ``SHARED_MEMORY`` as it is set there).

Verdict, fixed before any run: the router's memory is **flat** when over the second half of the sessions its
resident set grows by at most ``--flat-kb`` (0.1) kB a session, the least-squares slope over a sample every
``sessions / 100`` sessions: 1 MiB per 10,000 sessions, about a week of a 10-drone fleet flying six missions an
hour each. The first half is the warm-up (allocator arenas, zenoh's tables reaching their size). Exit 1 otherwise.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from shared.procs import free_port, start_exploregs, stop  # noqa: E402
from shared.transport import open_session  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sessions", type=int, default=3000)
    ap.add_argument("--puts", type=int, default=5, help="messages a session puts")
    ap.add_argument("--size", type=int, default=60_000, help="bytes a message (a keyframe is about 60 kB)")
    ap.add_argument("--queries", type=int, default=1,
                    help="`stored` queries a session (an edge polls every 20 ms while messages are in flight)")
    ap.add_argument("--missions", type=int, default=0,
                    help="distinct mission keys the sessions cycle through (0: every session its own, as missions are)")
    ap.add_argument("--flat-kb", type=float, default=0.1, help="most growth a session over the second half (kB)")
    a = ap.parse_args(argv)
    if a.sessions < 10 or a.puts < 0 or a.size < 1 or a.queries < 0:
        raise SystemExit("--sessions 10 or more, --puts 0 or more, --size 1 or more, --queries 0 or more")
    import numpy as np
    import psutil
    import zenoh

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    log = Path(tempfile.mkdtemp(prefix="exploregs-router-sessions-")) / "router.log"
    router = start_exploregs(["router", "--listen", endpoint], log, ready="router ready")
    rss = psutil.Process(router.pid).memory_info
    got = [0]
    samples: list[tuple[int, float]] = []  # (sessions, router RSS MiB)
    server = open_session("client", [endpoint])
    decls = [server.declare_subscriber("exploregs/*/*/*/keyframe/*", lambda s: got.__setitem__(0, got[0] + 1)),
             server.declare_queryable("exploregs/*/*/*/stored", lambda q: q.reply(str(q.key_expr), b"ok")),
             server.liveliness().declare_token("exploregs/_server/bench/_/presence")]
    payload = os.urandom(a.size)
    block = zenoh.CongestionControl.BLOCK
    keys = f"{a.missions} mission keys in turn" if a.missions else "a mission key each"
    print(f"router sessions: {a.sessions} sessions ({keys}) of {a.puts} x {a.size} B and {a.queries} queries "
          f"through {endpoint}; load average {os.getloadavg()[0]:.1f}; router RSS at the start "
          f"{rss().rss / 2**20:.2f} MiB", flush=True)
    t0 = time.monotonic()
    rc = 1
    try:
        for c in range(a.sessions):
            s = open_session("client", [endpoint])
            m = c % a.missions if a.missions else c
            base = f"exploregs/bench/d{m % 4}/m{m:05d}"
            token = s.liveliness().declare_token(f"{base}/presence")
            results = s.declare_subscriber(f"{base}/result/**", lambda _: None)
            for k in range(a.puts):
                s.put(f"{base}/keyframe/{k}", payload, congestion_control=block)
            for _ in range(a.queries):
                list(s.get(f"{base}/stored", timeout=2.0))
            results.undeclare()
            token.undeclare()
            s.close()
            if (c + 1) % max(1, a.sessions // 100) == 0:
                samples.append((c + 1, rss().rss / 2**20))
            if (c + 1) % (a.sessions // 10) == 0:
                print(f"after {c + 1:5d} sessions ({time.monotonic() - t0:5.1f} s): {got[0]:6d} messages received, "
                      f"router RSS {rss().rss / 2**20:6.2f} MiB", flush=True)
        shm = sum("/dev/shm" in line for line in Path(f"/proc/{router.pid}/maps").read_text().splitlines())
        print(f"shared-memory segments the router maps: {shm}; load average at the end {os.getloadavg()[0]:.1f}")
        half = [x for x in samples if x[0] > a.sessions // 2]
        n = np.array([x[0] for x in half], float)
        kb = float(np.polyfit(n, [x[1] for x in half], 1)[0]) * 1024 if len(half) >= 2 else float("nan")
        flat = kb <= a.flat_kb
        print(f"second half ({int(n[0])}-{int(n[-1])} sessions): {kb:+.3f} kB a session "
              f"({kb * 10_000 / 1024:+.2f} MiB per 10,000), {half[0][1]:.2f} -> {half[-1][1]:.2f} MiB; verdict: "
              f"{'flat' if flat else 'NOT flat'} (rule: <= {a.flat_kb} kB a session)", flush=True)
        rc = 0 if flat else 1
    finally:
        for d in decls:
            d.undeclare()
        server.close()
        stop(router)
    return rc


if __name__ == "__main__":
    rc = main()
    sys.stdout.flush()
    os._exit(rc)  # a zenoh session's threads can hold the interpreter's exit
