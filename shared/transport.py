"""Zenoh sessions, opened from one place: client, peer or router, endpoints explicit, scouting and shared
memory off.

Every process of the distributed system (edge, server, router, viewer, tests) opens its session here, so
they agree on the settings: multicast and gossip scouting are always off (endpoints are given), Zenoh's shared
memory is always off (:data:`SHARED_MEMORY`), TLS takes certificate file paths, and ``--zenoh-config FILE.json5`` is a
full Zenoh config file whose settings this module overrides only where the caller gave a value (mode,
endpoints, TLS paths, scouting, shared memory).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from shared.errors import InputError

DEFAULT_PORT = 7447
MODES = ("client", "peer", "router")
SHARED_MEMORY = False
"""Zenoh's shared-memory transport (on by default in zenoh 1.x: every session that sends a message over 3 kB to
a process on the same host makes a 16 MiB pool for it) stays off. A process that receives such buffers (the
router, the server) maps and mlocks each sender's pool and keeps it after the sender is gone (eclipse-zenoh/zenoh
#2787, reported on 1.9, seen here on 1.10.2): a router on the ground station grows 16 MiB with every mission's
edge process. Measured (``benchmarks/router_sessions.py --sessions 20 --puts 300``): the router's RSS 29 -> 333 MiB
over the 20 sessions, 22 /dev/shm segments mapped, with this set True; 29 -> 31 MiB and none as it is. Drones
reach the ground station over a network, where shared memory never applies."""


@dataclass(frozen=True)
class TLS:
    """Certificate file paths (PEM). ``root_ca`` verifies the peer; key+cert identify this side (mTLS)."""

    root_ca: str | None = None
    key: str | None = None
    cert: str | None = None
    mtls: bool = False


def check_endpoint(endpoint: str) -> str:
    """``proto/host:port`` with a known protocol; a malformed endpoint raises InputError naming it."""
    proto, _, addr = endpoint.partition("/")
    if proto not in ("tcp", "udp", "tls", "quic", "ws", "unixsock-stream") or not addr:
        raise InputError(f"endpoint {endpoint!r} is not proto/host:port (tcp, udp, tls, quic, ws)")
    if proto != "unixsock-stream":
        host, sep, port = addr.split("#")[0].rpartition(":")
        if not sep or not host or not port.isdigit() or not 0 <= int(port) <= 65535:
            raise InputError(f"endpoint {endpoint!r} lacks host:port")
    return endpoint


def zenoh_config(mode: str = "client", connect: list[str] | tuple[str, ...] = (),
                 listen: list[str] | tuple[str, ...] = (), config_file: str | Path | None = None,
                 tls: TLS | None = None, lease_ms: int | None = None):
    """A ``zenoh.Config``: ``config_file`` (json5) first, then mode, endpoints, TLS, scouting and shared memory off on
    top."""
    import zenoh

    if mode not in MODES:
        raise InputError(f"zenoh mode {mode!r} is not one of {MODES}")
    if config_file is not None:
        path = Path(config_file)
        if not path.is_file():
            raise InputError(f"zenoh config {path} does not exist")
        try:
            cfg = zenoh.Config.from_file(str(path))
        except Exception as e:  # zenoh raises ZError on any parse/validation failure
            raise InputError(f"zenoh config {path} is not a valid Zenoh json5 config: {e}") from e
    else:
        cfg = zenoh.Config()

    def put(key: str, value) -> None:
        try:
            cfg.insert_json5(key, json.dumps(value))
        except Exception as e:
            raise InputError(f"zenoh setting {key}={value!r} refused: {e}") from e

    put("mode", mode)
    if connect:
        put("connect/endpoints", [check_endpoint(e) for e in connect])
    if listen:
        put("listen/endpoints", [check_endpoint(e) for e in listen])
    put("scouting/multicast/enabled", False)
    put("scouting/gossip/enabled", False)
    put("transport/shared_memory/enabled", SHARED_MEMORY)
    if lease_ms is not None:
        put("transport/link/tx/lease", int(lease_ms))
        put("transport/link/tx/keep_alive", 4)
    if tls is not None:
        for name, value in (("root_ca_certificate", tls.root_ca), ("listen_private_key", tls.key),
                            ("listen_certificate", tls.cert), ("connect_private_key", tls.key),
                            ("connect_certificate", tls.cert)):
            if value is not None:
                if not Path(value).is_file():
                    raise InputError(f"TLS file {value} ({name}) does not exist")
                put(f"transport/link/tls/{name}", str(value))
        if tls.mtls:
            put("transport/link/tls/enable_mtls", True)
    return cfg


def open_session(mode: str = "client", connect: list[str] | tuple[str, ...] = (),
                 listen: list[str] | tuple[str, ...] = (), config_file: str | Path | None = None,
                 tls: TLS | None = None, lease_ms: int | None = None):
    """Open a ``zenoh.Session`` with :func:`zenoh_config`; a router that cannot listen raises InputError."""
    import zenoh

    cfg = zenoh_config(mode, connect, listen, config_file, tls, lease_ms)
    try:
        return zenoh.open(cfg)
    except Exception as e:
        where = ", ".join([*connect, *listen]) or str(config_file or "defaults")
        raise InputError(f"cannot open a zenoh {mode} session ({where}): {e}") from e


def add_arguments(parser, connect: bool = True, listen: bool = False) -> None:
    """The transport flags every networked command takes: endpoints, --zenoh-config, TLS files."""
    if connect:
        parser.add_argument("--connect", action="append", default=None, metavar="ENDPOINT",
                            help=f"router endpoint (tcp/HOST:{DEFAULT_PORT}); repeatable")
    if listen:
        parser.add_argument("--listen", action="append", default=None, metavar="ENDPOINT",
                            help=f"endpoint to listen on (default tcp/0.0.0.0:{DEFAULT_PORT}); repeatable")
    parser.add_argument("--zenoh-config", default=None, metavar="FILE.json5",
                        help="a Zenoh json5 config file; flags given here override it")
    parser.add_argument("--tls-root-ca", default=None, help="PEM root CA that signs the peers' certificates")
    parser.add_argument("--tls-key", default=None, help="PEM private key of this side (mTLS)")
    parser.add_argument("--tls-cert", default=None, help="PEM certificate of this side (mTLS)")


def link_settings(args, base=None) -> dict:  # noqa: ANN001 - parsed flags; a config with these fields
    """``connect``, ``zenoh_config`` and ``tls`` of :func:`add_arguments`' flags; a flag not given keeps ``base``'s
    value (the settings a ``--config FILE`` rerun starts from)."""
    tls = tls_from_args(args)
    return {"connect": args.connect or (list(base.connect) if base is not None else []),
            "zenoh_config": args.zenoh_config or (base.zenoh_config if base is not None else None),
            "tls": tls if tls is not None or base is None else base.tls}


def tls_from_args(args) -> TLS | None:
    """The :class:`TLS` of parsed :func:`add_arguments` flags, or None when none was given."""
    if not (args.tls_root_ca or args.tls_key or args.tls_cert):
        return None
    return TLS(args.tls_root_ca, args.tls_key, args.tls_cert, mtls=bool(args.tls_key and args.tls_cert))
