"""Test fixtures for whole agents on loopback, with mutual TLS and access control (not a test
module).

``TlsFleet`` makes a development PKI (``swarmplan certs``) and, per certificate, the Zenoh
config ``swarmplan certs --zenoh-acl`` writes, pointed at that certificate's own files; a bus
config adds free loopback endpoints. Certificates name ``localhost``, so names are checked.
``start_uav`` launches one simulated vehicle and its ``swarmplan run`` agent, as ``sim`` does.
"""

from __future__ import annotations

import contextlib
import json
import socket
import subprocess
import sys
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pymap3d

from agent.mission.config import Mission
from agent.sim.procs import unused_port
from agent.swarm.acl import write_tls_acl_config
from agent.swarm.bus import BusConfig
from agent.swarm.certs import create_pki

__all__ = ["TlsFleet", "events", "free_port", "processes", "start_uav", "tls_endpoint"]

ROOT = Path(__file__).resolve().parents[1]


def free_port() -> int:
    return unused_port(socket.SOCK_STREAM)  # outside the ephemeral range (see there)


def tls_endpoint(port: int) -> str:
    return f"tls/localhost:{port}"


@dataclass(frozen=True)
class TlsFleet:
    """A PKI under ``root`` and one Zenoh config per certified id."""

    root: Path
    uavs: tuple[str, ...]
    operators: tuple[str, ...] = ()
    observers: tuple[str, ...] = ()

    @classmethod
    def create(cls, root: Path, uavs: Sequence[str], operators: Sequence[str] = (),
               extra: Sequence[str] = (), observers: Sequence[str] = ()) -> TlsFleet:
        """``extra`` ids get certificates from this CA but are not in the ACL (outsiders)."""
        create_pki(root, [*uavs, *operators, *observers, *extra], days=2)
        fleet = cls(root, tuple(uavs), tuple(operators), tuple(observers))
        for cn in [*uavs, *operators, *observers, *extra]:
            write_tls_acl_config(fleet.config_path(cn), uavs, operators, (), observers,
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


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def events(path: Path) -> list[dict[str, Any]]:
    """The JSON-lines event log of an agent so far (a line being written is skipped)."""
    if not path.exists():
        return []
    out = []
    for line in path.read_text().splitlines():
        with contextlib.suppress(json.JSONDecodeError):
            out.append(json.loads(line))
    return out


@contextlib.contextmanager
def processes() -> Iterator[list[subprocess.Popen[bytes]]]:
    """Processes to stop (SIGTERM, then SIGKILL) however the test ends."""
    procs: list[subprocess.Popen[bytes]] = []
    try:
        yield procs
    finally:
        for p in procs:
            if p.poll() is None:
                p.terminate()
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=5)


def start_uav(mission: Mission, mission_path: Path, uav: str, sysid: int, tmp: Path,
              clock_epoch: float, speedup: float, *, listen: str, connect: Sequence[str],
              zenoh: Path | None = None, name: str | None = None,
              ) -> list[subprocess.Popen[bytes]]:
    """A vehicle at ``uav``'s fleet start and its agent; files ``tmp/{events,track}-<name>``."""
    name = name or uav
    start = mission.starts()[uav]
    o = mission.origin
    lat, lon, alt = pymap3d.enu2geodetic(start[0], start[1], 0.0, o.lat, o.lon, o.alt)
    udp = free_udp_port()
    with (tmp / f"vehicle-{name}.log").open("wb") as vlog:  # the child keeps its own copy
        vehicle = subprocess.Popen([
            sys.executable, "-m", "sitl.vehicle", "--port", str(udp), "--sysid", str(sysid),
            "--home", f"{float(lat):.8f},{float(lon):.8f},{float(alt):.2f}",
            "--speedup", str(speedup), "--clock-epoch", f"{clock_epoch:.6f}", "--uav", name,
            "--track", str(tmp / f"track-{name}.csv")], cwd=ROOT, stdout=vlog, stderr=vlog)
    argv = [sys.executable, "-m", "agent", "run", "--mission", str(mission_path), "--id", uav,
            "--vehicle", f"udpin://127.0.0.1:{udp}", "--listen", listen,
            "--events", str(tmp / f"events-{name}.jsonl"),
            "--clock-epoch", f"{clock_epoch:.6f}", "--speedup", str(speedup)]
    if zenoh is not None:
        argv += ["--zenoh", str(zenoh)]
    for endpoint in connect:
        argv += ["--connect", endpoint]
    with (tmp / f"agent-{name}.log").open("wb") as alog:
        agent = subprocess.Popen(argv, cwd=ROOT, stdout=alog, stderr=alog)
    return [vehicle, agent]
