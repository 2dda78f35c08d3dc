"""The ground station's Zenoh router: a session in ``mode: "router"`` opened from Python (zenohd is not
installable here; the Python binding routes as zenohd does, but has no storage plugin: the server stores).

It also watches presence, so the ground station's log shows each drone and server join and leave (offline =
liveliness DELETE, within the lease).
"""

from __future__ import annotations

import signal
import sys
import threading
import time
from pathlib import Path

from shared.transport import DEFAULT_PORT, TLS, open_session


def log(msg: str) -> None:
    print(f"[router {time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)


def run_router(listen: list[str] | None = None, config_file: str | Path | None = None, tls: TLS | None = None,
               stop: threading.Event | None = None) -> int:
    """Route until SIGINT/SIGTERM (or ``stop``); logs presence changes. Returns the exit status."""
    import zenoh

    from shared.memtrace import start_from_env, steady_heap

    steady_heap()  # before Zenoh's threads start
    start_from_env("router")
    # zenoh's own log on stderr: warnings by default (refused TLS handshakes), RUST_LOG for more (e.g. the access
    # control's denials: zenoh::net::routing::interceptor::access_control=trace)
    zenoh.init_log_from_env_or("warn")
    listen = listen or ([] if config_file else [f"tcp/0.0.0.0:{DEFAULT_PORT}"])
    session = open_session("router", listen=listen, config_file=config_file, tls=tls)
    stop = stop or threading.Event()

    def presence(sample) -> None:
        state = "online" if sample.kind == zenoh.SampleKind.PUT else "offline"
        log(f"presence {state}: {sample.key_expr}")

    sub = session.liveliness().declare_subscriber("exploregs/**", presence, history=True)
    where = ", ".join(listen) or f"the endpoints of {config_file}"
    log(f"listening on {where} (zid {session.zid()})")
    print(f"router ready: {where}", flush=True)
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: stop.set())
    try:
        while not stop.wait(0.5):
            pass
    finally:
        sub.undeclare()
        session.close()
        log("stopped")
    return 0
