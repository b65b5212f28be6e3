"""How late the agent's event loop runs: what a swarm sped up beyond its machine shows first.

Every timer of the agent (States, leases, the plan clock's reaction horizon) assumes the loop
wakes when asked. On a machine that cannot keep up (``sim --speedup K`` too high, a CPU hog)
it wakes late, and every schedule slips by as much. :class:`LoopLag` measures the overshoot of
a short sleep; the agent reports it as a ``loop_lag`` event whenever a window's worst exceeds
:data:`REPORT_LAG_S`, so that ``sim`` can say so, and refuse to go on (``agent.sim``).
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable
from dataclasses import dataclass

__all__ = ["REPORT_LAG_S", "LoopLag"]

REPORT_LAG_S = 0.25
"""A window whose worst overshoot passes this is reported [s, wall]."""
_TICK_S = 0.1
_WINDOW_S = 2.0


@dataclass(frozen=True)
class LoopLag:
    """The worst overshoot of a ``_TICK_S`` sleep per window [s, wall]."""

    report: Callable[[float], None]
    """Called with a window's worst overshoot when it passes :data:`REPORT_LAG_S`."""

    async def run(self) -> None:
        """Measure until cancelled."""
        window_end = time.monotonic() + _WINDOW_S
        window_worst = 0.0
        while True:
            t0 = time.monotonic()
            await asyncio.sleep(_TICK_S)
            now = time.monotonic()
            window_worst = max(window_worst, now - t0 - _TICK_S)
            if now >= window_end:
                if window_worst > REPORT_LAG_S:
                    self.report(window_worst)
                window_end, window_worst = now + _WINDOW_S, 0.0
