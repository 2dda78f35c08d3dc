#!/usr/bin/env python3
"""Certificates for a fleet (mutual TLS on Zenoh): a fleet CA, one certificate per drone, one for the server and
one for the router, plus the router's config with access control (``router-secure.json5``).

    python infra/make_certs.py --fleet fleet1 --drones drone1,drone2 --out certs/
    python infra/make_certs.py --fleet fleet1 --drones 3 --router-host ground.local --out certs/

Each identity is its certificate's common name (CN), which the router's access control matches
(``cert_common_names``): drones ``<fleet>-<drone>`` (e.g. ``fleet1-drone1``), the server ``--server-cn``
(default ``exploregs-server``), a read-only viewer ``exploregs-viewer``, the router ``exploregs-router`` with
the hosts clients dial as subject alternative names (default ``localhost`` and ``127.0.0.1``; a client checks
the name it dialled against them). Keys are EC
P-256 in unencrypted PKCS#8 PEM, written mode 0600; keep the CA key (``ca.key``) off the drones. Run it again on
the same ``--out`` with more drones: the CA there is reused. Importable: tests call :func:`make_fleet` (the
``cryptography`` package does the work).
"""

from __future__ import annotations

import argparse
import datetime as dt
import ipaddress
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

ROUTER_CN = "exploregs-router"
SERVER_CN = "exploregs-server"
VIEWER_CN = "exploregs-viewer"


@dataclass
class Identity:
    """One certificate and its key on disk (PEM)."""

    cn: str
    cert: Path
    key: Path


@dataclass
class Fleet:
    """What :func:`make_fleet` wrote: the CA (``ca.crt`` is what every side trusts) and each identity."""

    fleet: str
    ca_cert: Path
    ca_key: Path
    router: Identity
    server: Identity
    viewer: Identity
    drones: dict[str, Identity] = field(default_factory=dict)


def _name(cn: str, org: str) -> x509.Name:
    return x509.Name([x509.NameAttribute(NameOID.ORGANIZATION_NAME, org), x509.NameAttribute(NameOID.COMMON_NAME, cn)])


def _key_pem(key: ec.EllipticCurvePrivateKey) -> bytes:
    return key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                             serialization.NoEncryption())


def _write(path: Path, data: bytes, private: bool = False) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600 if private else 0o644)
    with os.fdopen(fd, "wb") as f:
        f.write(data)


def make_ca(cn: str, days: int = 3650) -> tuple[ec.EllipticCurvePrivateKey, x509.Certificate]:
    """A self-signed CA key and certificate (may sign leaves only: path length 0)."""
    key = ec.generate_private_key(ec.SECP256R1())
    now = dt.datetime.now(dt.timezone.utc)
    name = _name(cn, "ExploreGS")
    cert = (x509.CertificateBuilder().subject_name(name).issuer_name(name).public_key(key.public_key())
            .serial_number(x509.random_serial_number()).not_valid_before(now - dt.timedelta(minutes=5))
            .not_valid_after(now + dt.timedelta(days=days))
            .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
            .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=True, crl_sign=True,
                                         content_commitment=False, key_encipherment=False, data_encipherment=False,
                                         key_agreement=False, encipher_only=False, decipher_only=False), critical=True)
            .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()), critical=False)
            .sign(key, hashes.SHA256()))
    return key, cert


def issue(ca_key: ec.EllipticCurvePrivateKey, ca_cert: x509.Certificate, cn: str, hosts: tuple[str, ...] = (),
          days: int = 825) -> tuple[ec.EllipticCurvePrivateKey, x509.Certificate]:
    """A leaf key and certificate for ``cn`` signed by the CA, usable to listen and to connect (server and
    client auth); ``hosts`` (DNS names or IP addresses) become its subject alternative names."""
    key = ec.generate_private_key(ec.SECP256R1())
    now = dt.datetime.now(dt.timezone.utc)
    sans: list[x509.GeneralName] = []
    for h in hosts:
        try:
            sans.append(x509.IPAddress(ipaddress.ip_address(h)))
        except ValueError:
            sans.append(x509.DNSName(h))
    b = (x509.CertificateBuilder().subject_name(_name(cn, "ExploreGS")).issuer_name(ca_cert.subject)
         .public_key(key.public_key()).serial_number(x509.random_serial_number())
         .not_valid_before(now - dt.timedelta(minutes=5)).not_valid_after(now + dt.timedelta(days=days))
         .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
         .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=False, crl_sign=False,
                                      content_commitment=False, key_encipherment=False, data_encipherment=False,
                                      key_agreement=False, encipher_only=False, decipher_only=False), critical=True)
         .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]),
                        critical=False)
         .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()), critical=False)
         .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_key.public_key()), critical=False))
    if sans:
        b = b.add_extension(x509.SubjectAlternativeName(sans), critical=False)
    return key, b.sign(ca_key, hashes.SHA256())


def _save(out: Path, stem: str, key: ec.EllipticCurvePrivateKey, cert: x509.Certificate, cn: str) -> Identity:
    ident = Identity(cn, out / f"{stem}.crt", out / f"{stem}.key")
    _write(ident.cert, cert.public_bytes(serialization.Encoding.PEM))
    _write(ident.key, _key_pem(key), private=True)
    return ident


def drone_cn(fleet: str, drone: str) -> str:
    """The common name of a drone's certificate: ``<fleet>-<drone>``."""
    return f"{fleet}-{drone}"


def make_fleet(out: str | Path, fleet: str, drones: list[str], server_cn: str = SERVER_CN,
               router_hosts: tuple[str, ...] = ("localhost", "127.0.0.1"), days: int = 825) -> Fleet:
    """Write ``ca.{crt,key}``, ``router.*``, ``server.*``, ``viewer.*`` and ``<drone>.{crt,key}`` under ``out``.
    A CA already in ``out`` signs the new certificates (so adding a drone keeps every other one valid)."""
    out = Path(out)
    for name in (fleet, *drones):
        if not name or any(c in name for c in "/*?#$@ "):
            raise ValueError(f"{name!r}: fleet and drone ids are single key chunks (no / * ? # $ @ or space)")
    if (out / "ca.crt").is_file() and (out / "ca.key").is_file():  # adding drones: the others stay valid
        ca_cert = x509.load_pem_x509_certificate((out / "ca.crt").read_bytes())
        ca_key = serialization.load_pem_private_key((out / "ca.key").read_bytes(), None)
        ca = Identity(f"{fleet} fleet CA", out / "ca.crt", out / "ca.key")
    else:
        ca_key, ca_cert = make_ca(f"{fleet} fleet CA")
        ca = _save(out, "ca", ca_key, ca_cert, f"{fleet} fleet CA")
    router = _save(out, "router", *issue(ca_key, ca_cert, ROUTER_CN, tuple(router_hosts), days), ROUTER_CN)
    server = _save(out, "server", *issue(ca_key, ca_cert, server_cn, (), days), server_cn)
    viewer = _save(out, "viewer", *issue(ca_key, ca_cert, VIEWER_CN, (), days), VIEWER_CN)
    result = Fleet(fleet, ca.cert, ca.key, router, server, viewer)
    for d in drones:
        cn = drone_cn(fleet, d)
        result.drones[d] = _save(out, d, *issue(ca_key, ca_cert, cn, (), days), cn)
    return result


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fleet", required=True, help="fleet id (a key chunk), e.g. fleet1")
    ap.add_argument("--drones", required=True, help="drone ids, comma-separated (drone1,drone2), or a count N "
                                                    "(drone1..droneN)")
    ap.add_argument("--out", required=True, help="folder for the PEM files and router-secure.json5")
    ap.add_argument("--server-cn", default=SERVER_CN, help=f"the server's common name (default {SERVER_CN})")
    ap.add_argument("--router-host", action="append", default=None,
                    help="a host name or IP clients dial the router by (repeatable; default localhost, 127.0.0.1)")
    ap.add_argument("--listen", default="tls/0.0.0.0:7447", help="the router's endpoint in router-secure.json5")
    ap.add_argument("--days", type=int, default=825, help="validity of the leaf certificates")
    args = ap.parse_args(argv)
    drones = ([f"drone{k}" for k in range(1, int(args.drones) + 1)] if args.drones.isdigit()
              else [d.strip() for d in args.drones.split(",") if d.strip()])
    try:
        fleet = make_fleet(args.out, args.fleet, drones, args.server_cn,
                           tuple(args.router_host or ("localhost", "127.0.0.1")), args.days)
    except ValueError as e:
        print(f"make_certs: error: {e}", file=sys.stderr)
        return 2
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from shared.fleet_acl import write_router_config

    cfg = write_router_config(Path(args.out) / "router-secure.json5", fleet.fleet, list(fleet.drones),
                              fleet.server.cn, [args.listen], fleet.ca_cert, fleet.router.cert, fleet.router.key)
    hosts = ", ".join(args.router_host or ["localhost", "127.0.0.1"])
    drones_txt = ", ".join(f"{d} (CN {i.cn})" for d, i in fleet.drones.items())
    print(f"CA {fleet.ca_cert}; router {fleet.router.cert} ({hosts}); server {fleet.server.cert} "
          f"(CN {fleet.server.cn}); drones: {drones_txt}; router config {cfg}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
