"""agent.runtime.link, the one swarm link: the whole coordination protocol over real Zenoh
sessions (agreement, loss, hostile messages, a frozen announcer)."""

from __future__ import annotations

import asyncio
import hashlib
import signal
import textwrap
from collections.abc import Callable, Sequence
from contextlib import AsyncExitStack

from agent.protocol.epoch import Adopt, Replan
from agent.runtime.link import SwarmLink
from agent.runtime.listener import QueueListener
from agent.swarm import keys
from agent.swarm.bus import Bus
from agent.swarm.decode import Decoder
from agent.swarm.go import publish_go
from agent.swarm.keys import Topic
from agent.swarm.messages import EpochAnnounce, PlanCommit, State, Status, encode
from tests.test_bus import LEASE_S, config, endpoint, free_port, spawn_ready_peer

MISSION = "coord-test"


async def until(predicate: Callable[[], bool], timeout_s: float = 10.0) -> None:
    async with asyncio.timeout(timeout_s):
        while not predicate():
            await asyncio.sleep(0.02)


class Node:
    """One agent's link with a minimal agent behind it (see ``drive``)."""

    def __init__(self, bus: Bus, uav: str, position_enu: tuple[float, float, float],
                 **options: object) -> None:
        self.link, self.listener = SwarmLink.standalone(bus, MISSION, uav, position_enu,
                                                        **options)

    async def run(self) -> None:
        async with asyncio.TaskGroup() as tg:
            tg.create_task(self.link.run())
            tg.create_task(drive(self.link, self.listener))


async def drive(link: SwarmLink, listener: QueueListener) -> None:
    """A minimal agent: allocate (a digest of the inputs) and commit a plan on every round."""
    async for event in listener.events():
        if isinstance(event, Adopt):
            ann = event.announce
            text = repr((ann.members, ann.seed, [s.position_enu for s in ann.snapshot]))
            link.publish_digest(ann.epoch, hashlib.sha256(text.encode()).hexdigest(), {})
        rnd = link.machine.round
        if isinstance(event, Adopt | Replan) and rnd is not None:
            while rnd.needs_plan:  # plan against what is committed above, until consistent
                rnd.constraints()
                wps = ((0.0, 10.0 * rnd.rank, 30.0), (100.0, 10.0 * rnd.rank, 30.0))
                link.publish_commit(rnd.commit("top", wps, 10.0, 0.0))


def inside_fence(commit: PlanCommit) -> str | None:
    """The mission's own check: a 2 km square around the origin."""
    if any(abs(e) > 1000 or abs(n) > 1000 for e, n, _ in commit.waypoints_enu):
        return "outside the geofence"
    return None


def dropped(coord: SwarmLink, **at_least: int) -> Callable[[], bool]:
    return lambda: all(coord.drops[reason] >= n for reason, n in at_least.items())


def agreed(coords: Sequence[SwarmLink], members: Sequence[str]) -> bool:
    ids = {c.machine.current_id for c in coords}
    if len(ids) != 1 or None in ids:
        return False
    for c in coords:
        cur, agreement = c.machine.current, c.machine.agreement()
        if cur is None or cur.members != tuple(members):
            return False
        if agreement is None or not agreement.complete:
            return False
    return True


async def test_agents_agree_ignore_stale_and_forged_messages_and_survive_announcer_loss() -> None:
    ids = ["uav1", "uav2", "uav10"]
    ports = [free_port() for _ in range(4)]
    async with AsyncExitStack() as stack, asyncio.TaskGroup() as tg:
        buses = [await stack.enter_async_context(Bus.open(config(ports[0])))]
        for p in ports[1:]:
            buses.append(await stack.enter_async_context(Bus.open(config(p, (ports[0],)))))
        rogue = buses.pop()
        nodes = [Node(bus, uav, (10.0 * i, 0.0, 0.0), commit_check=inside_fence)
                 for i, (bus, uav) in enumerate(zip(buses, ids, strict=True))]
        coords = [n.link for n in nodes]
        tasks = [tg.create_task(n.run()) for n in nodes]
        await until(lambda: agreed(coords, ids))
        first = coords[0].machine.current
        assert first is not None and first.announcer == "uav1"

        # Every commit of the round reached every agent, in priority order.
        await until(lambda: all(len(c.last_commit) == 3 for c in coords))
        rounds = [c.machine.round for c in coords]
        assert [r.rank for r in rounds if r is not None] == [0, 1, 2]

        # A forged commit (uav1's, on uav2's key), a malformed state, a losing racer.
        forged = PlanCommit(first.epoch, "uav1", 9, 0, "top", ((0, 0, 30), (1, 0, 30)), 10.0, 0)
        rogue.publish(keys.uav_key(MISSION, Topic.PLAN, "uav2"), encode(forged))
        outside = PlanCommit(first.epoch, "uav10", 5, 2, "top", ((0, 0, 30), (9e4, 0, 30)), 10.0, 0)
        rogue.publish(keys.uav_key(MISSION, Topic.PLAN, "uav10"), encode(outside))
        rogue.publish(keys.uav_key(MISSION, Topic.STATE, "uav2"), b'{"v":1,"type":"state"}')
        loser = EpochAnnounce(
            first.epoch, "uav2", first.members, first.snapshot, first.seed, first.start_in_s
        )
        rogue.publish(keys.uav_key(MISSION, Topic.EPOCH, "uav2"), encode(loser))
        impostor = State(
            "uav2", "rogue0001", (0, 0, 0), None, (0, 0, 0), 1.0, Status.FLYING, 0, "", True
        )
        rogue.publish(keys.uav_key(MISSION, Topic.STATE, "uav2"), encode(impostor))
        for c in coords:
            # (the losing racer speaks as uav2: uav2 itself counts it as sent in its name)
            await until(dropped(c, bad_field=1, **({"sender_mismatch": 1} if c.me == "uav2"
                                                   else {"stale_epoch": 1})))
            await until(lambda c=c: c.duplicate_ids == {"uav2"})  # type: ignore[misc]
        assert "uav2" not in coords[1].peers  # its own id: never taken from the impostor
        for c in coords[1:]:
            await until(dropped(c, sender_mismatch=1))
        for c in coords[:2]:
            await until(dropped(c, impossible_trajectory=1))
            assert c.last_commit["uav10"].revision < 5  # the outside revision 5 did not land
        assert all(c.machine.current_id == (first.epoch, "uav1") for c in coords)
        assert coords[2].last_commit["uav1"].revision == 0  # the forged revision 9 did not land

        # The operator's go reaches everyone, once.
        seen = await publish_go(rogue, MISSION, repeat_s=0.2, period_s=0.1, wait_for_agents_s=10)
        assert len(seen) == 3
        await until(lambda: all(c.go_received for c in coords))

        # The announcer goes: the next lowest announces a higher epoch without it.
        tasks[0].cancel()
        await until(lambda: agreed(coords[1:], ["uav2", "uav10"]))
        second = coords[1].machine.current
        assert second is not None and second.announcer == "uav2"
        assert second.epoch > first.epoch

        # The old announcer's epoch, arriving late, changes nothing.
        before = [c.drops["stale_epoch"] for c in coords[1:]]
        rogue.publish(keys.uav_key(MISSION, Topic.EPOCH, "uav1"), encode(first))
        for c, n in zip(coords[1:], before, strict=True):
            await until(dropped(c, stale_epoch=n + 1))
            assert c.machine.current == second
        for t in tasks:
            t.cancel()


FROZEN_AGENT = textwrap.dedent(
    """
    import asyncio, sys
    from agent.swarm.bus import Bus, BusConfig
    from tests.test_runtime_link import Node

    async def main():
        cfg = BusConfig(listen=(sys.argv[1],), connect=(sys.argv[2],), lease_s=float(sys.argv[3]))
        async with Bus.open(cfg) as bus:
            node = Node(bus, "uav1", (0.0, 0.0, 0.0))
            print("ready", flush=True)
            await node.run()

    asyncio.run(main())
    """
)


async def test_frozen_lowest_agent_adopts_the_newer_epoch_on_resume_instead_of_fighting() -> None:
    ports = [free_port() for _ in range(4)]
    announcements: list[EpochAnnounce] = []
    async with AsyncExitStack() as stack, asyncio.TaskGroup() as tg:
        buses = [await stack.enter_async_context(Bus.open(config(ports[0])))]
        for p in ports[1:3]:
            buses.append(await stack.enter_async_context(Bus.open(config(p, (ports[0],)))))
        observer = Decoder(MISSION)
        watch = buses[2].subscribe(keys.topic_all(MISSION, Topic.EPOCH))

        async def record() -> None:
            async for key, payload in watch:
                msg = observer.decode(key, payload)
                if isinstance(msg, EpochAnnounce):
                    announcements.append(msg)

        tasks = [tg.create_task(record())]
        nodes = [Node(bus, uav, (10.0 * (i + 1), 0.0, 0.0))
                 for i, (bus, uav) in enumerate(zip(buses[:2], ["uav2", "uav3"], strict=True))]
        coords = [n.link for n in nodes]
        tasks += [tg.create_task(n.run()) for n in nodes]
        proc = await spawn_ready_peer(
            FROZEN_AGENT, endpoint(ports[3]), endpoint(ports[0]), str(LEASE_S)
        )
        try:
            everyone = ["uav1", "uav2", "uav3"]
            await until(lambda: all(c.machine.current_id is not None for c in coords))
            await until(lambda: agreed(coords, everyone))
            assert coords[0].machine.current_id == (coords[0].machine.highest_seen, "uav1")
            proc.send_signal(signal.SIGSTOP)
            await until(lambda: agreed(coords, ["uav2", "uav3"]))
            moved_on = coords[0].machine.current
            assert moved_on is not None and moved_on.announcer == "uav2"
            n_before = len(announcements)
            proc.send_signal(signal.SIGCONT)
            await until(lambda: agreed(coords, everyone))
            final = coords[0].machine.current
            assert final is not None and final.epoch > moved_on.epoch
            after = announcements[n_before:]
            # uav1 never answered with an epoch that does not beat the one the others were on.
            assert all(a.epoch > moved_on.epoch for a in after if a.announcer == "uav1")
        finally:
            proc.kill()
            await proc.wait()
        for t in tasks:
            t.cancel()
        watch.close()
