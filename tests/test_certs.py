"""``swarmplan certs`` writes a CA and per-UAV certificates that Zenoh's mTLS setup can use."""

from __future__ import annotations

import stat
from pathlib import Path

import pytest
from cryptography import x509
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import NameOID

from agent.cli.main import main


def _mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def test_ca_and_uav_certificates_chain_and_keys_are_private(tmp_path: Path) -> None:
    out = tmp_path / "pki"
    assert main(["certs", "--out", str(out), "--uavs", "uav1,uav2,uav10"]) == 0
    ca = x509.load_pem_x509_certificate((out / "ca.pem").read_bytes())
    assert _mode(out / "ca.key") == 0o600 and _mode(out) == 0o700
    for uav in ("uav1", "uav2", "uav10"):
        d = out / uav
        assert _mode(d / "uav.key") == 0o600 and _mode(d) == 0o700
        cert = x509.load_pem_x509_certificate((d / "uav.pem").read_bytes())
        cn = cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value
        assert cn == uav
        sans = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
        assert uav in sans.get_values_for_type(x509.DNSName)
        assert cert.issuer == ca.subject
        pub = ca.public_key()
        assert isinstance(pub, ec.EllipticCurvePublicKey)
        cert.verify_directly_issued_by(ca)  # raises if the CA did not sign it
        assert (d / "ca.pem").read_bytes() == (out / "ca.pem").read_bytes()


@pytest.mark.parametrize("uavs", ["", "uav1,uav1", "uav/1", "uav*"])
def test_bad_uav_lists_are_bad_input(tmp_path: Path, uavs: str,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["certs", "--out", str(tmp_path / "pki"), "--uavs", uavs]) == 2
    assert "uav" in capsys.readouterr().err
    assert not (tmp_path / "pki" / "ca.key").exists()


def test_existing_ca_is_not_overwritten_by_accident(tmp_path: Path) -> None:
    out = tmp_path / "pki"
    assert main(["certs", "--out", str(out), "--uavs", "uav1"]) == 0
    before = (out / "ca.key").read_bytes()
    assert main(["certs", "--out", str(out), "--uavs", "uav1"]) == 2
    assert (out / "ca.key").read_bytes() == before
    assert main(["certs", "--out", str(out), "--uavs", "uav1", "--overwrite"]) == 0
    assert (out / "ca.key").read_bytes() != before
