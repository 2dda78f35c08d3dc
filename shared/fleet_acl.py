"""Who may do what on a fleet's router: the Zenoh ``access_control`` section and a secure router config.

Identities are the common names of the certificates the router verifies (mutual TLS, ``infra/make_certs.py``):
a drone ``<fleet>-<drone>``, the server ``exploregs-server`` (or the CN you gave it). Everything is denied unless
a rule allows it, in both directions (``ingress``: what the router accepts from an identity; ``egress``: what it
forwards to that identity):

- a drone D of fleet F may send (ingress) puts under ``exploregs/F/D/**`` and its presence token, ``get`` its own
  ``.../stored`` acknowledgements, subscribe to its own ``.../result/**`` and ``.../stored`` (the acknowledgements
  the server pushes) and watch the server's presence; it receives (egress) only its own results and
  acknowledgements, the replies to its own queries and the server's presence;
- the server may subscribe to every key, answer ``stored`` queries, put ``result/**`` and ``stored`` for any drone,
  declare its presence and watch every presence; it receives every drone's data, queries and presence;
- a viewer (``exploregs-viewer``, the ground-station page) may subscribe to and watch every key and sends
  nothing.

So drone A can neither publish under drone B's keys nor read B's results, and only the server reads every
drone's data. Denials are silent to the client (its put is dropped); the router logs them (``RUST_LOG``
``zenoh::net::routing::interceptor::access_control=debug``). Key layout: :mod:`shared.wire` (WIRE.md).
"""

from __future__ import annotations

import json
from pathlib import Path

PREFIX = "exploregs"
SERVER_CN = "exploregs-server"
VIEWER_CN = "exploregs-viewer"
# every kind of message the access control filters in Zenoh 1.x
ALL_MESSAGES = ("put", "delete", "declare_subscriber", "query", "reply", "declare_queryable", "liveliness_token",
                "liveliness_query", "declare_liveliness_subscriber")


def _rule(rid: str, messages: list[str], flows: list[str], keys: list[str]) -> dict:
    return {"id": rid, "messages": messages, "flows": flows, "permission": "allow", "key_exprs": keys}


def access_control(fleet: str, drones: list[str], server_cns: list[str] | tuple[str, ...] = (SERVER_CN,),
                   viewer_cns: list[str] | tuple[str, ...] = (VIEWER_CN,)) -> dict:
    """The ``access_control`` section for ``fleet``'s ``drones`` and the server identities (see the module docs)."""
    server_presence = f"{PREFIX}/_server/**"
    rules, subjects, policies = [], [], []
    for d in drones:
        own = f"{PREFIX}/{fleet}/{d}"
        rules += [
            _rule(f"{d}-send", ["put", "delete", "liveliness_token"], ["ingress"], [f"{own}/**"]),
            _rule(f"{d}-ask", ["query", "declare_subscriber"], ["ingress"], [f"{own}/*/stored", f"{own}/*/result/**"]),
            _rule(f"{d}-receive", ["put", "delete", "reply"], ["egress"], [f"{own}/*/result/**", f"{own}/*/stored"]),
            # the server's presence: a drone re-sends its spool when a server comes (back)
            _rule(f"{d}-server-presence", ["declare_liveliness_subscriber", "liveliness_query"], ["ingress"],
                  [server_presence]),
            _rule(f"{d}-server-presence-in", ["liveliness_token", "reply"], ["egress"], [server_presence]),
        ]
        subjects.append({"id": f"drone-{d}", "cert_common_names": [f"{fleet}-{d}"]})
        policies.append({"id": f"drone-{d}", "subjects": [f"drone-{d}"],
                         "rules": [f"{d}-send", f"{d}-ask", f"{d}-receive", f"{d}-server-presence",
                                   f"{d}-server-presence-in"]})
    every = f"{PREFIX}/**"
    rules += [
        _rule("server-listen", ["declare_subscriber", "declare_queryable", "declare_liveliness_subscriber",
                                "liveliness_query"], ["ingress"], [every]),
        _rule("server-send", ["put", "delete", "reply"], ["ingress"], [f"{PREFIX}/*/*/*/result/**",
                                                                       f"{PREFIX}/*/*/*/stored"]),
        _rule("server-presence", ["liveliness_token"], ["ingress"], [server_presence]),
        _rule("server-receive", ["put", "delete", "query", "liveliness_token", "reply"], ["egress"], [every]),
    ]
    subjects.append({"id": "server", "cert_common_names": list(server_cns)})
    policies.append({"id": "server", "subjects": ["server"],
                     "rules": ["server-listen", "server-send", "server-presence", "server-receive"]})
    # a ground-station page: watches everything, sends nothing
    rules += [
        _rule("viewer-listen", ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query"],
              ["ingress"], [every]),
        _rule("viewer-receive", ["put", "delete", "liveliness_token", "reply"], ["egress"], [every]),
    ]
    subjects.append({"id": "viewer", "cert_common_names": list(viewer_cns)})
    policies.append({"id": "viewer", "subjects": ["viewer"], "rules": ["viewer-listen", "viewer-receive"]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects,
            "policies": policies}


def router_config(fleet: str, drones: list[str], server_cn: str, listen: list[str], ca: str | Path,
                  cert: str | Path, key: str | Path) -> dict:
    """A full router config: mode router on ``listen`` (``tls/HOST:PORT``), mutual TLS with the fleet CA, no
    scouting (clients dial the router; in client mode every message passes it and its access control)."""
    return {
        "mode": "router",
        "listen": {"endpoints": list(listen)},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "transport": {"link": {
            "protocols": ["tls"],  # no plain tcp link can be opened to this router
            "tls": {"root_ca_certificate": str(ca), "listen_certificate": str(cert),
                    "listen_private_key": str(key), "enable_mtls": True},
        }},
        "access_control": access_control(fleet, drones, [server_cn]),
    }


def write_router_config(path: str | Path, fleet: str, drones: list[str], server_cn: str, listen: list[str],
                        ca: str | Path, cert: str | Path, key: str | Path) -> Path:
    """Write :func:`router_config` as ``path`` (JSON is JSON5; ``exploregs router --zenoh-config PATH`` reads it)."""
    from shared.files import write_text

    cfg = router_config(fleet, drones, server_cn, listen, ca, cert, key)
    head = (f"// ExploreGS router for fleet {fleet}: mutual TLS, deny by default (shared/fleet_acl.py; regenerate\n"
            "// with infra/make_certs.py when drones change)\n")
    return write_text(path, head + json.dumps(cfg, indent=2) + "\n")
