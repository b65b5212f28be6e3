"""The observer's side of the bus: every key of the mission, decoded, into the model.

Read-only by construction: this module only subscribes (tokens, announcements, digests,
commits, the go as they arrive; States kept in a Zenoh ring and drained when a frame is built,
which costs about half the CPU of a callback per sample and wakes the loop once per frame); it
never puts and declares no liveliness token, so the agents never count the observer as a
member. With access control its certificate is an observer's (``swarmplan certs
--observers``), which may subscribe and nothing else.

Every payload passes the agents' strict decoder (:class:`agent.swarm.decode.Decoder`): a
malformed or forged message is dropped and counted, and the counts (decoder's and bus's) reach
the model as ``dropped`` events.
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections.abc import Callable
from typing import Final

from agent.mission.config import Mission
from agent.swarm import keys
from agent.swarm.bus import Bus, Mailbox
from agent.swarm.decode import Decoder
from agent.swarm.keys import Topic
from agent.swarm.messages import Limits
from agent.watch.model import WatchModel

__all__ = ["OBSERVER_LEASE_S", "STATE_RING", "Observer", "mission_limits"]

log = logging.getLogger("agent.watch.observer")

STATE_RING: Final = 1024
"""States kept between two drains (the oldest go first): 10 s of 20 UAVs' States at 5 Hz.
Every frame and every snapshot drains first, so the ring holds one frame's worth."""
OBSERVER_LEASE_S: Final = 5.0
"""The observer's own Zenoh lease [s]. It is no member, so nobody needs to notice its loss
quickly; the agents' 1 s lease means 4 keep-alives a second to each of them (80 a second to
20 UAVs) for nothing. The agents' losses are seen by their own leases (FINDINGS.md)."""


def mission_limits(mission: Mission) -> Limits:
    """The decoder's bounds the agents use (``agent.runtime.agent``): a commit no vehicle of
    the mission could fly is dropped here too."""
    return Limits(plan_max_speed_m_s=mission.agent.vehicle_max_speed_m_s,
                  geofence=mission.scene.geofence)


class Observer:
    """Feeds ``model`` from ``bus`` until cancelled (``run``)."""

    def __init__(self, bus: Bus, mission: Mission, model: WatchModel,
                 clock: Callable[[], float] = time.time) -> None:
        self.bus = bus
        self.mission = mission.name
        self.model = model
        self.decoder = Decoder(mission.name, mission_limits(mission))
        self._clock = clock
        self._states: Mailbox | None = None
        self.started = asyncio.Event()
        """Set once every subscription is declared."""

    def accept(self, key: str, payload: bytes) -> None:
        """One sample: decoded strictly into the model, or dropped and counted."""
        msg = self.decoder.decode(key, payload)
        if msg is not None:
            self.model.message(msg, self._clock())

    def drain(self) -> None:
        """The States received since the last drain, then the drop counts."""
        if self._states is not None:
            for key, payload in self._states.drain():
                self.accept(key, payload)
        counts = dict(self.decoder.drops.counts)
        for reason, n in self.bus.drops.counts.items():
            counts[reason] = counts.get(reason, 0) + n
        self.model.dropped(counts, self._clock())

    async def _tokens(self) -> None:
        sub = self.bus.liveliness(keys.alive_all(self.mission), history=True)
        try:
            async for change in sub:
                self.drain()  # a State sent before a loss is never applied after it
                self.model.token(change, self._clock())
        finally:
            sub.close()

    async def _messages(self) -> None:
        m = self.mission
        sub = self.bus.subscribe(*(keys.topic_all(m, t) for t in (Topic.EPOCH, Topic.ALLOC,
                                                                    Topic.PLAN)), keys.go(m))
        try:
            async for key, payload in sub:
                self.accept(key, payload)
        finally:
            sub.close()

    async def _hold_states(self) -> None:
        """Keep the States' ring declared; :meth:`drain` empties it (each frame does, first)."""
        self._states = self.bus.mailbox(keys.topic_all(self.mission, Topic.STATE),
                                        capacity=STATE_RING)
        self.started.set()
        try:
            await asyncio.Event().wait()  # until cancelled
        finally:
            self._states.close()
            self._states = None

    async def run(self) -> None:
        """Subscribe and feed the model until cancelled."""
        try:
            async with asyncio.TaskGroup() as tg:
                tg.create_task(self._tokens(), name="watch-tokens")
                tg.create_task(self._messages(), name="watch-messages")
                tg.create_task(self._hold_states(), name="watch-states")
        finally:
            log.info("observer stopped after %d messages, %d dropped", self.model.messages,
                     self.decoder.drops.total)
