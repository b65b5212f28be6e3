"""Test fixtures for a swarm on mutual TLS with access control, on loopback (not a test module).

``TlsFleet`` makes a development PKI (``swarmplan certs``) and, per certificate, the Zenoh
config ``swarmplan certs --zenoh-acl`` writes, pointed at that certificate's own files; a bus
config adds free loopback endpoints. Certificates name ``localhost``, so names are checked.
"""

from __future__ import annotations

import socket
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from agent.acl import write_tls_acl_config
from agent.bus import BusConfig
from agent.certs import create_pki

__all__ = ["TlsFleet", "free_port", "tls_endpoint"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def tls_endpoint(port: int) -> str:
    return f"tls/localhost:{port}"


@dataclass(frozen=True)
class TlsFleet:
    """A PKI under ``root`` and one Zenoh config per certified id."""

    root: Path
    uavs: tuple[str, ...]
    operators: tuple[str, ...] = ()

    @classmethod
    def create(cls, root: Path, uavs: Sequence[str], operators: Sequence[str] = (),
               extra: Sequence[str] = ()) -> TlsFleet:
        """``extra`` ids get certificates from this CA but are not in the ACL (outsiders)."""
        create_pki(root, [*uavs, *operators, *extra], days=2)
        fleet = cls(root, tuple(uavs), tuple(operators))
        for cn in [*uavs, *operators, *extra]:
            write_tls_acl_config(fleet.config_path(cn), uavs, operators,
                                 credentials_dir=str(root / cn))
        return fleet

    def config_path(self, cn: str) -> Path:
        return self.root / f"zenoh-{cn}.json5"

    def bus(self, cn: str, listen: int, connect: Sequence[int] = (),
            lease_s: float = 0.5) -> BusConfig:
        """``cn``'s bus: listening on port ``listen``, connecting to ``connect``.

        Both replace the config's endpoints (host names of a real fleet); a node that only
        listens "connects" to itself, which Zenoh drops.
        """
        listen_eps = (tls_endpoint(listen),)
        connect_eps = tuple(tls_endpoint(p) for p in connect) or listen_eps
        return BusConfig(listen=listen_eps, connect=connect_eps,
                         config_file=self.config_path(cn), lease_s=lease_s)
