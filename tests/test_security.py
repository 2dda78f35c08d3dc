"""Mutual TLS and access control on the fleet's router, with real processes on loopback: a router from the
config :mod:`shared.fleet_acl` writes, certificates from ``infra/make_certs.py``, clients opened by
:mod:`shared.transport` as the edge and the server open theirs. Denials are silent to clients, so each test
checks both what arrived and the router's own log of the refusal."""

from __future__ import annotations

import importlib.util
import re
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

from shared.fleet_acl import ALL_MESSAGES, access_control, write_router_config
from tests import procs
from tests.procs import free_port, stop, wait_line

REPO = Path(__file__).resolve().parents[1]
ACL_LOG = "error,zenoh::net::routing::interceptor::access_control=trace,zenoh_link_tls=warn"


def _make_certs():
    spec = importlib.util.spec_from_file_location("make_certs", REPO / "infra" / "make_certs.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["make_certs"] = mod
    spec.loader.exec_module(mod)
    return mod


make_certs = _make_certs()


def start(args: list[str], log: Path, rust_log: str = "error") -> subprocess.Popen:
    """A role of :mod:`tests.zenoh_roles` (``ROLE ARGS...``), its zenoh log at ``rust_log``."""
    return procs.start(["tests.zenoh_roles", *map(str, args)], log, {"RUST_LOG": rust_log, "NO_COLOR": "1"})


def read(log: Path) -> str:
    """A process's log without the terminal colours zenoh's logger may add."""
    return re.sub(r"\x1b\[[0-9;]*m", "", log.read_text(errors="replace")) if log.exists() else ""


def finish(proc: subprocess.Popen, log: Path, timeout: float = 30.0) -> tuple[int, list[str]]:
    rc = proc.wait(timeout)
    return rc, [ln for ln in read(log).splitlines() if not re.match(r"\d{4}-\d\d-\d\dT", ln)]


@dataclass
class Setup:
    tmp: Path
    certs: make_certs.Fleet
    rogue: make_certs.Fleet
    port: int
    router_log: Path

    @property
    def endpoint(self) -> str:
        return f"tls/localhost:{self.port}"  # the name in the router's certificate

    def client(self, who: str, fleet: make_certs.Fleet | None = None) -> str:
        """The CLIENT argument of tests.zenoh_roles for a drone id, "server" or "anonymous" (the CA only)."""
        f = fleet or self.certs
        if who == "anonymous":
            return f"{self.endpoint},{f.ca_cert}"
        ident = {"server": f.server, "viewer": f.viewer}.get(who) or f.drones[who]
        return f"{self.endpoint},{self.certs.ca_cert},{ident.cert},{ident.key}"

    def router_denials(self, cn: str, what: str, key: str) -> list[str]:
        return [ln for ln in read(self.router_log).splitlines()
                if f"CertCommonName({cn})" in ln and f"unauthorized to {what}" in ln and ln.rstrip().endswith(key)]


@pytest.fixture(scope="module")
def fleet(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("fleet")
    certs = make_certs.make_fleet(tmp / "certs", "fleet1", ["drone1", "drone2"])
    rogue = make_certs.make_fleet(tmp / "rogue", "fleet1", ["drone1"])  # the same names, signed by another CA
    port = free_port()
    cfg = write_router_config(tmp / "router-secure.json5", "fleet1", ["drone1", "drone2"], certs.server.cn,
                              [f"tls/127.0.0.1:{port}"], certs.ca_cert, certs.router.cert, certs.router.key)
    log = tmp / "router.log"
    router = start(["router", cfg], log, ACL_LOG)
    wait_line(log, "router ready", router, 30)
    yield Setup(tmp, certs, rogue, port, log)
    stop(router)


def test_certificates_name_each_identity(fleet):
    from cryptography import x509
    from cryptography.hazmat.primitives.serialization import load_pem_private_key

    def cn(path: Path) -> str:
        cert = x509.load_pem_x509_certificate(path.read_bytes())
        return cert.subject.get_attributes_for_oid(x509.oid.NameOID.COMMON_NAME)[0].value

    c = fleet.certs
    assert [cn(c.drones[d].cert) for d in ("drone1", "drone2")] == ["fleet1-drone1", "fleet1-drone2"]
    assert cn(c.server.cert) == "exploregs-server"
    router = x509.load_pem_x509_certificate(c.router.cert.read_bytes())
    san = router.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert "localhost" in san.get_values_for_type(x509.DNSName)
    assert [str(a) for a in san.get_values_for_type(x509.IPAddress)] == ["127.0.0.1"]
    key_pem = c.drones["drone1"].key.read_bytes()
    assert key_pem.startswith(b"-----BEGIN PRIVATE KEY-----")  # PKCS#8
    load_pem_private_key(key_pem, None)
    assert (c.drones["drone1"].key.stat().st_mode & 0o777) == 0o600


def test_adding_a_drone_keeps_the_fleets_ca(tmp_path):
    from cryptography import x509

    first = make_certs.make_fleet(tmp_path, "f", ["a"])
    ca_pem = first.ca_cert.read_bytes()
    second = make_certs.make_fleet(tmp_path, "f", ["a", "b"])
    assert second.ca_cert.read_bytes() == ca_pem
    ca = x509.load_pem_x509_certificate(ca_pem)
    x509.load_pem_x509_certificate(second.drones["b"].cert.read_bytes()).verify_directly_issued_by(ca)
    with pytest.raises(ValueError, match="key chunk"):
        make_certs.make_fleet(tmp_path / "x", "f", ["a/b"])


def test_access_control_denies_by_default_in_both_directions():
    acl = access_control("f", ["a", "b"])
    assert acl["enabled"] and acl["default_permission"] == "deny"
    rules = {r["id"]: r for r in acl["rules"]}
    assert all(set(r["messages"]) <= set(ALL_MESSAGES) and r["permission"] == "allow" for r in rules.values())
    for d in ("a", "b"):
        policy = next(p for p in acl["policies"] if p["subjects"] == [f"drone-{d}"])
        keys = [k for r in policy["rules"] for k in rules[r]["key_exprs"]]
        assert all(k.startswith(f"exploregs/f/{d}/") or k.startswith("exploregs/_server/") for k in keys), keys
        flows = {f for r in policy["rules"] for f in rules[r]["flows"]}
        assert flows == {"ingress", "egress"}
    subjects = {s["id"]: s["cert_common_names"] for s in acl["subjects"]}
    assert subjects == {"drone-a": ["f-a"], "drone-b": ["f-b"], "server": ["exploregs-server"],
                        "viewer": ["exploregs-viewer"]}
    viewer = next(p for p in acl["policies"] if p["subjects"] == ["viewer"])
    sent = {m for r in viewer["rules"] if "ingress" in rules[r]["flows"] for m in rules[r]["messages"]}
    assert not sent & {"put", "delete", "query", "reply", "declare_queryable", "liveliness_token"}


def test_a_client_without_the_fleets_certificate_is_refused(fleet):
    t = fleet.tmp
    tries = {"anonymous": fleet.client("anonymous"),  # verifies the router, shows no certificate
             "rogue": fleet.client("drone1", fleet.rogue),  # trusts the fleet's CA, shows a look-alike certificate
             "plain-tcp": f"tcp/127.0.0.1:{fleet.port}",
             "good": fleet.client("drone1")}
    procs = {n: start(["pub", c, "exploregs/fleet1/drone1/m1/telemetry/0", "1"], t / f"try-{n}.log")
             for n, c in tries.items()}
    out = {n: finish(p, t / f"try-{n}.log") for n, p in procs.items()}
    for n in ("anonymous", "rogue", "plain-tcp"):
        rc, lines = out[n]
        assert rc == 3 and any(ln.startswith("refused:") for ln in lines), (n, lines)
    assert out["good"][0] == 0 and "sent 1" in out["good"][1]
    log = read(fleet.router_log)
    # each refusal in the router's own words
    assert "peer sent no certificates" in log  # the anonymous client
    assert "invalid peer certificate" in log  # the look-alike (a CA of the same name, another key)
    assert "received corrupt message" in log  # plain TCP on the TLS port


def test_a_drone_cannot_publish_under_another_drones_keys(fleet):
    t = fleet.tmp
    server = start(["sub", fleet.client("server"), 6, "exploregs/**"], t / "pub-server.log")
    wait_line(t / "pub-server.log", "subscribed", server, 30)
    time.sleep(0.5)
    own = start(["pub", fleet.client("drone1"), "exploregs/fleet1/drone1/m1/keyframe/0", 3], t / "pub-own.log")
    other = start(["pub", fleet.client("drone1"), "exploregs/fleet1/drone2/m1/keyframe/0", 3], t / "pub-other.log")
    two = start(["pub", fleet.client("drone2"), "exploregs/fleet1/drone2/m1/keyframe/1", 2], t / "pub-two.log")
    # under its own keys, but the server's topics: a forged acknowledgement and a forged result
    forged = {k: start(["pub", fleet.client("drone1"), f"exploregs/fleet1/drone1/m1/{k}", 1], t / f"pub-{k[-6:]}.log")
              for k in ("stored", "result/summary")}
    for p, name in ((own, "own"), (other, "other"), (two, "two")):
        rc, lines = finish(p, t / f"pub-{name}.log")
        assert rc == 0 and lines[-2:] == [f"sent {3 if name != 'two' else 2}", "done"], lines  # silent to the sender
    for k, p in forged.items():
        rc, lines = finish(p, t / f"pub-{k[-6:]}.log")
        assert rc == 0 and lines[-2:] == ["sent 1", "done"], lines
    _, got = finish(server, t / "pub-server.log")
    keys = [ln.split()[1] for ln in got if ln.startswith("got ")]
    # the server reads every drone's keys: drone1's own three and drone2's two, nothing drone1 put under drone2
    assert keys.count("exploregs/fleet1/drone1/m1/keyframe/0") == 3
    assert keys.count("exploregs/fleet1/drone2/m1/keyframe/1") == 2
    assert "exploregs/fleet1/drone2/m1/keyframe/0" not in keys
    assert fleet.router_denials("fleet1-drone1", "Put (ingress)", "exploregs/fleet1/drone2/m1/keyframe/0")
    for k in forged:
        assert f"exploregs/fleet1/drone1/m1/{k}" not in keys
        assert fleet.router_denials("fleet1-drone1", "Put (ingress)", f"exploregs/fleet1/drone1/m1/{k}")


def test_a_drone_reads_only_its_own_results(fleet):
    t = fleet.tmp
    one = start(["sub", fleet.client("drone1"), 5, "exploregs/fleet1/drone1/*/result/**"], t / "res-one.log")
    # drone2 tries drone1's results by name and by wildcard, beside its own
    two = start(["sub", fleet.client("drone2"), 5, "exploregs/fleet1/drone1/*/result/**", "exploregs/**",
                 "exploregs/fleet1/drone2/*/result/**"], t / "res-two.log")
    for log, proc in (("res-one.log", one), ("res-two.log", two)):
        wait_line(t / log, "subscribed", proc, 30)
    time.sleep(0.5)
    for d in ("drone1", "drone2"):
        rc, _ = finish(start(["pub", fleet.client("server"), f"exploregs/fleet1/{d}/m1/result/progress", 2],
                             t / f"res-pub-{d}.log"), t / f"res-pub-{d}.log")
        assert rc == 0
    _, got1 = finish(one, t / "res-one.log")
    _, got2 = finish(two, t / "res-two.log")
    keys1 = [ln.split()[1] for ln in got1 if ln.startswith("got ")]
    keys2 = [ln.split()[1] for ln in got2 if ln.startswith("got ")]
    assert keys1 == ["exploregs/fleet1/drone1/m1/result/progress"] * 2
    # each of drone2's subscribers that matches gets its own copy (its session delivers locally), but only of its
    # own results: the router never forwarded drone1's
    assert set(keys2) == {"exploregs/fleet1/drone2/m1/result/progress"} and len(keys2) >= 2
    assert fleet.router_denials("fleet1-drone2", "Declare Subscriber (ingress)", "exploregs/fleet1/drone1/*/result/**")
    assert fleet.router_denials("fleet1-drone2", "Declare Subscriber (ingress)", "exploregs/**")


def test_a_drone_queries_only_its_own_acknowledgements(fleet):
    t = fleet.tmp
    serve = start(["serve", fleet.client("server"), 5, "exploregs/*/*/*/stored"], t / "ack-serve.log")
    wait_line(t / "ack-serve.log", "serving", serve, 30)
    time.sleep(0.5)
    own = start(["get", fleet.client("drone1"), "exploregs/fleet1/drone1/m1/stored"], t / "ack-own.log")
    other = start(["get", fleet.client("drone1"), "exploregs/fleet1/drone2/m1/stored"], t / "ack-other.log")
    _, own_lines = finish(own, t / "ack-own.log")
    _, other_lines = finish(other, t / "ack-other.log")
    finish(serve, t / "ack-serve.log")
    assert [ln for ln in own_lines if ln.startswith("reply ")] == [
        "reply exploregs/fleet1/drone1/m1/stored stored exploregs/fleet1/drone1/m1/stored"]
    assert not [ln for ln in other_lines if ln.startswith("reply ")] and "done" in other_lines
    assert fleet.router_denials("fleet1-drone1", "Query (ingress)", "exploregs/fleet1/drone2/m1/stored")


def test_the_viewer_watches_every_drone_and_sends_nothing(fleet):
    t = fleet.tmp
    viewer = start(["sub", fleet.client("viewer"), 5, "exploregs/**"], t / "view-sub.log")
    wait_line(t / "view-sub.log", "subscribed", viewer, 30)
    time.sleep(0.5)
    server = start(["sub", fleet.client("server"), 4, "exploregs/**"], t / "view-server.log")
    wait_line(t / "view-server.log", "subscribed", server, 30)
    time.sleep(0.5)
    for who, key in (("drone1", "exploregs/fleet1/drone1/m3/telemetry/0"),
                     ("drone2", "exploregs/fleet1/drone2/m3/telemetry/0"),
                     ("viewer", "exploregs/fleet1/drone1/m3/result/progress")):
        rc, _ = finish(start(["pub", fleet.client(who), key, 1], t / f"view-pub-{who}.log"), t / f"view-pub-{who}.log")
        assert rc == 0
    _, seen = finish(viewer, t / "view-sub.log")
    _, at_server = finish(server, t / "view-server.log")
    keys = {ln.split()[1] for ln in seen if ln.startswith("got ")}
    assert keys == {"exploregs/fleet1/drone1/m3/telemetry/0", "exploregs/fleet1/drone2/m3/telemetry/0"}
    assert not any("result/progress" in ln for ln in at_server)  # the viewer's put went nowhere
    assert fleet.router_denials("exploregs-viewer", "Put (ingress)", "exploregs/fleet1/drone1/m3/result/progress")


def test_the_live_viewer_reads_the_fleet_with_its_certificate_and_publishes_nothing(fleet):
    """``exploregs view --connect`` with the viewer's certificate (``exploregs-viewer``) on the secure router: its
    page shows a drone's telemetry and the server's progress for it; without a certificate it stops with a
    one-line error; the viewer's session (:class:`exploregs.view.live.ZenohFeed`) cannot put drone data or
    results: the server never gets them and the router logs the denials."""
    import json as _json
    import urllib.request

    from exploregs.view.live import Fleet, ZenohFeed
    from shared import wire
    from shared.transport import TLS, open_session

    t, c = fleet.tmp, fleet.certs

    def tls(ident) -> TLS:  # noqa: ANN001
        return TLS(str(c.ca_cert), str(ident.key), str(ident.cert), mtls=True)

    def view(*files: str) -> tuple[subprocess.Popen, Path]:
        log = t / f"view-cli-{len(files)}.log"
        p = procs.start(["exploregs", "view", "--connect", fleet.endpoint, "--port", "0", "--tls-root-ca",
                         str(c.ca_cert), *files], log, {"RUST_LOG": "error"})
        return p, log

    refused, refused_log = view()  # the CA only: the router asks for a certificate
    assert refused.wait(60) != 0
    lines = [ln for ln in read(refused_log).splitlines() if ln.strip() and not re.match(r"\d{4}-\d\d-\d\dT", ln)]
    assert lines and "cannot open a zenoh client session" in lines[-1] and "Traceback" not in read(refused_log)

    viewer, log = view("--tls-cert", str(c.viewer.cert), "--tls-key", str(c.viewer.key))
    drone = open_session("client", [fleet.endpoint], tls=tls(c.drones["drone1"]))
    server = open_session("client", [fleet.endpoint], tls=tls(c.server))
    feed = ZenohFeed(Fleet(), fleet.endpoint, tls=tls(c.viewer))
    at_server: list[str] = []
    sub = server.declare_subscriber("exploregs/**", lambda s: at_server.append(str(s.key_expr)))
    try:
        url = re.search(r"viewer: (http://\S+/)", wait_line(log, "viewer: http://", viewer, 60)).group(1)
        time.sleep(1.0)
        telemetry = wire.encode("telemetry", {"seq": 0, "stamp": 1.0, "position": [1.0, 2.0, 1.5], "yaw": 0.0,
                                              "velocity": [0.0, 0.0, 0.0], "coverage": 0.25, "mode": "explore"})
        progress = wire.encode("result/progress", {"stage": "train", "done": 3, "total": 10, "message": "",
                                                   "stamp": time.time()})
        deadline = time.monotonic() + 30
        while True:
            drone.put(wire.key_expr("fleet1", "drone1", "m5", "telemetry", 0), telemetry)
            server.put(wire.key_expr("fleet1", "drone1", "m5", "result/progress"), progress)
            state = _json.loads(urllib.request.urlopen(url + "api/live/state", timeout=5).read())
            m = [x for x in state["missions"] if x["id"] == "fleet1/drone1/m5"]
            if m and m[0]["telemetry"].get("position") == [1.0, 2.0, 1.5] and m[0]["progress"]:
                break
            assert time.monotonic() < deadline, state
            time.sleep(0.5)
        assert m[0]["progress"][0]["stage"] == "train"
        # the viewer's own session: drone telemetry and a forged result, both dropped at the router
        feed.session.put(wire.key_expr("fleet1", "drone1", "m6", "telemetry", 1), telemetry)
        feed.session.put(wire.key_expr("fleet1", "drone1", "m6", "result/summary"),
                         wire.encode("result/summary", {"text": "{}"}))
        time.sleep(1.5)
    finally:
        sub.undeclare()
        feed.close()
        drone.close()
        server.close()
        stop(viewer)
    assert "exploregs/fleet1/drone1/m5/telemetry/0" in at_server  # the server hears the drone ...
    assert not [k for k in at_server if "/m6/" in k]  # ... and nothing the viewer put
    assert fleet.router_denials("exploregs-viewer", "Put (ingress)", "exploregs/fleet1/drone1/m6/telemetry/1")
    assert fleet.router_denials("exploregs-viewer", "Put (ingress)", "exploregs/fleet1/drone1/m6/result/summary")
