"""TLS for the Zenoh transport: a per-deployment certificate authority and the router's certificate.

The folder named by `transport.tls` holds `ca.pem` (every service verifies the router against it) and, for the
router only, `router.pem` and `router.key`. `optima secrets --tls-host NAME ...` writes one (the CA's private
key is not kept: a new router certificate means a new folder); Kubernetes mounts it from a Secret.
"""

from __future__ import annotations

import datetime
import ipaddress
import os
from pathlib import Path

from optima.configtools import ConfigError

CA, CERTIFICATE, PRIVATE_KEY = "ca.pem", "router.pem", "router.key"


def generate_tls(folder: Path, hosts: list[str], days: int = 365) -> Path:
    """A fresh CA and a router certificate valid for `hosts` (names or IP addresses); key files 0600."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

    if not hosts:
        raise ConfigError("TLS needs at least one host name the services connect to the router by")
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    now = datetime.datetime.now(datetime.timezone.utc)
    valid = dict(not_valid_before=now - datetime.timedelta(minutes=5), not_valid_after=now + datetime.timedelta(days=days))
    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca_name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "OPTIMA deployment CA")])
    ca = (x509.CertificateBuilder().subject_name(ca_name).issuer_name(ca_name).public_key(ca_key.public_key())
          .serial_number(x509.random_serial_number())
          .not_valid_before(valid["not_valid_before"]).not_valid_after(valid["not_valid_after"])
          .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
          .sign(ca_key, hashes.SHA256()))
    names = []
    for host in hosts:
        try:
            names.append(x509.IPAddress(ipaddress.ip_address(host)))
        except ValueError:
            names.append(x509.DNSName(host))
    key = ec.generate_private_key(ec.SECP256R1())
    cert = (x509.CertificateBuilder().subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, hosts[0])]))
            .issuer_name(ca_name).public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(valid["not_valid_before"]).not_valid_after(valid["not_valid_after"])
            .add_extension(x509.SubjectAlternativeName(names), critical=False)
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH]), critical=False)
            .sign(ca_key, hashes.SHA256()))
    pem = serialization.Encoding.PEM
    _write(folder / CA, ca.public_bytes(pem), 0o644)
    _write(folder / CERTIFICATE, cert.public_bytes(pem), 0o644)
    _write(folder / PRIVATE_KEY, key.private_bytes(pem, serialization.PrivateFormat.PKCS8,
                                                   serialization.NoEncryption()), 0o600)
    return folder


def _write(path: Path, data: bytes, mode: int) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, mode)
    with os.fdopen(fd, "wb") as f:
        f.write(data)


def tls_settings(folder: str, router: bool) -> dict[str, str]:
    """Zenoh `transport/link/tls/*` settings: the CA for everyone, the certificate and key for the router."""
    files = {"root_ca_certificate": CA}
    if router:
        files.update(listen_certificate=CERTIFICATE, listen_private_key=PRIVATE_KEY)
    out = {}
    for setting, name in files.items():
        path = Path(folder) / name
        if not path.is_file():
            raise ConfigError(f"transport.tls: {path} is missing (optima secrets --tls-host NAME writes it)")
        out[f"transport/link/tls/{setting}"] = str(path.resolve())
    return out
