"""Small Zenoh processes for the security tests: ``python -m tests.zenoh_roles ROLE ...``.

- ``router CONFIG.json5``: a router from a config file (zenoh's log on stderr as RUST_LOG says).
- ``sub CLIENT SECONDS KEYEXPR...``: subscribe, print ``got <key> <payload>`` per sample, then ``done``.
- ``pub CLIENT KEY N``: put ``N`` samples on KEY (congestion control BLOCK), print ``sent N``.
- ``get CLIENT KEY``: one query, print ``reply <key> <payload>`` per reply, then ``done``.
- ``serve CLIENT SECONDS KEYEXPR``: a queryable answering with its key, and the server's presence token.

CLIENT is ``ENDPOINT[,CA[,CERT,KEY]]``: a client-mode session of :func:`shared.transport.open_session` (what
the edge and the server open), with mutual TLS when a certificate and key are given. A client the router
refuses prints ``refused: ...`` and exits 3.
"""

from __future__ import annotations

import json
import sys
import time

from shared.errors import InputError


def _open(role: str, where: str):
    """A router from its config file, or a client of ``where`` = ``ENDPOINT[,CA[,CERT,KEY]]`` (shared.transport)."""
    import zenoh

    from shared.transport import TLS, open_session

    zenoh.init_log_from_env_or("error")
    if role == "router":
        return open_session("router", config_file=where)
    endpoint, *files = where.split(",")
    ca, cert, key = (files + [None, None, None])[:3]
    tls = TLS(ca, key, cert, mtls=bool(cert and key)) if ca else None
    return open_session("client", connect=[endpoint], tls=tls)


def main(argv: list[str]) -> int:
    role, where = argv[0], argv[1]
    if role == "router":
        s = _open(role, where)
        print(f"router ready {s.zid()}", flush=True)
        while True:
            time.sleep(1)
    try:
        s = _open(role, where)
    except InputError as e:  # the refusal is what the test looks for
        print(f"refused: {e}", flush=True)
        return 3
    print("open", flush=True)
    if role == "sub":
        seconds = float(argv[2])
        subs = [s.declare_subscriber(k, lambda smp: print(f"got {smp.key_expr} {smp.payload.to_string()}",
                                                          flush=True)) for k in argv[3:]]
        print("subscribed", flush=True)
        time.sleep(seconds)
        for sub in subs:
            sub.undeclare()
    elif role == "pub":
        import zenoh

        key, n = argv[2], int(argv[3])
        time.sleep(0.5)
        for k in range(n):
            s.put(key, json.dumps({"k": k}), congestion_control=zenoh.CongestionControl.BLOCK)
        time.sleep(0.5)
        print(f"sent {n}", flush=True)
    elif role == "get":
        for r in s.get(argv[2], timeout=3.0):
            if r.ok is not None:
                print(f"reply {r.ok.key_expr} {r.ok.payload.to_string()}", flush=True)
    elif role == "serve":
        seconds, key = float(argv[2]), argv[3]
        q = s.declare_queryable(key, lambda query: query.reply(query.key_expr, f"stored {query.key_expr}"))
        tok = s.liveliness().declare_token("exploregs/_server/s1/_/presence")
        print("serving", flush=True)
        time.sleep(seconds)
        tok.undeclare()
        q.undeclare()
    print("done", flush=True)
    s.close()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
