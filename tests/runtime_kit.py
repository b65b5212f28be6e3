"""Building blocks for the runtime collaborators' tests: a hand-wound mission clock, a vehicle
adapter fed directly (its own state store, as its telemetry callbacks feed it), and a swarm link
on a real Zenoh session with an epoch adopted."""

from __future__ import annotations

import socket
import time
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pymap3d

from agent.autopilot.mission_items import GeoPoint
from agent.autopilot.vehicle import Vehicle
from agent.mission.config import Mission, load_mission
from agent.protocol.epoch import EpochParams
from agent.runtime.clock import MissionClock, PlanClocks
from agent.runtime.events import EventLog
from agent.runtime.link import SwarmLink
from agent.runtime.listener import QueueListener
from agent.runtime.peers import OwnReport
from agent.swarm.bus import Bus, BusConfig
from agent.swarm.messages import EpochAnnounce, MemberSnapshot, PlanCommit, State, Status

ROOT = Path(__file__).resolve().parent.parent
PAPER4 = ROOT / "mission_configs" / "paper-4uav.yaml"

__all__ = ["PAPER4", "ManualClock", "World", "fed_vehicle", "world"]


@dataclass(frozen=True)
class ManualClock(MissionClock):
    """A mission clock that reads what the test sets (``now[0]``, wall seconds)."""

    now: list[float] = field(default_factory=lambda: [1000.0])

    def now_s(self) -> float:
        return self.speedup * self.now[0]


def fed_vehicle(mission: Mission, enu: tuple[float, float, float] = (0.0, 0.0, 30.0),
                velocity_ned: tuple[float, float, float] = (0.0, 0.0, 0.0),
                **changes: Any) -> Vehicle:
    """An unconnected adapter whose state says the vehicle is at ``enu`` (about the mission
    origin), healthy, linked and in the air unless ``changes`` say otherwise."""
    o = mission.origin
    lat, lon, alt = pymap3d.enu2geodetic(*enu, o.lat, o.lon, o.alt)
    vehicle = Vehicle("uavT")
    state: dict[str, Any] = dict(
        position=GeoPoint(lat=float(lat), lon=float(lon), alt=float(alt)),
        relative_altitude_m=enu[2], position_time_s=time.monotonic(), velocity_ned_m_s=velocity_ned,
        link_ok=True, connected=True, in_air=True, armed=True,
        home=GeoPoint(lat=o.lat, lon=o.lon, alt=o.alt))
    state.update(changes)
    vehicle._publish(**state)
    return vehicle


@dataclass
class World:
    """A mission, a hand-wound clock and a link on a real bus, for one UAV (``me``)."""

    mission: Mission
    me: str
    clock: ManualClock
    link: SwarmLink
    clocks: PlanClocks
    events: EventLog

    def proto_now(self) -> float:
        return self.clock.now_s() / self.clock.speedup

    def adopt(self, members: tuple[str, ...], epoch: int = 1,
              positions: dict[str, tuple[float, float]] | None = None,
              airborne: bool = True, start_in_s: float = 0.5) -> EpochAnnounce:
        """Feed an announcement of ``members`` to the link's machine (as if it arrived now)."""
        fleet = {u.id: u.start for u in self.mission.fleet}
        snaps = tuple(MemberSnapshot(u, (*(positions or fleet).get(u, (0.0, 0.0)), 30.0),
                                     (0.0, 0.0, 0.0), airborne) for u in members)
        ann = EpochAnnounce(epoch, members[0], members, snaps, seed=7, start_in_s=start_in_s)
        self.link.machine.notify_live(members, self.proto_now())
        self.link.machine.notify_announce(ann, self.proto_now())
        assert self.link.machine.current == ann
        return ann

    def peer_state(self, uav: str, enu: tuple[float, float, float],
                   velocity: tuple[float, float, float] = (0.0, 0.0, 0.0),
                   status: Status = Status.FLYING, epoch: int = 1) -> None:
        """A peer's State, as the link records it on arrival."""
        from agent.runtime.peers import Peer
        self.link.peers[uav] = Peer(State(uav, "inst" + uav, enu, None, velocity, 1.0, status,
                                          epoch, "", True), self.proto_now())

    def commit(self, commit: PlanCommit) -> None:
        """A peer's commit, as the link records it when accepted."""
        self.link.last_commit[commit.uav] = commit
        self.link.commit_log.record(commit, self.proto_now())
        rnd = self.link.machine.round
        if rnd is not None and commit.epoch == rnd.epoch:
            rnd.on_commit(commit)


def _endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


@asynccontextmanager
async def world(me: str = "uav2", mission_path: Path = PAPER4,
                speedup: float = 1.0) -> AsyncIterator[World]:
    """A :class:`World` over a fresh Zenoh session (nothing connects to it)."""
    mission = load_mission(mission_path)
    clock = ManualClock(speedup=speedup)
    events = EventLog(None, me, clock)
    async with Bus.open(BusConfig(listen=(_endpoint(),), multicast_scouting=False)) as bus:
        link = SwarmLink(bus, mission.name, me, listener=QueueListener(),
                         own=lambda: OwnReport(None), status=lambda: Status.FLYING,
                         params=EpochParams(base_seed=mission.allocation.seed),
                         clock=lambda: clock.now_s() / clock.speedup, speedup=speedup,
                         events=events)
        yield World(mission, me, clock, link, PlanClocks(clock, link.machine), events)


@dataclass
class Crew:
    """The planning collaborators of one agent over a :class:`World`."""

    ownship: Any
    traffic: Any
    hold: Any
    planner: Any
    replan: Any
    events_seen: list[dict[str, Any]]


def crew(w: World, vehicle: Vehicle) -> Crew:
    """Ownship, Traffic, DepartureHold and OwnPlanner wired as the agent wires them; the events
    they emit are collected in ``events_seen``."""
    from agent.runtime.hold import DepartureHold
    from agent.runtime.ownship import Ownship
    from agent.runtime.planning import OwnPlanner, ReplanSignal
    from agent.runtime.traffic import Traffic

    seen: list[dict[str, Any]] = []
    emit = w.events.emit

    def record(kind: str, **fields: Any) -> dict[str, Any]:
        event = emit(kind, **fields)
        seen.append(event)
        return event

    w.events.emit = record  # type: ignore[method-assign]
    ownship = Ownship(w.me, w.mission, w.clocks, w.events)
    ownship.vehicle = vehicle
    w.link._own = ownship.report  # the link reports this vehicle, as the agent wires it
    traffic = Traffic(w.me, w.mission, w.link, w.clocks)
    hold = DepartureHold(w.mission, w.clocks, ownship)
    replan = ReplanSignal()
    planner = OwnPlanner(w.me, w.mission, w.link, w.clocks, ownship, traffic, hold, w.events,
                         replan)
    return Crew(ownship, traffic, hold, planner, replan, seen)
