"""The bus and membership over real Zenoh sessions on loopback (no mocks).

Sessions in this process for pub/sub and clean closes; a subprocess for the frozen (SIGSTOP)
peer, whose loss only its own lease reveals.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import signal
import socket
import subprocess
import sys
import textwrap
from collections.abc import AsyncIterator
from contextlib import AsyncExitStack, asynccontextmanager
from pathlib import Path
from typing import TypeVar

import pytest

from agent.sim.procs import unused_port
from agent.swarm import keys
from agent.swarm.bus import (
    Bus,
    BusConfig,
    BusError,
    LivelinessChange,
    Subscription,
    new_instance_id,
)
from agent.swarm.decode import Decoder
from agent.swarm.keys import Topic
from agent.swarm.membership import LiveSet, Membership, MembershipEvent, unseen_announcers
from agent.swarm.messages import State, Status, encode

MISSION = "bus-test"
LEASE_S = 0.5
T = TypeVar("T")
REPO = Path(__file__).resolve().parents[1]


def free_port() -> int:
    return unused_port(socket.SOCK_STREAM)  # outside the ephemeral range (see there)


def endpoint(port: int) -> str:
    return f"tcp/127.0.0.1:{port}"


def config(listen: int, connect: tuple[int, ...] = ()) -> BusConfig:
    return BusConfig(
        listen=(endpoint(listen),),
        connect=tuple(endpoint(p) for p in connect),
        lease_s=LEASE_S,
    )


@asynccontextmanager
async def swarm(n: int) -> AsyncIterator[tuple[list[Bus], list[int]]]:
    """``n`` buses; each connects to the first one (gossip finds the rest)."""
    ports = [free_port() for _ in range(n)]
    async with AsyncExitStack() as stack:
        buses = [await stack.enter_async_context(Bus.open(config(ports[0])))]
        for p in ports[1:]:
            buses.append(await stack.enter_async_context(Bus.open(config(p, (ports[0],)))))
        yield buses, ports


def state(uav: str, epoch: int = 1) -> State:
    return State(
        uav,
        "0123abcd",
        (1.0, 2.0, 30.0),
        None,
        (0.0, 0.0, 0.0),
        0.8,
        Status.FLYING,
        epoch,
        "",
        True,
    )


async def route_ready(tx: Bus, key: str, sub: Subscription[tuple[str, bytes]]) -> None:
    """Probe ``key`` until ``sub`` receives, then discard the probes: the route is up."""
    async with asyncio.timeout(10):
        while True:
            tx.publish(key, b"probe")
            try:
                await next_item(sub, 0.05)
                break
            except TimeoutError:
                pass
    await asyncio.sleep(0.1)
    with contextlib.suppress(TimeoutError):
        while True:
            await next_item(sub, 0.05)


async def next_item(it: AsyncIterator[T], timeout_s: float = 5.0) -> T:
    async with asyncio.timeout(timeout_s):
        return await anext(it)


async def test_state_round_trip_and_hostile_payloads_dropped_and_counted() -> None:
    async with swarm(2) as (buses, _):
        rx, tx = buses
        sub = rx.subscribe(keys.topic_all(MISSION, Topic.STATE))
        await route_ready(tx, keys.uav_key(MISSION, Topic.STATE, "probe"), sub)
        decoder = Decoder(MISSION)
        accepted: list[State] = []
        forged = encode(state("uav1"))
        tx.publish(keys.uav_key(MISSION, Topic.STATE, "uav2"), forged)  # uav1's state on uav2's key
        tx.publish(keys.uav_key(MISSION, Topic.STATE, "uav2"), b'{"v":1,"type":"state"')
        tx.publish(keys.uav_key(MISSION, Topic.STATE, "uav2"), b"x" * 100_000)  # dropped by bus
        async with asyncio.timeout(10.0):
            while not accepted:  # resent: a loaded machine may drop a sample after the big one
                valid = encode(state("uav1", epoch=7))
                tx.publish(keys.uav_key(MISSION, Topic.STATE, "uav1"), valid)
                with contextlib.suppress(TimeoutError):
                    while True:
                        key, payload = await next_item(sub, 0.2)
                        msg = decoder.decode(key, payload)
                        if isinstance(msg, State):
                            accepted.append(msg)
        assert set(accepted) == {state("uav1", epoch=7)}
        assert decoder.drops.as_dict() == {"sender_mismatch": 1, "not_json": 1}
        # Zenoh itself may drop a large sample under load (congestion control DROP): resend
        # until one arrives; every one that arrives is counted and none is delivered.
        async with asyncio.timeout(5.0):
            while rx.drops["oversize"] == 0:
                tx.publish(keys.uav_key(MISSION, Topic.STATE, "uav2"), b"x" * 100_000)
                await asyncio.sleep(0.05)
        with contextlib.suppress(TimeoutError):
            key, payload = await next_item(sub, 0.2)
            raise AssertionError(f"an oversize sample was delivered on {key}")


async def test_full_queue_drops_and_counts_instead_of_blocking() -> None:
    ports = [free_port(), free_port()]
    small = BusConfig(listen=(endpoint(ports[0]),), lease_s=LEASE_S, queue_size=4)
    async with Bus.open(small) as rx, Bus.open(config(ports[1], (ports[0],))) as tx:
        small_queue = rx.subscribe(keys.topic_all(MISSION, Topic.STATE))
        await route_ready(tx, keys.uav_key(MISSION, Topic.STATE, "probe"), small_queue)
        sub = small_queue
        key = keys.uav_key(MISSION, Topic.STATE, "uav2")
        for i in range(20):
            tx.publish(key, str(i).encode())
        async with asyncio.timeout(5):
            while rx.drops["queue_full"] < 16:
                await asyncio.sleep(0.01)
        got = [await next_item(sub) for _ in range(4)]
        assert [p for _, p in got] == [b"0", b"1", b"2", b"3"]
        sub.close()
        with pytest.raises(StopAsyncIteration):
            await next_item(sub)


async def test_membership_sees_joins_a_duplicate_and_a_closed_peer_at_once() -> None:
    ports = [free_port() for _ in range(3)]
    events: list[MembershipEvent] = []
    async with Bus.open(config(ports[0])) as bus1, asyncio.TaskGroup() as tg:
        m1 = Membership(bus1, MISSION, "uav1", new_instance_id())
        m1.listen(events.append)
        task = tg.create_task(m1.run())
        async with Bus.open(config(ports[1], (ports[0],))) as bus2:
            m2 = Membership(bus2, MISSION, "uav2", new_instance_id())
            task2 = tg.create_task(m2.run())
            await m1.wait_for(lambda live: live == {"uav1", "uav2"}, 5)
            await m2.wait_for(lambda live: live == {"uav1", "uav2"}, 5)  # history
            async with Bus.open(config(ports[2], (ports[0],))) as bus3:
                impostor = Membership(bus3, MISSION, "uav2", new_instance_id())
                task3 = tg.create_task(impostor.run())
                await m1.wait_for(lambda _: m1.duplicates == {"uav2"}, 5)
                task3.cancel()
            await m1.wait_for(lambda _: not m1.duplicates, 5)
            assert m1.live == {"uav1", "uav2"}  # the other uav2 agent is still there
            task2.cancel()
        await m1.wait_for(lambda live: live == {"uav1"}, 5)
        task.cancel()
    assert [(e.kind, e.uav) for e in events] == [
        ("join", "uav1"),
        ("join", "uav2"),
        ("duplicate", "uav2"),
        ("loss", "uav2"),
    ]


PEER_SCRIPT = textwrap.dedent(
    """
    import asyncio, sys
    from agent.swarm.bus import Bus, BusConfig
    from agent.swarm import keys

    async def main():
        listen, connect, lease = sys.argv[1], sys.argv[2], float(sys.argv[3])
        cfg = BusConfig(listen=(listen,), connect=(connect,), lease_s=lease)
        async with Bus.open(cfg) as bus:
            bus.declare_token(keys.alive("bus-test", "uav9", "frozen01"))
            print("ready", flush=True)
            await asyncio.sleep(60)

    asyncio.run(main())
    """
)


async def spawn_ready_peer(script: str, *args: str) -> asyncio.subprocess.Process:
    """Start ``python -c script args`` in the repository and wait for its ``ready`` line."""
    proc = await asyncio.create_subprocess_exec(
        sys.executable,
        "-c",
        script,
        *args,
        cwd=REPO,
        stdout=subprocess.PIPE,
        env={**os.environ, "PYTHONPATH": str(REPO)},
    )
    try:
        assert proc.stdout is not None
        async with asyncio.timeout(15):
            assert (await proc.stdout.readline()).strip() == b"ready"
    except BaseException:
        proc.kill()
        await proc.wait()
        raise
    return proc


async def test_frozen_peer_is_lost_after_its_lease_and_rejoins_on_resume() -> None:
    ports = [free_port(), free_port()]
    events: list[MembershipEvent] = []
    async with Bus.open(config(ports[0])) as bus, asyncio.TaskGroup() as tg:
        watcher = Membership(bus, MISSION, "uav1", new_instance_id())
        watcher.listen(events.append)
        task = tg.create_task(watcher.run())
        proc = await spawn_ready_peer(
            PEER_SCRIPT, endpoint(ports[1]), endpoint(ports[0]), str(LEASE_S)
        )
        try:
            await watcher.wait_for(lambda live: "uav9" in live, 5)
            proc.send_signal(signal.SIGSTOP)
            await watcher.wait_for(lambda live: "uav9" not in live, 5 + LEASE_S)
            proc.send_signal(signal.SIGCONT)
            await watcher.wait_for(lambda live: "uav9" in live, 10)
        finally:
            proc.kill()
            await proc.wait()
        await watcher.wait_for(lambda live: "uav9" not in live, 5)
        task.cancel()
    assert [(e.kind, e.uav) for e in events] == [
        ("join", "uav1"),
        ("join", "uav9"),
        ("loss", "uav9"),
        ("join", "uav9"),
        ("loss", "uav9"),
    ]


async def test_json5_config_file_with_cli_overrides_and_a_liveliness_query(tmp_path: Path) -> None:
    ports = [free_port(), free_port()]
    conf = tmp_path / "zenoh.json5"
    conf.write_text(
        "// the operator's file: endpoints and lease\n"
        f'{{ mode: "peer", listen: {{ endpoints: ["{endpoint(ports[0])}"] }},\n'
        "  scouting: { multicast: { enabled: false } },\n"
        "  transport: { link: { tx: { lease: 700 } } } }\n"
    )
    from_file = BusConfig(config_file=conf, lease_s=None)
    assert from_file.to_zenoh().get_json("transport/link/tx/lease") == "700"
    assert BusConfig(config_file=conf).to_zenoh().get_json("transport/link/tx/lease") == "1000"
    async with Bus.open(from_file) as a, Bus.open(config(ports[1], (ports[0],))) as b:
        b.declare_token(keys.alive(MISSION, "uav2", "inst0002"))
        a.declare_token(keys.alive(MISSION, "uav1", "inst0001"))
        async with asyncio.timeout(5):
            while len(await a.alive_keys(keys.alive_all(MISSION), timeout_s=0.5)) < 2:
                await asyncio.sleep(0.05)
        assert sorted(await b.alive_keys(keys.alive_all(MISSION), timeout_s=0.5)) == [
            keys.alive(MISSION, "uav1", "inst0001"),
            keys.alive(MISSION, "uav2", "inst0002"),
        ]


def test_bad_config_is_a_bus_error_naming_the_problem(tmp_path: Path) -> None:
    bad = tmp_path / "bad.json5"
    bad.write_text("{ mode: ")
    with pytest.raises(BusError, match="invalid Zenoh configuration"):
        BusConfig(config_file=bad).to_zenoh()
    with pytest.raises(BusError):
        BusConfig(listen=("nonsense",)).to_zenoh()


async def test_mailbox_keeps_the_latest_samples_for_a_batch_drain() -> None:
    async with swarm(2) as (buses, _):
        rx, tx = buses
        box = rx.mailbox(keys.topic_all(MISSION, Topic.STATE), capacity=3)
        seen = rx.subscribe(keys.topic_all(MISSION, Topic.STATE))
        key = keys.uav_key(MISSION, Topic.STATE, "uav2")
        await route_ready(tx, key, seen)
        box.drain()
        for i in range(6):
            tx.publish(key, str(i).encode())
        tx.publish(key, b"x" * 100_000)
        for _ in range(6):  # all delivered (the oversized one is dropped before any queue)
            await next_item(seen)
        got: list[tuple[str, bytes]] = []
        async with asyncio.timeout(5):
            while rx.drops["oversize"] < 2:  # once by the callback, once by a drain
                got += box.drain()
                await asyncio.sleep(0.01)
        # The ring kept only the newest three samples ("3" only if drained before the last).
        assert [p for _, p in got] in ([b"4", b"5"], [b"3", b"4", b"5"])
        assert {k for k, _ in got} == {key}
        box.close()
        assert box.drain() == []


async def test_a_mailbox_drains_nothing_while_its_session_is_being_replaced() -> None:
    """``reopen`` closes the old session before it declares the ring again on the new one: a
    drain in between found the ring deleted (zenoh.ZError), which killed an agent mid-flight
    in the partition test."""
    async with swarm(2) as (buses, _):
        rx, tx = buses
        box = rx.mailbox(keys.topic_all(MISSION, Topic.STATE))
        seen = rx.subscribe(keys.topic_all(MISSION, Topic.STATE))
        key = keys.uav_key(MISSION, Topic.STATE, "uav2")
        await route_ready(tx, key, seen)
        await asyncio.to_thread(rx._session.close)  # reopen's first step
        assert box.drain() == []


async def test_reopen_keeps_subscriptions_mailboxes_and_the_token_and_settles_lost_tokens() -> None:
    """A reopened session has a new Zenoh id; what was declared works again on it, the peers
    see this agent leave and come back, and a token that left meanwhile becomes a loss."""
    ports = [free_port() for _ in range(3)]
    events: list[MembershipEvent] = []
    async with (
        Bus.open(config(ports[0], (ports[1], ports[2]))) as bus1,
        Bus.open(config(ports[1], (ports[0],))) as bus2,
        asyncio.TaskGroup() as tg,
    ):
        m1 = Membership(bus1, MISSION, "uav1", new_instance_id())
        m2 = Membership(bus2, MISSION, "uav2", new_instance_id())
        seen_by_2: list[MembershipEvent] = []
        m1.listen(events.append)
        m2.listen(seen_by_2.append)
        tasks = [tg.create_task(m1.run()), tg.create_task(m2.run())]
        key1 = keys.uav_key(MISSION, Topic.STATE, "uav1")
        key2 = keys.uav_key(MISSION, Topic.STATE, "uav2")
        at_1 = bus1.subscribe(key2)
        box_1 = bus1.mailbox(key2)
        at_2 = bus2.subscribe(key1)
        async with Bus.open(config(ports[2], (ports[0],))) as bus3:
            m3 = Membership(bus3, MISSION, "uav3", new_instance_id())
            task3 = tg.create_task(m3.run())
            await m1.wait_for(lambda live: live == {"uav1", "uav2", "uav3"}, 5)
            await m2.wait_for(lambda live: "uav1" in live, 5)
            await route_ready(bus2, key2, at_1)
            box_1.drain()
            zid = bus1.zid
            # uav3 leaves while uav1's session is being replaced: no DELETE reaches uav1.
            closing = asyncio.ensure_future(bus1.reopen())
            await asyncio.sleep(0)
            task3.cancel()
        await closing
        await m1.resync()
        assert bus1.zid != zid and bus1.reopened == 1
        await m1.wait_for(lambda live: live == {"uav1", "uav2"}, 5)
        await m2.wait_for(
            lambda live: (
                "uav1" in live and any(e.kind == "loss" and e.uav == "uav1" for e in seen_by_2)
            ),
            10,
        )
        await route_ready(bus2, key2, at_1)
        await route_ready(bus1, key1, at_2)
        bus2.publish(key2, b"after")
        async with asyncio.timeout(5):
            while not any(p == b"after" for _, p in box_1.drain()):
                await asyncio.sleep(0.02)
        for t in tasks:
            t.cancel()
    assert ("loss", "uav3") in [(e.kind, e.uav) for e in events]
    assert [(e.kind, e.uav) for e in seen_by_2 if e.uav == "uav1"] == [
        ("join", "uav1"),
        ("loss", "uav1"),
        ("join", "uav1"),
    ]


def test_retain_turns_tokens_missing_from_a_fresh_query_into_losses() -> None:
    live = LiveSet(MISSION)
    for uav, inst in [
        ("uav1", "aaaa1111"),
        ("uav2", "bbbb2222"),
        ("uav2", "cccc3333"),
        ("uav3", "dddd4444"),
    ]:
        live.apply(LivelinessChange(keys.alive(MISSION, uav, inst), True), 0.0)
    assert live.duplicates == {"uav2"}
    present = [
        keys.alive(MISSION, "uav1", "aaaa1111"),
        keys.alive(MISSION, "uav2", "cccc3333"),
        "someone/else/entirely",
    ]
    events = live.retain(present, 5.0)
    assert [(e.kind, e.uav, e.t_s) for e in events] == [("loss", "uav3", 5.0)]
    assert live.live == {"uav1", "uav2"} and not live.duplicates
    assert live.retain(present, 6.0) == []


def test_unseen_announcers_are_named_by_live_peers_only() -> None:
    live = {"uav2", "uav3", "uav4"}
    fresh = [("uav2", "uav1"), ("uav3", "uav1"), ("uav4", "uav2"), ("uav9", "uav7"),
             ("uav3", ""), ("uav2", "uav4")]
    assert unseen_announcers(fresh, live, "uav4") == {"uav1"}
    assert unseen_announcers(fresh, live | {"uav1"}, "uav4") == set()
    assert unseen_announcers([("uav2", "uav1")], live, "uav1") == set()  # that is me
