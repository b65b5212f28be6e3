"""An observer's certificate (``swarmplan certs --observers``) may subscribe and nothing else,
over real mutual-TLS Zenoh sessions on loopback (as tests/test_acl.py does for UAVs).

The observer may not put anything, so it has no sentinel of its own to put after its forged
puts. It asks a liveliness query instead (reading is allowed): Zenoh keeps one sender's order
on a link, so once uav1's reply is back, uav1 has received every put the observer sent before
the query, and its access control has dropped them. A sentinel that uav2 puts after that
flushes uav1's subscription, so a forged put that got through would be in what it collected.
"""

from __future__ import annotations

import asyncio
import json
from contextlib import AsyncExitStack
from pathlib import Path

from agent.cli.main import main
from agent.swarm import keys
from agent.swarm.acl import fleet_acl, tls_acl_config
from agent.swarm.bus import Bus
from agent.swarm.keys import Topic
from tests.test_acl import collect, tokens
from tests.tls_fleet import TlsFleet, free_port

MISSION = "acl-watch"


def test_an_observer_is_only_in_the_readers_subject() -> None:
    acl = fleet_acl(["uav1"], operators=["gcs1"], observers=["watch1"])
    subjects = {s["id"]: s["cert_common_names"] for s in acl["subjects"]}
    assert "watch1" in subjects["everyone"]
    policies = [p for p in acl["policies"] if any("watch1" in subjects[s] for s in p["subjects"])]
    assert [p["id"] for p in policies] == ["everyone"]  # read and be sent to; no put, no token
    rules = {r["id"]: r for r in acl["rules"]}
    assert "put" not in rules["read"]["messages"]
    assert "liveliness_token" not in rules["read"]["messages"]


def test_certs_cli_certifies_observers(tmp_path: Path) -> None:
    conf = tmp_path / "zenoh.json5"
    assert main(["certs", "--out", str(tmp_path / "pki"), "--uavs", "uav1,uav2",
                 "--observers", "watch1", "--zenoh-acl", str(conf)]) == 0
    assert (tmp_path / "pki" / "watch1" / "uav.key").exists()
    body = "".join(ln for ln in conf.read_text().splitlines(True) if not ln.startswith("//"))
    assert json.loads(body) == tls_acl_config(["uav1", "uav2"], observers=["watch1"])
    assert "observers watch1" in conf.read_text()
    assert main(["certs", "--out", str(tmp_path / "p2"), "--uavs", "uav1",
                 "--observers", "uav1"]) == 2  # one id, two roles


async def test_an_observers_puts_and_tokens_are_refused_and_it_still_reads(
        tmp_path: Path) -> None:
    fleet = TlsFleet.create(tmp_path / "pki", ["uav1", "uav2"], observers=["watch1"])
    hub = free_port()
    async with AsyncExitStack() as stack:
        uav1 = await stack.enter_async_context(Bus.open(fleet.bus("uav1", hub)))
        uav2 = await stack.enter_async_context(
            Bus.open(fleet.bus("uav2", free_port(), connect=(hub,))))
        watch = await stack.enter_async_context(
            Bus.open(fleet.bus("watch1", free_port(), connect=(hub,))))
        heard = uav1.subscribe(keys.mission_all(MISSION))
        alive = uav1.liveliness(keys.alive_all(MISSION))
        seen_by_watch = watch.subscribe(keys.mission_all(MISSION))
        await asyncio.sleep(0.5)  # declarations reach the peers
        # It reads: uav1's own State and token arrive at the observer.
        uav1_token = keys.alive(MISSION, "uav1", "real")
        uav1.declare_token(uav1_token)
        uav1.publish(keys.uav_key(MISSION, Topic.STATE, "uav1"), b"uav1 state")
        assert (keys.uav_key(MISSION, Topic.STATE, "uav1"), b"uav1 state") in await collect(
            seen_by_watch, b"uav1 state")
        # It may not speak: not as a UAV, not the go, no token.
        forged_token = keys.alive(MISSION, "uav1", "forgedbywatch")
        watch.declare_token(forged_token)
        for topic in (Topic.STATE, Topic.EPOCH, Topic.ALLOC, Topic.PLAN):
            watch.publish(keys.uav_key(MISSION, topic, "uav1"), b"forged by observer")
            watch.publish(keys.uav_key(MISSION, topic, "watch1"), b"forged by observer")
        watch.publish(keys.go(MISSION), b"forged by observer")
        asked = set(await watch.alive_keys(keys.alive_all(MISSION), timeout_s=2.0))
        assert uav1_token in asked  # the query went through, after every forged put
        own_token = keys.alive(MISSION, "uav2", "real")
        uav2.declare_token(own_token)
        uav2.publish(keys.uav_key(MISSION, Topic.STATE, "uav2"), b"sentinel")
        got = await collect(heard, b"sentinel")
        assert b"forged by observer" not in {p for _, p in got}, got
        assert (keys.uav_key(MISSION, Topic.STATE, "uav2"), b"sentinel") in got
        seen = await tokens(alive, own_token)
        assert forged_token not in seen and own_token in seen
        assert forged_token not in set(await uav1.alive_keys(keys.alive_all(MISSION), 0.5))
