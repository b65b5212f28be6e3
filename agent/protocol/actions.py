"""What the epoch machine and a planning round ask the agent to do: pure action records.

Every method of :class:`agent.protocol.epoch.EpochMachine` and
:class:`agent.protocol.prioritised.PlanningRound` returns a list of these (with the machine's
own :class:`~agent.protocol.epoch.Adopt`); the agent carries them out (publish, plan again,
count a drop).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from agent.swarm.messages import EpochAnnounce, MemberSnapshot, RejectReason, Vec3

__all__ = [
    "AnnounceDue",
    "DigestMismatch",
    "Drop",
    "Replan",
    "Republish",
]


@dataclass(frozen=True)
class AnnounceDue:
    """This agent must announce: build the message, publish it, and feed it back."""

    epoch: int
    members: tuple[str, ...]
    seed: int
    start_in_s: float
    announcer: str

    def build(self, positions: Mapping[str, MemberSnapshot | Vec3]) -> EpochAnnounce:
        """The announcement, with each member's snapshot (or just its predicted position)."""
        snaps = tuple(
            p if isinstance(p, MemberSnapshot) else MemberSnapshot(uav, p)
            for uav, p in ((m, positions[m]) for m in self.members)
        )
        return EpochAnnounce(
            self.epoch, self.announcer, self.members, snaps, self.seed, self.start_in_s
        )


@dataclass(frozen=True)
class Republish:
    """Publish the current announcement again (a member lags)."""

    announce: EpochAnnounce


@dataclass(frozen=True)
class Replan:
    """A higher-priority member committed a conflicting trajectory: plan again."""

    epoch: int
    because_of: str


@dataclass(frozen=True)
class Drop:
    """A message not acted upon (count it)."""

    reason: RejectReason
    detail: str


@dataclass(frozen=True)
class DigestMismatch:
    """A member computed a different allocation for the current epoch."""

    epoch: int
    uav: str
    theirs: str
    ours: str
