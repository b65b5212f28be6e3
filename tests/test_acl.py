"""Zenoh access control by certificate common name, over real mutual-TLS sessions on loopback.

Each certificate may put only under its own keys and declare only its own liveliness token;
the operator may put only the go. Forged puts are sent *before* an allowed sentinel on the same
link: Zenoh keeps one sender's order, so when the sentinel has arrived a forged put that got
through would have arrived too.
"""

from __future__ import annotations

import asyncio
import json
from collections.abc import AsyncIterator
from contextlib import AsyncExitStack, asynccontextmanager
from pathlib import Path

import pytest

from agent.cli.main import main
from agent.swarm import keys
from agent.swarm.acl import fleet_acl, tls_acl_config, write_tls_acl_config
from agent.swarm.bus import Bus, LivelinessChange, Subscription
from agent.swarm.keys import Topic
from tests.tls_fleet import TlsFleet, free_port

MISSION = "acl-test"
ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "deploy" / "zenoh" / "peer-tls-acl.json5"


def test_each_uav_may_put_only_under_its_own_keys() -> None:
    acl = fleet_acl(["uav1", "uav2"], operators=["gcs1"])
    assert acl["default_permission"] == "deny"
    rules = {r["id"]: r for r in acl["rules"]}
    own = {keys.uav_key(MISSION, t, "uav2").replace(MISSION, "*", 1)
           for t in (Topic.STATE, Topic.EPOCH, Topic.ALLOC, Topic.PLAN)}
    assert set(rules["put-uav2"]["key_exprs"]) == own and rules["put-uav2"]["messages"] == ["put"]
    token = keys.alive(MISSION, "uav2", "x").replace(MISSION, "*", 1).rsplit("/", 1)[0] + "/*"
    assert rules["token-uav2"]["key_exprs"] == [token]
    assert rules["go"]["key_exprs"] == [keys.go(MISSION).replace(MISSION, "*", 1)]
    policies = {p["id"]: p for p in acl["policies"]}
    assert policies["uav2"]["rules"] == ["put-uav2", "token-uav2"]
    assert policies["operators"]["rules"] == ["go"]
    subjects = {s["id"]: s["cert_common_names"] for s in acl["subjects"]}
    assert subjects["uav2"] == ["uav2"] and subjects["operators"] == ["gcs1"]


@pytest.mark.parametrize(("uavs", "operators", "names"), [
    ([], [], "at least one"), (["uav1", "uav1"], [], "duplicate"),
    (["uav1"], ["uav1"], "more than one role"), (["uav/1"], [], "uav/1"),
])
def test_bad_fleets_are_refused_naming_the_id(uavs: list[str], operators: list[str],
                                              names: str) -> None:
    with pytest.raises(ValueError, match=names):
        fleet_acl(uavs, operators)


def test_shipped_example_is_the_generators_output(tmp_path: Path) -> None:
    out = write_tls_acl_config(tmp_path / "x.json5", ["uav1", "uav2", "uav3", "uav4"], ["gcs1"])
    assert SHIPPED.read_text() == out.read_text()
    assert tls_acl_config(["uav1"])["transport"]["link"]["tls"]["enable_mtls"] is True


def test_certs_cli_writes_certificates_and_acl_config(tmp_path: Path) -> None:
    conf = tmp_path / "zenoh.json5"
    assert main(["certs", "--out", str(tmp_path / "pki"), "--uavs", "uav1,uav2",
                 "--operators", "gcs1", "--zenoh-acl", str(conf)]) == 0
    assert (tmp_path / "pki" / "gcs1" / "uav.key").exists()
    body = "".join(ln for ln in conf.read_text().splitlines(True) if not ln.startswith("//"))
    assert json.loads(body) == tls_acl_config(["uav1", "uav2"], ["gcs1"])
    assert main(["certs", "--out", str(tmp_path / "p2"), "--uavs", "uav1",
                 "--operators", "uav1"]) == 2
    assert not (tmp_path / "p2").exists()


@asynccontextmanager
async def tls_swarm(tmp_path: Path) -> AsyncIterator[dict[str, Bus]]:
    """uav1 listens; uav2 and the operator gcs1 connect to it."""
    fleet = TlsFleet.create(tmp_path / "pki", ["uav1", "uav2"], ["gcs1"])
    hub = free_port()
    async with AsyncExitStack() as stack:
        buses = {"uav1": await stack.enter_async_context(Bus.open(fleet.bus("uav1", hub)))}
        for cn in ("uav2", "gcs1"):
            buses[cn] = await stack.enter_async_context(
                Bus.open(fleet.bus(cn, free_port(), connect=(hub,))))
        yield buses


async def collect(sub: Subscription[tuple[str, bytes]], until: bytes,
                  timeout_s: float = 10.0) -> list[tuple[str, bytes]]:
    got: list[tuple[str, bytes]] = []
    async with asyncio.timeout(timeout_s):
        async for key, payload in sub:
            got.append((key, payload))
            if payload == until:
                return got
    return got


async def tokens(sub: Subscription[LivelinessChange], until: str) -> set[str]:
    seen: set[str] = set()
    async with asyncio.timeout(10.0):
        async for change in sub:
            if change.alive:
                seen.add(change.key)
            if change.key == until:
                return seen
    return seen


async def test_forged_puts_and_tokens_never_arrive(tmp_path: Path) -> None:
    async with tls_swarm(tmp_path) as buses:
        a, rogue, gcs = buses["uav1"], buses["uav2"], buses["gcs1"]
        sub = a.subscribe(keys.mission_all(MISSION))
        alive = a.liveliness(keys.alive_all(MISSION))
        back = rogue.subscribe(keys.mission_all(MISSION))
        await asyncio.sleep(0.5)  # declarations reach the peers
        forged_token = keys.alive(MISSION, "uav1", "forged")
        own_token = keys.alive(MISSION, "uav2", "real")
        rogue.declare_token(forged_token)
        rogue.declare_token(own_token)
        for topic in (Topic.STATE, Topic.EPOCH, Topic.ALLOC, Topic.PLAN):
            rogue.publish(keys.uav_key(MISSION, topic, "uav1"), b"forged")
        rogue.publish(keys.go(MISSION), b"forged go")
        gcs.publish(keys.uav_key(MISSION, Topic.STATE, "uav1"), b"forged by operator")
        gcs.publish(keys.go(MISSION), b"go")
        rogue.publish(keys.uav_key(MISSION, Topic.STATE, "uav2"), b"sentinel")
        got = await collect(sub, b"sentinel")
        # The operator's go and the sentinel came over two links: wait for both.
        if (keys.go(MISSION), b"go") not in got:
            got += await collect(sub, b"go")
        assert b"forged" not in {p for _, p in got}, got
        assert b"forged by operator" not in {p for _, p in got}
        assert b"forged go" not in {p for _, p in got}
        assert (keys.uav_key(MISSION, Topic.STATE, "uav2"), b"sentinel") in got
        assert (keys.go(MISSION), b"go") in got
        seen = await tokens(alive, own_token)
        assert own_token in seen and forged_token not in seen
        # A liveliness query (Bus.alive_keys) is answered within the same rules.
        asked = set(await a.alive_keys(keys.alive_all(MISSION), timeout_s=0.5))
        assert own_token in asked and forged_token not in asked, asked
        uav1_token = keys.alive(MISSION, "uav1", "real")
        a.declare_token(uav1_token)
        await asyncio.sleep(0.3)
        assert uav1_token in await rogue.alive_keys(keys.alive_all(MISSION), timeout_s=0.5)
        # uav1 may speak under its own keys, and the rule set lets uav2 read it.
        a.publish(keys.uav_key(MISSION, Topic.PLAN, "uav1"), b"from uav1")
        assert (keys.uav_key(MISSION, Topic.PLAN, "uav1"), b"from uav1") in await collect(
            back, b"from uav1")
