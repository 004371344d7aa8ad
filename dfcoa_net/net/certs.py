"""A fleet's certificate authority and the certificates it signs (docs/design.md section 13).

Pure: returns PEM bytes, writes nothing (``dfcoa_net.net.secrets`` owns the files). The links
between hosts' routers are mutual TLS (Zenoh's ``tls/`` endpoints with ``enable_mtls``): each
router presents a certificate signed by the fleet's CA whose common name is its identity
(``router-<name>``), which the other router's access control matches as its subject. ECDSA
P-256 keys: the smallest and fastest key type rustls (Zenoh's TLS) accepts.
"""

from __future__ import annotations

import datetime as dt
import ipaddress
from dataclasses import dataclass

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID


@dataclass(frozen=True)
class KeyPair:
    """A certificate and its private key, both PEM."""

    cert_pem: bytes
    key_pem: bytes


def _name(common_name: str, fleet: str) -> x509.Name:
    return x509.Name([x509.NameAttribute(NameOID.ORGANIZATION_NAME, f"dfcoa-net {fleet}"),
                      x509.NameAttribute(NameOID.COMMON_NAME, common_name)])


def _key_pem(key: ec.EllipticCurvePrivateKey) -> bytes:
    return key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                             serialization.NoEncryption())


def _window(valid_days: int) -> tuple[dt.datetime, dt.datetime]:
    # an hour back: a host whose clock is a little behind the CA's still accepts it
    now = dt.datetime.now(dt.UTC)
    return now - dt.timedelta(hours=1), now + dt.timedelta(days=valid_days)


def make_ca(fleet: str, valid_days: int = 365) -> KeyPair:
    """A self-signed CA for one fleet: it may sign certificates, nothing else."""
    key = ec.generate_private_key(ec.SECP256R1())
    name = _name(f"dfcoa-net {fleet} CA", fleet)
    start, end = _window(valid_days)
    cert = (x509.CertificateBuilder().subject_name(name).issuer_name(name)
            .public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(start).not_valid_after(end)
            .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
            .add_extension(x509.KeyUsage(digital_signature=False, content_commitment=False,
                                         key_encipherment=False, data_encipherment=False,
                                         key_agreement=False, key_cert_sign=True, crl_sign=True,
                                         encipher_only=False, decipher_only=False),
                           critical=True)
            .sign(key, hashes.SHA256()))
    return KeyPair(cert.public_bytes(serialization.Encoding.PEM), _key_pem(key))


def _san(host: str) -> x509.GeneralName:
    try:
        return x509.IPAddress(ipaddress.ip_address(host))
    except ValueError:
        return x509.DNSName(host)


def issue(ca: KeyPair, common_name: str, hosts: list[str], fleet: str,
          valid_days: int = 365) -> KeyPair:
    """A certificate for ``common_name`` signed by ``ca``, valid as a TLS server for ``hosts``
    (names or IP addresses: what the other side dials) and as a TLS client (mutual TLS)."""
    if not hosts:
        raise ValueError(f"{common_name}: a certificate needs at least one host name or address")
    ca_key = serialization.load_pem_private_key(ca.key_pem, password=None)
    ca_cert = x509.load_pem_x509_certificate(ca.cert_pem)
    key = ec.generate_private_key(ec.SECP256R1())
    start, end = _window(valid_days)
    cert = (x509.CertificateBuilder().subject_name(_name(common_name, fleet))
            .issuer_name(ca_cert.subject).public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(start).not_valid_after(end)
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(x509.SubjectAlternativeName([_san(h) for h in hosts]),
                           critical=False)
            .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH,
                                                  ExtendedKeyUsageOID.CLIENT_AUTH]),
                           critical=False)
            .sign(ca_key, hashes.SHA256()))
    return KeyPair(cert.public_bytes(serialization.Encoding.PEM), _key_pem(key))


def common_name(cert_pem: bytes) -> str:
    """The common name of a PEM certificate."""
    cert = x509.load_pem_x509_certificate(cert_pem)
    return cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value
