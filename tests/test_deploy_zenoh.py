"""The shipped Zenoh configs: valid for Zenoh 1.x, and the relay topology really relays.

Each Zenoh node runs in its own process, opened from a shipped file with only the endpoints
overridden to free loopback ports. (The agent's Zenoh module, agent/swarm/bus.py, is not merged yet;
the nodes use zenoh directly inside the child processes, this module never imports it.)
"""

from __future__ import annotations

import datetime
import json
import queue
import socket
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

ZENOH_DIR = Path(__file__).resolve().parent.parent / "deploy" / "zenoh"
DEADLINE_S = 30.0
Event = dict[str, Any]

# A Zenoh node: opens the session from a config file plus overrides, then acts out a role
# driven by stdin lines, reporting events as JSON lines on stdout.
NODE = r"""
import json, sys, threading, zenoh
path, overrides, role, ns = sys.argv[1], json.loads(sys.argv[2]), sys.argv[3], sys.argv[4]
conf = zenoh.Config.from_file(path)
for key, value in overrides.items():
    conf.insert_json5(key, json.dumps(value))
_lock = threading.Lock()
def say(**event):  # Zenoh callback threads and the main thread both report: one line at a time
    with _lock:
        sys.stdout.write(json.dumps(event) + "\n")
        sys.stdout.flush()
with zenoh.open(conf) as session:
    say(event="open", zid=str(session.info.zid()))
    handles = []
    if role == "member":
        handles.append(session.liveliness().declare_token(ns + "/members/uavA"))
        pub = session.declare_publisher(ns + "/data")
    if role == "watcher":
        def on_member(sample):
            say(event="member", kind=str(sample.kind).rsplit(".", 1)[-1], key=str(sample.key_expr))
        def on_data(sample):
            say(event="data", payload=sample.payload.to_string())
        handles.append(session.liveliness().declare_subscriber(ns + "/members/*", on_member,
                                                               history=True))
        handles.append(session.declare_subscriber(ns + "/data", on_data))
    say(event="declared")
    for line in sys.stdin:
        command = line.strip()
        if command == "links":
            say(event="links", routers=len(list(session.info.routers_zid())),
                peers=len(list(session.info.peers_zid())))
        elif role == "member":
            pub.put(command)
    for handle in handles:
        handle.undeclare()
"""

LOADER = r"""
import json, sys, zenoh
out = {}
for path in sys.argv[1:]:
    conf = zenoh.Config.from_file(path)
    out[path] = {key: json.loads(conf.get_json(key)) for key in (
        "mode", "listen/endpoints", "connect/endpoints", "connect/exit_on_failure",
        "scouting/multicast/enabled", "transport/link/tx/lease")}
print(json.dumps(out))
"""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


class Node:
    """One Zenoh process; its stdout events arrive on a queue read with deadlines."""

    def __init__(self, config: str, overrides: dict[str, Any], role: str, namespace: str) -> None:
        self.events: queue.Queue[Event] = queue.Queue()
        self.proc = subprocess.Popen(
            [
                sys.executable,
                "-c",
                NODE,
                str(ZENOH_DIR / config),
                json.dumps(overrides),
                role,
                namespace,
            ],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.events.put(json.loads(line))

    def send(self, line: str) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()

    def poll(self, match: Callable[[Event], bool], timeout_s: float) -> Event | None:
        """The next event that matches (others are skipped), None at the deadline."""
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            try:
                event = self.events.get(timeout=left)
            except queue.Empty:
                return None
            if match(event):
                return event
        return None

    def expect(self, match: Callable[[Event], bool]) -> Event:
        """The next event that matches; fails the test after DEADLINE_S."""
        event = self.poll(match, DEADLINE_S)
        if event is None:
            pytest.fail(f"no matching event within {DEADLINE_S} s (exit {self.proc.poll()})")
        return event

    def stop(self) -> None:
        if self.proc.poll() is None:
            assert self.proc.stdin is not None
            self.proc.stdin.close()  # the node undeclares and closes its session
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)


@pytest.fixture
def nodes() -> Iterator[list[Node]]:
    started: list[Node] = []
    yield started
    for node in reversed(started):
        node.stop()


def _load(*paths: Path) -> dict[str, dict[str, Any]]:
    proc = subprocess.run(
        [sys.executable, "-c", LOADER, *map(str, paths)], capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 0, proc.stderr
    loaded: dict[str, dict[str, Any]] = json.loads(proc.stdout)
    return {Path(path).name: conf for path, conf in loaded.items()}


def test_shipped_configs_are_valid_zenoh_configs() -> None:
    confs = _load(*sorted(ZENOH_DIR.glob("*.json5")))
    assert set(confs) == {
        "peer-explicit.json5",
        "peer-tls.json5",
        "peer-tls-acl.json5",
        "router.json5",
        "agent-via-router.json5",
    }
    assert confs["peer-explicit.json5"]["mode"] == "peer"
    # peer-tls.json5 plus access control (agent/swarm/acl.py, tests/test_acl.py): the same links.
    for key in ("mode", "listen/endpoints", "connect/endpoints", "transport/link/tx/lease"):
        assert confs["peer-tls-acl.json5"][key] == confs["peer-tls.json5"][key], key
    assert confs["peer-tls.json5"]["mode"] == "peer"
    # The TLS variant reaches the same UAVs, over tls/ only.
    plain = confs["peer-explicit.json5"]["connect/endpoints"]
    assert confs["peer-tls.json5"]["connect/endpoints"] == [
        e.replace("tcp/", "tls/") for e in plain
    ]
    assert confs["agent-via-router.json5"]["mode"] == "peer"  # opens even with no relay in range
    assert confs["router.json5"]["mode"] == "router"
    for name, conf in confs.items():
        assert conf["scouting/multicast/enabled"] is False, name
        assert conf["transport/link/tx/lease"] == 1000, name  # the same lease on every node
        assert conf["connect/exit_on_failure"] is False, name  # a UAV booting first must not fail
        assert conf["connect/endpoints"], name
    # Agents connect where the others listen.
    peer_ports = {e.rsplit(":", 1)[1] for e in confs["peer-explicit.json5"]["connect/endpoints"]}
    assert peer_ports == {confs["peer-explicit.json5"]["listen/endpoints"][0].rsplit(":", 1)[1]}
    relay_port = confs["router.json5"]["listen/endpoints"][0].rsplit(":", 1)[1]
    assert {e.rsplit(":", 1)[1] for e in confs["agent-via-router.json5"]["connect/endpoints"]} == {
        relay_port
    }


def test_a_misspelt_key_is_refused(tmp_path: Path) -> None:
    """Loading is a real check: Zenoh refuses keys it does not know."""
    bad = tmp_path / "bad.json5"
    bad.write_text('{ mode: "peer", scouting: { multicst: { enabled: false } } }')
    proc = subprocess.run(
        [sys.executable, "-c", LOADER, str(bad)], capture_output=True, text=True, timeout=60
    )
    assert proc.returncode != 0
    assert "multicst" in proc.stderr


@pytest.mark.slow
def test_agents_reach_each_other_only_through_two_relays(nodes: list[Node]) -> None:
    namespace = f"swarmplan-test/{uuid.uuid4().hex}"
    port1, port2 = free_port(), free_port()
    direct_links_off = {"listen/endpoints": [], "scouting/gossip/enabled": False}
    # Agents first: they must open before any relay is up, and connect once one is.
    uav_a = Node(
        "agent-via-router.json5",
        {"connect/endpoints": [f"tcp/127.0.0.1:{port1}"], **direct_links_off},
        "member",
        namespace,
    )
    nodes.append(uav_a)
    uav_b = Node(
        "agent-via-router.json5",
        {"connect/endpoints": [f"tcp/127.0.0.1:{port2}"], **direct_links_off},
        "watcher",
        namespace,
    )
    nodes.append(uav_b)
    uav_a.expect(lambda e: e["event"] == "declared")
    uav_b.expect(lambda e: e["event"] == "declared")
    relay1 = Node(
        "router.json5",
        {"listen/endpoints": [f"tcp/127.0.0.1:{port1}"], "connect/endpoints": []},
        "router",
        namespace,
    )
    nodes.append(relay1)
    relay2 = Node(
        "router.json5",
        {
            "listen/endpoints": [f"tcp/127.0.0.1:{port2}"],
            "connect/endpoints": [f"tcp/127.0.0.1:{port1}"],
        },
        "router",
        namespace,
    )
    nodes.append(relay2)

    # Membership crosses uavA -> relay1 -> relay2 -> uavB.
    joined = uav_b.expect(lambda e: e["event"] == "member")
    assert joined == {"event": "member", "kind": "PUT", "key": f"{namespace}/members/uavA"}

    # So does data (resend until routes are in place; bounded).
    for attempt in range(100):
        uav_a.send(f"hello {attempt}")
        got = uav_b.poll(lambda e: e["event"] == "data", timeout_s=0.2)
        if got is not None:
            assert got["payload"].startswith("hello ")
            break
    else:
        pytest.fail("no data through the relays")

    # B is linked to its relay only, not to A.
    uav_b.send("links")
    assert uav_b.expect(lambda e: e["event"] == "links") == {
        "event": "links",
        "routers": 1,
        "peers": 0,
    }

    # Cut A's relay: A is still running, yet B sees it leave, as the only path is gone.
    relay1.proc.kill()
    left = uav_b.expect(lambda e: e["event"] == "member")
    assert left == {"event": "member", "kind": "DELETE", "key": f"{namespace}/members/uavA"}


def _write_pki(directory: Path) -> dict[str, dict[str, str]]:
    """A swarm CA with certificates for uav1 and uav2, and a rogue self-signed one (PEM files)."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import NameOID

    now = datetime.datetime.now(datetime.UTC)

    def name(common: str) -> x509.Name:
        return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, common)])

    def issue(
        common: str, issuer: x509.Name, signer: ec.EllipticCurvePrivateKey | None, ca: bool
    ) -> tuple[ec.EllipticCurvePrivateKey, x509.Certificate]:
        key = ec.generate_private_key(ec.SECP256R1())
        builder = (
            x509.CertificateBuilder()
            .subject_name(name(common))
            .issuer_name(issuer)
            .public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(minutes=5))
            .not_valid_after(now + datetime.timedelta(days=1))
            .add_extension(x509.BasicConstraints(ca=ca, path_length=None), critical=True)
        )
        if not ca:
            sans = [x509.DNSName("localhost"), x509.DNSName(common)]
            builder = builder.add_extension(x509.SubjectAlternativeName(sans), critical=False)
        return key, builder.sign(signer or key, hashes.SHA256())

    def write(stem: str, key: ec.EllipticCurvePrivateKey, cert: x509.Certificate) -> dict[str, str]:
        pem, key_path = directory / f"{stem}.pem", directory / f"{stem}.key"
        pem.write_bytes(cert.public_bytes(serialization.Encoding.PEM))
        key_path.write_bytes(
            key.private_bytes(
                serialization.Encoding.PEM,
                serialization.PrivateFormat.PKCS8,
                serialization.NoEncryption(),
            )
        )
        return {"cert": str(pem), "key": str(key_path)}

    ca_key, ca_cert = issue("swarm-ca", name("swarm-ca"), None, ca=True)
    pki = {"ca": write("ca", ca_key, ca_cert)}
    for uav in ("uav1", "uav2"):
        pki[uav] = write(uav, *issue(uav, ca_cert.subject, ca_key, ca=False))
    pki["rogue"] = write("rogue", *issue("uav9", name("uav9"), None, ca=False))
    return pki


def _tls(pki: dict[str, dict[str, str]], who: str) -> dict[str, Any]:
    """Overrides pointing the shipped TLS config's credential paths at test files."""
    prefix = "transport/link/tls/"
    return {
        prefix + "root_ca_certificate": pki["ca"]["cert"],
        prefix + "listen_certificate": pki[who]["cert"],
        prefix + "listen_private_key": pki[who]["key"],
        prefix + "connect_certificate": pki[who]["cert"],
        prefix + "connect_private_key": pki[who]["key"],
    }


@pytest.mark.slow
def test_tls_config_admits_swarm_certificates_only(nodes: list[Node], tmp_path: Path) -> None:
    pytest.importorskip("cryptography")
    pki = _write_pki(tmp_path)
    namespace = f"swarmplan-test/{uuid.uuid4().hex}"
    port = free_port()
    endpoint = f"tls/localhost:{port}"  # the certificates name localhost: names are verified
    quiet = {"scouting/gossip/enabled": False}
    uav1 = Node(
        "peer-tls.json5",
        {"listen/endpoints": [endpoint], "connect/endpoints": [], **quiet, **_tls(pki, "uav1")},
        "member",
        namespace,
    )
    nodes.append(uav1)
    uav1.expect(lambda e: e["event"] == "declared")
    # The rogue tries first, with a certificate the swarm CA did not sign.
    rogue = Node(
        "peer-tls.json5",
        {"listen/endpoints": [], "connect/endpoints": [endpoint], **quiet, **_tls(pki, "rogue")},
        "watcher",
        namespace,
    )
    nodes.append(rogue)
    rogue.expect(lambda e: e["event"] == "declared")
    uav2 = Node(
        "peer-tls.json5",
        {"listen/endpoints": [], "connect/endpoints": [endpoint], **quiet, **_tls(pki, "uav2")},
        "watcher",
        namespace,
    )
    nodes.append(uav2)
    joined = uav2.expect(lambda e: e["event"] == "member")
    assert joined["kind"] == "PUT" and joined["key"] == f"{namespace}/members/uavA"

    rogue.send("links")
    assert rogue.expect(lambda e: e["event"] == "links")["peers"] == 0
    assert rogue.poll(lambda e: e["event"] == "member", timeout_s=0.1) is None
