"""`holostep certs`: a CA, per-host certificates that name the host and its address, private keys."""

from __future__ import annotations

import ipaddress

from cryptography import x509
from cryptography.x509.oid import NameOID

from stack import certs
from tests.helpers import holostep


def load(path) -> x509.Certificate:
    return x509.load_pem_x509_certificate(path.read_bytes())


def test_certs_name_each_host_and_chain_to_one_ca(tmp_path):
    out = tmp_path / "certs"
    res = holostep("certs", str(out), "plant=10.77.0.1", "control=control.local")
    assert res.returncode == 0, res.stderr
    ca = load(out / "ca.pem")
    plant, control = load(out / "plant.pem"), load(out / "control.pem")
    for cert, name in ((plant, "plant"), (control, "control")):
        cert.verify_directly_issued_by(ca)
        assert cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value == name
        assert not cert.extensions.get_extension_for_class(x509.BasicConstraints).value.ca
    san = plant.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert san.get_values_for_type(x509.IPAddress) == [ipaddress.ip_address("10.77.0.1")]
    san = control.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert "control.local" in san.get_values_for_type(x509.DNSName)
    for secret in ("ca.key", "plant.key", "control.key", "routers.secret"):
        assert (out / secret).stat().st_mode & 0o777 == 0o600, secret
    assert out.stat().st_mode & 0o777 == 0o700


def test_a_later_host_joins_the_same_ca(tmp_path):
    out = tmp_path / "certs"
    certs.make(out, {"plant": "10.77.0.1"})
    first_ca, secret = (out / "ca.pem").read_bytes(), (out / "routers.secret").read_bytes()
    certs.make(out, {"arm": "10.77.0.3"})
    assert (out / "ca.pem").read_bytes() == first_ca and (out / "routers.secret").read_bytes() == secret
    load(out / "arm.pem").verify_directly_issued_by(load(out / "ca.pem"))
