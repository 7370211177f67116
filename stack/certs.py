"""`holostep certs DIR HOST=ADDRESS ...`: a CA and one certificate per host, for TLS with mTLS.

Each host's certificate names the host (common name, which the routers' access control
matches) and its address (subject alternative name, which the connecting side verifies),
and serves both sides of a link: a router listens with it and connects with it. The CA's
key is written beside the certificates so more hosts can be added later; keep DIR private
and give each host only ca.pem, its own .pem/.key and routers.secret (the shared secret
the routers derive their passwords from).
"""

from __future__ import annotations

import datetime
import ipaddress
import os
import secrets
from pathlib import Path

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from stack.security import PEER_SECRET

VALID_DAYS = 825


class CertsError(Exception):
    """A bad host spec: one line, exit 2."""


def _write_private(path: Path, data: bytes) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as f:
        f.write(data)
    os.chmod(path, 0o600)


def _key_pem(key: ec.EllipticCurvePrivateKey) -> bytes:
    pkcs8 = serialization.PrivateFormat.PKCS8
    return key.private_bytes(serialization.Encoding.PEM, pkcs8, serialization.NoEncryption())


def parse_hosts(specs: list[str]) -> dict[str, str]:
    hosts: dict[str, str] = {}
    for spec in specs:
        name, sep, addr = spec.partition("=")
        if not sep or not name or not addr:
            raise CertsError(f"{spec!r}: expected HOST=ADDRESS, e.g. robot=10.0.0.2")
        hosts[name] = addr
    if not hosts:
        raise CertsError("no hosts: give HOST=ADDRESS for each host")
    return hosts


def _load_ca(out: Path) -> tuple[ec.EllipticCurvePrivateKey, x509.Certificate] | None:
    if not ((out / "ca.pem").is_file() and (out / "ca.key").is_file()):
        return None
    key = serialization.load_pem_private_key((out / "ca.key").read_bytes(), password=None)
    return key, x509.load_pem_x509_certificate((out / "ca.pem").read_bytes())


def make(out: Path, hosts: dict[str, str], now: datetime.datetime | None = None) -> list[Path]:
    """The CA (reused when DIR has one) and a key and certificate for each host."""
    out.mkdir(parents=True, exist_ok=True)
    os.chmod(out, 0o700)
    now = now or datetime.datetime.now(datetime.UTC)
    written: list[Path] = []
    loaded = _load_ca(out)
    if loaded is None:
        ca_key = ec.generate_private_key(ec.SECP256R1())
        ca_name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "holostep CA")])
        ca = (
            x509.CertificateBuilder()
            .subject_name(ca_name)
            .issuer_name(ca_name)
            .public_key(ca_key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(minutes=5))
            .not_valid_after(now + datetime.timedelta(days=VALID_DAYS))
            .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
            .add_extension(x509.KeyUsage(False, False, False, False, False, True, True, False, False), critical=True)
            .sign(ca_key, hashes.SHA256())
        )
        _write_private(out / "ca.key", _key_pem(ca_key))
        (out / "ca.pem").write_bytes(ca.public_bytes(serialization.Encoding.PEM))
        written += [out / "ca.pem", out / "ca.key"]
    else:
        ca_key, ca = loaded
    if not (out / PEER_SECRET).is_file():
        _write_private(out / PEER_SECRET, secrets.token_hex(32).encode())
        written.append(out / PEER_SECRET)
    for name, addr in hosts.items():
        try:
            alt: x509.GeneralName = x509.IPAddress(ipaddress.ip_address(addr))
        except ValueError:
            alt = x509.DNSName(addr)
        key = ec.generate_private_key(ec.SECP256R1())
        cert = (
            x509.CertificateBuilder()
            .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, name)]))
            .issuer_name(ca.subject)
            .public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(minutes=5))
            .not_valid_after(now + datetime.timedelta(days=VALID_DAYS))
            .add_extension(x509.SubjectAlternativeName([alt, x509.DNSName(name)]), critical=False)
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(
                x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]),
                critical=False,
            )
            .sign(ca_key, hashes.SHA256())
        )
        _write_private(out / f"{name}.key", _key_pem(key))
        (out / f"{name}.pem").write_bytes(cert.public_bytes(serialization.Encoding.PEM))
        written += [out / f"{name}.pem", out / f"{name}.key"]
    return written
