"""The mission clock: simulated seconds since a shared epoch, optionally sped up and skewed.

Plans carry times on this clock. On a real UAV ``speedup`` is 1 and the epoch is arbitrary: agents
never compare absolute clock readings with each other. Every time in the coordination protocol is
*relative to the receipt of an epoch announcement*, which reaches all agents within a few
milliseconds, so agents whose system clocks disagree by seconds still fly their plans in step.
In ``sim`` all vehicles and agents share ``epoch_unix_s`` and ``speedup`` so that tracks and event
logs line up sample by sample.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

from agent.protocol.epoch import EpochMachine

__all__ = ["MissionClock", "PlanClocks"]


@dataclass(frozen=True)
class MissionClock:
    """``now_s() = speedup * (time.time() + skew_s - epoch_unix_s)``."""

    epoch_unix_s: float = 0.0
    """Wall-clock instant that is t = 0 [s since the Unix epoch]."""
    speedup: float = 1.0
    """How many simulated seconds pass per wall second."""
    skew_s: float = 0.0
    """A deliberate offset of this wall clock [s]; tests use it to show that skew is harmless."""

    def now_s(self) -> float:
        """Seconds on the mission clock."""
        return self.speedup * (time.time() + self.skew_s - self.epoch_unix_s)

    def wall_s(self, sim_s: float) -> float:
        """A span of mission-clock seconds as wall-clock seconds (for sleeps and timeouts)."""
        return sim_s / self.speedup


class PlanClocks:
    """One agent's two clocks: the protocol clock and the current epoch's plan clock.

    The protocol runs on wall seconds (plus this agent's skew), never sped up; plans run on the
    *epoch's plan clock*, whose zero is ``start_in_s`` after this agent received the
    announcement, counted in mission seconds (``speedup`` times faster in ``sim``). No absolute
    time is compared between agents, so skewed system clocks are harmless.
    """

    def __init__(self, clock: MissionClock, machine: EpochMachine) -> None:
        self.mission = clock
        self._machine = machine

    @property
    def speedup(self) -> float:
        """Mission seconds per wall second."""
        return self.mission.speedup

    def proto_now(self) -> float:
        """Protocol clock [s]: wall seconds (plus this agent's skew), never sped up."""
        return self.mission.now_s() / self.mission.speedup

    def plan_s(self, proto_s: float) -> float:
        """A protocol-clock instant on the current epoch's plan clock [mission s]; -inf before
        the first epoch."""
        cur = self._machine.current
        if cur is None:
            return -math.inf
        return (proto_s - self._machine.plan_starts_s[cur.epoch]) * self.mission.speedup

    def plan_now(self) -> float:
        """Current epoch's plan clock [mission s]; -inf before the first epoch."""
        return self.plan_s(self.proto_now())

    def shift_to_current(self, epoch: int) -> float | None:
        """Add to a time on ``epoch``'s plan clock to get the current one's [mission s]; None
        for an epoch this agent never adopted."""
        offset = self._machine.plan_offset_s(epoch)
        return None if offset is None else offset * self.mission.speedup
