"""A development swarm PKI: one CA and, per UAV, a certificate whose common name is its id.

For SITL and test benches, not for a fleet's real root of trust (keep that CA offline). The
layout matches ``deploy/zenoh/peer-tls.json5`` and the systemd credentials drop-in:

    DIR/ca.pem  DIR/ca.key                  the swarm CA (key readable by the owner only)
    DIR/<uav>/ca.pem  uav.pem  uav.key      what one UAV needs (key 0600, folder 0700)

Each UAV certificate names the UAV as CN and as DNS SAN (Zenoh checks the host name of a
``tls/uavN:7447`` endpoint), plus ``localhost`` for single-machine tests. Keys are P-256 ECDSA.
"""

from __future__ import annotations

import datetime
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from agent.swarm import keys

__all__ = ["SwarmPki", "create_pki"]

_KEY_MODE = 0o600
_DIR_MODE = 0o700


@dataclass(frozen=True)
class SwarmPki:
    """Where ``create_pki`` put things."""

    ca_cert: Path
    ca_key: Path
    uav_dirs: dict[str, Path]


def _write(path: Path, data: bytes, mode: int) -> None:
    """Create ``path`` with ``mode`` from the start, so a key is never briefly world-readable."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, mode)
    try:
        os.write(fd, data)
    finally:
        os.close(fd)
    os.chmod(path, mode)


def create_pki(out: Path, uavs: Sequence[str], *, days: int = 365,
               overwrite: bool = False) -> SwarmPki:
    """Write a CA and one certificate and key per UAV under ``out``.

    Raises:
        ValueError: an invalid or duplicate UAV id, or an existing CA without ``overwrite``.
    """
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

    ids = [keys.validate_id(u, "uav id") for u in uavs]
    if not ids:
        raise ValueError("--uavs: give at least one UAV id, e.g. uav1,uav2")
    if len(set(ids)) != len(ids):
        raise ValueError(f"--uavs: duplicate UAV ids in {ids}")
    out.mkdir(parents=True, exist_ok=True)
    os.chmod(out, _DIR_MODE)
    ca_cert_path, ca_key_path = out / "ca.pem", out / "ca.key"
    if ca_key_path.exists() and not overwrite:
        raise ValueError(f"{ca_key_path} exists: use another --out or --overwrite")

    now = datetime.datetime.now(datetime.UTC)
    pem = serialization.Encoding.PEM

    def name(common: str) -> x509.Name:
        return x509.Name([x509.NameAttribute(NameOID.ORGANIZATION_NAME, "swarmplan"),
                          x509.NameAttribute(NameOID.COMMON_NAME, common)])

    def key_bytes(key: ec.EllipticCurvePrivateKey) -> bytes:
        return key.private_bytes(pem, serialization.PrivateFormat.PKCS8,
                                 serialization.NoEncryption())

    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca_cert = (
        x509.CertificateBuilder()
        .subject_name(name("swarmplan-ca")).issuer_name(name("swarmplan-ca"))
        .public_key(ca_key.public_key()).serial_number(x509.random_serial_number())
        .not_valid_before(now - datetime.timedelta(minutes=5))
        .not_valid_after(now + datetime.timedelta(days=days))
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(x509.KeyUsage(
            digital_signature=False, content_commitment=False, key_encipherment=False,
            data_encipherment=False, key_agreement=False, key_cert_sign=True, crl_sign=True,
            encipher_only=False, decipher_only=False), critical=True)
        .sign(ca_key, hashes.SHA256())
    )
    ca_pem = ca_cert.public_bytes(pem)
    _write(ca_cert_path, ca_pem, 0o644)
    _write(ca_key_path, key_bytes(ca_key), _KEY_MODE)

    dirs: dict[str, Path] = {}
    for uav in ids:
        key = ec.generate_private_key(ec.SECP256R1())
        cert = (
            x509.CertificateBuilder()
            .subject_name(name(uav)).issuer_name(ca_cert.subject)
            .public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(minutes=5))
            .not_valid_after(now + datetime.timedelta(days=days))
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(x509.SubjectAlternativeName(
                [x509.DNSName(uav), x509.DNSName("localhost")]), critical=False)
            .add_extension(x509.ExtendedKeyUsage(
                [ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]),
                critical=False)
            .sign(ca_key, hashes.SHA256())
        )
        d = out / uav
        d.mkdir(exist_ok=True)
        os.chmod(d, _DIR_MODE)
        _write(d / "ca.pem", ca_pem, 0o644)
        _write(d / "uav.pem", cert.public_bytes(pem), 0o644)
        _write(d / "uav.key", key_bytes(key), _KEY_MODE)
        dirs[uav] = d
    return SwarmPki(ca_cert_path, ca_key_path, dirs)
