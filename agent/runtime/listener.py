"""What the swarm link tells the agent (:class:`LinkListener`), and a listener that queues it
for tools and tests (:class:`QueueListener`)."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator
from typing import Protocol

from agent.protocol.actions import Replan
from agent.protocol.epoch import Adopt
from agent.swarm.membership import MembershipEvent
from agent.swarm.messages import Go, PlanCommit, State

__all__ = ["LinkEvent", "LinkListener", "QueueListener"]


class LinkListener(Protocol):
    """What the agent is told by its link, synchronously on the loop (none may block)."""

    def on_adopt(self, adopt: Adopt) -> None:
        """A new epoch is adopted: run the round's decisions, publish the digest, plan."""

    def on_round_changed(self, replan: Replan | None) -> None:
        """The round's commits changed: a higher-priority conflict (``replan``), or any
        accepted commit while taking part (None)."""

    def on_peer_state(self, state: State, now_s: float) -> None:
        """A peer's State was recorded while this agent takes part in rounds."""

    def on_peer_commit(self, commit: PlanCommit, accepted: bool) -> None:
        """A peer's commit arrived (``accepted``: it is now that peer's latest)."""

    def on_membership(self, event: MembershipEvent) -> None:
        """A token appeared or went (after the link itself recorded it)."""

    def on_go(self, go: Go) -> None:
        """The operator's go (reported once)."""

    def on_launch_input(self) -> None:
        """Something that can make the launch due: a token, a peer's new status, the go."""


LinkEvent = Adopt | Replan | MembershipEvent | Go


class QueueListener:
    """A :class:`LinkListener` that queues adoptions, replans, membership events and the go,
    for tools and tests (``events()``)."""

    def __init__(self) -> None:
        self._queue: asyncio.Queue[LinkEvent] = asyncio.Queue()

    def on_adopt(self, adopt: Adopt) -> None:
        self._queue.put_nowait(adopt)

    def on_round_changed(self, replan: Replan | None) -> None:
        if replan is not None:
            self._queue.put_nowait(replan)

    def on_peer_state(self, state: State, now_s: float) -> None:
        pass

    def on_peer_commit(self, commit: PlanCommit, accepted: bool) -> None:
        pass

    def on_membership(self, event: MembershipEvent) -> None:
        self._queue.put_nowait(event)

    def on_go(self, go: Go) -> None:
        self._queue.put_nowait(go)

    def on_launch_input(self) -> None:
        pass

    async def events(self) -> AsyncIterator[LinkEvent]:
        """What the link reported, in order."""
        while True:
            yield await self._queue.get()
