"""The mission clock: simulated seconds since a shared epoch, optionally sped up and skewed.

Plans carry times on this clock. On a real UAV ``speedup`` is 1 and the epoch is arbitrary: agents
never compare absolute clock readings with each other. Every time in the coordination protocol is
*relative to the receipt of an epoch announcement*, which reaches all agents within a few
milliseconds, so agents whose system clocks disagree by seconds still fly their plans in step.
In ``sim`` all vehicles and agents share ``epoch_unix_s`` and ``speedup`` so that tracks and event
logs line up sample by sample.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

__all__ = ["MissionClock"]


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
