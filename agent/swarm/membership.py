"""Swarm membership from Zenoh liveliness tokens: who is live, as join and loss events.

Each agent declares the token ``keys.alive(mission, uav, instance)`` and watches every token of
the mission (with history, so the peers already present are reported at once). A UAV is live
while at least one token carries its id. Two live tokens with the same UAV id but different
instances are two processes claiming one UAV: that is reported as a ``duplicate`` event, and the
id stays in :attr:`LiveSet.duplicates` until only one remains.

A peer that closes its session (or is killed: the socket closes) is seen gone within
milliseconds; a frozen or cut-off one only when its own lease expires (``BusConfig.lease_s``).

:class:`LiveSet` is the pure bookkeeping; :class:`Membership` is the async component that feeds
it from the bus and fans events out to listeners.
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections.abc import Callable, Iterable
from collections.abc import Set as AbstractSet
from dataclasses import dataclass, field
from typing import Literal

from agent.swarm import keys
from agent.swarm.bus import Bus, LivelinessChange
from agent.swarm.keys import Topic

__all__ = ["LiveSet", "Membership", "MembershipEvent", "unseen_announcers"]

log = logging.getLogger("agent.swarm.membership")


@dataclass(frozen=True)
class MembershipEvent:
    """A UAV joined, was lost, or is claimed by more than one agent."""

    kind: Literal["join", "loss", "duplicate"]
    uav: str
    t_s: float
    """When it was seen, on the observer's monotonic clock [s]."""


@dataclass
class LiveSet:
    """Live UAVs of one mission, from liveliness changes (pure; no I/O)."""

    mission: str
    _instances: dict[str, set[str]] = field(default_factory=dict)
    ignored: int = 0
    """Liveliness keys that were not agent tokens of this mission."""

    @property
    def live(self) -> frozenset[str]:
        return frozenset(self._instances)

    @property
    def duplicates(self) -> frozenset[str]:
        return frozenset(u for u, inst in self._instances.items() if len(inst) > 1)

    def apply(self, change: LivelinessChange, t_s: float) -> list[MembershipEvent]:
        """Record one token change; the events it causes."""
        parsed = keys.parse(self.mission, change.key)
        if parsed is None or parsed.topic is not Topic.ALIVE or parsed.uav is None:
            self.ignored += 1
            return []
        uav, instance = parsed.uav, parsed.instance or ""
        present = self._instances.get(uav)
        if change.alive:
            if present is None:
                self._instances[uav] = {instance}
                return [MembershipEvent("join", uav, t_s)]
            if instance in present:
                return []
            present.add(instance)
            return [MembershipEvent("duplicate", uav, t_s)]
        if present is None or instance not in present:
            return []
        present.discard(instance)
        if not present:
            del self._instances[uav]
            return [MembershipEvent("loss", uav, t_s)]
        return []

    def retain(self, present: Iterable[str], t_s: float) -> list[MembershipEvent]:
        """Keep only the tokens whose keys are in ``present`` (a fresh query); the losses.

        After the bus reopened its session, no DELETE reaches it for a token that went away
        in between: this settles them.
        """
        parsed = [keys.parse(self.mission, key) for key in present]
        alive = {(p.uav, p.instance or "") for p in parsed
                 if p is not None and p.topic is Topic.ALIVE and p.uav is not None}
        events: list[MembershipEvent] = []
        for uav, instances in list(self._instances.items()):
            for instance in list(instances):
                if (uav, instance) not in alive:
                    gone = LivelinessChange(keys.alive(self.mission, uav, instance), False)
                    events += self.apply(gone, t_s)
        return events


class Membership:
    """Holds this agent's token and watches everyone's; notify-style listeners.

    Usage: ``task_group.create_task(membership.run())``; ``membership.listen(callback)`` to be
    called (on the loop, synchronously) with every event; ``await membership.wait_for(pred)``.
    """

    def __init__(
        self,
        bus: Bus,
        mission: str,
        uav: str,
        instance: str,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self._bus = bus
        self.mission = keys.validate_id(mission, "mission")
        self.uav = keys.validate_id(uav, "uav id")
        self.instance = keys.validate_id(instance, "instance id")
        self._clock = clock
        self._live = LiveSet(self.mission)
        self._listeners: list[Callable[[MembershipEvent], None]] = []
        self._changed = asyncio.Event()
        self._running = asyncio.Event()

    @property
    def live(self) -> frozenset[str]:
        """UAV ids with a live token (this agent's own included once ``run`` has started)."""
        return self._live.live

    @property
    def duplicates(self) -> frozenset[str]:
        return self._live.duplicates

    def listen(self, callback: Callable[[MembershipEvent], None]) -> None:
        """Call ``callback(event)`` on the loop for every later event; it must not block."""
        self._listeners.append(callback)

    async def wait_for(self, predicate: Callable[[frozenset[str]], bool], timeout_s: float) -> None:
        """Until ``predicate(live)`` holds; TimeoutError after ``timeout_s``."""
        async with asyncio.timeout(timeout_s):
            while not predicate(self.live):
                self._changed.clear()
                await self._changed.wait()

    async def started(self) -> None:
        """Until the watch is declared and the own token announced."""
        await self._running.wait()

    def _emit(self, events: list[MembershipEvent]) -> None:
        for event in events:
            log.info("%s: %s %s", self.uav, event.kind, event.uav)
            for callback in list(self._listeners):
                callback(event)
        self._changed.set()

    async def resync(self, timeout_s: float = 1.0) -> None:
        """After :meth:`Bus.reopen`: report the tokens that went away meanwhile as losses."""
        present = await self._bus.alive_keys(keys.alive_all(self.mission), timeout_s)
        self._emit(self._live.retain(present, self._clock()))

    async def run(self) -> None:
        """Watch first (so no join is missed), then declare the own token; until cancelled."""
        sub = self._bus.liveliness(keys.alive_all(self.mission), history=True)
        token = self._bus.declare_token(keys.alive(self.mission, self.uav, self.instance))
        self._running.set()
        try:
            async for change in sub:
                self._emit(self._live.apply(change, self._clock()))
        finally:
            token.undeclare()
            sub.close()


def unseen_announcers(
    announcers: Iterable[tuple[str, str]], live: AbstractSet[str], me: str
) -> set[str]:
    """Announcers that peers name in their State but whose token this agent does not see.

    ``announcers`` holds ``(peer, epoch_announcer)`` from the peers' fresh States. A peer that
    follows an epoch of an announcer this agent cannot see has a link that this agent lacks:
    after a freeze both sides of one pair can lose each other for good (Zenoh dialled both
    ways), which no lease or token ever reports.
    """
    return {a for peer, a in announcers if a and a != me and peer in live and a not in live}
