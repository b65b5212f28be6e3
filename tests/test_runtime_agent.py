"""agent.runtime.agent: the lifecycle's decisions (when the swarm launches) and an adoption
that ends in a committed plan, wired as ``swarmplan run`` wires it (real Zenoh session)."""

from __future__ import annotations

import asyncio
import socket
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from agent.mission.config import load_mission
from agent.protocol.epoch import Adopt
from agent.runtime.agent import Agent, AgentOptions
from agent.runtime.peers import Peer
from agent.swarm.bus import Bus, BusConfig
from agent.swarm.messages import EpochAnnounce, MemberSnapshot, State, Status
from tests.runtime_kit import PAPER4, ManualClock, fed_vehicle


def _endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


@asynccontextmanager
async def _agent(me: str = "uav1") -> AsyncIterator[tuple[Agent, ManualClock]]:
    mission = load_mission(PAPER4)
    clock = ManualClock()
    config = BusConfig(listen=(_endpoint(),), multicast_scouting=False)
    agent = Agent(mission, AgentOptions(me, "udpin://127.0.0.1:1", config, clock))
    async with Bus.open(config) as bus:
        agent._wire(bus)
        agent.ownship.vehicle = fed_vehicle(mission, (0.0, 45.0, 30.0))
        yield agent, clock


def _state(uav: str, status: Status) -> State:
    return State(uav, "i" + uav, (0.0, 0.0, 30.0), None, (0.0, 0.0, 0.0), 1.0, status, 0, "",
                 True)


async def test_the_launch_waits_for_the_go_or_a_swarm_already_flying() -> None:
    async with _agent() as (agent, _):
        assert not agent._launch_due()  # the fleet is not live and nobody said go
        agent.link.peers["uav3"] = Peer(_state("uav3", Status.WAITING), 0.0)
        assert not agent._launch_due()
        agent.link.peers["uav3"] = Peer(_state("uav3", Status.FLYING), 0.0)
        assert agent._launch_due()  # a swarm that has left: join it
        agent.link.peers.clear()
        agent.link.go_received = True
        assert agent._launch_due()


async def test_an_adopted_epoch_is_allocated_published_and_planned() -> None:
    async with _agent("uav1") as (agent, clock):
        agent.status = Status.HOLDING
        members = ("uav1", "uav2")
        snaps = tuple(MemberSnapshot(u, (0.0, 45.0 - 30.0 * i, 30.0), airborne=True)
                      for i, u in enumerate(members))
        ann = EpochAnnounce(1, "uav1", members, snaps, seed=3, start_in_s=0.5)
        machine = agent.link.machine
        machine.notify_live(members, clock.now_s())
        adopt = next(a for a in machine.notify_announce(ann, clock.now_s())
                     if isinstance(a, Adopt))
        agent.on_adopt(adopt)
        assert agent._decide_task is not None
        await agent._decide_task  # the allocation is decided off the event loop
        assert agent.decision is not None and agent.digest == agent.decision.digest
        assert machine.own_digest == agent.digest
        async with asyncio.timeout(20.0):
            while "uav1" not in agent.link.last_commit:
                await asyncio.sleep(0.05)
        commit = agent.link.last_commit["uav1"]
        assert commit.epoch == 1 and commit.revision == 0
        assert commit.channel == agent.decision.allocation["uav1"]
        assert agent._plan_task is not None
        agent._plan_task.cancel()
