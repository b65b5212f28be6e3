"""The departure hold of one agent: in a departure epoch it plans only on a settled prefix of
higher-priority commits, and leaves only while its own commit joins it.

The rules are :mod:`agent.protocol.departure`'s (pure); this keeps the per-epoch state (is
this epoch a departure, has this UAV left yet) and reads the clock and the vehicle for them.
"""

from __future__ import annotations

from agent.mission.config import Mission
from agent.protocol.departure import HOLD_MAX_S, Hold, hold_decision, settled
from agent.protocol.epoch import PlanningRound
from agent.protocol.horizon import HOVER_SPEED_M_S
from agent.runtime.clock import PlanClocks
from agent.runtime.ownship import Ownship

__all__ = ["DepartureHold"]

_HOLD_LATE_S = 0.5
"""A plan released from the departure hold this much behind its schedule is made again from
the hover [s, wall]: flown late, its first item would be ahead of the vehicle."""


class DepartureHold:
    """Whether this UAV holds at its start in the current epoch (see the module)."""

    def __init__(self, mission: Mission, clocks: PlanClocks, ownship: Ownship) -> None:
        self.mission = mission
        self.clocks = clocks
        self.ownship = ownship
        self.departure_epoch = False
        """Whether the current epoch is a departure (every member hovered)."""
        self.departed = True
        """False from a departure epoch's adoption until this UAV's first upload in it."""

    def adopt(self, departure_epoch: bool) -> None:
        """A new epoch: a departure (every member hovered) holds until this UAV's upload."""
        self.departure_epoch = departure_epoch
        self.departed = not departure_epoch

    def departing(self) -> bool:
        """Whether this UAV hovers in a departure epoch, not sent on its way yet, and within
        the hold's deadline."""
        return (not self.departed and self.ownship.speed_m_s() <= HOVER_SPEED_M_S
                and self.clocks.plan_now() / self.clocks.speedup < HOLD_MAX_S)

    def settled(self, rnd: PlanningRound, with_own: bool) -> bool:
        """Whether the higher-priority prefix (and, ``with_own``, the own commit) has settled."""
        commits = rnd.commits()
        chain = [commits.get(u) for u in rnd.higher] + ([rnd.own] if with_own else [])
        return settled(chain, self.mission.scene.safe_distance_m)

    def decision(self, rnd: PlanningRound, settle: bool) -> Hold:
        """:func:`agent.protocol.departure.hold_decision` for the own commit, now (``settle``:
        within a departure's hold)."""
        if self.departed:
            return "go"
        own = rnd.own
        assert own is not None
        joins = not settle or self.settled(rnd, with_own=True)
        behind_s = self.clocks.plan_now() - (own.depart_s - self.ownship.spin_up_s())
        return hold_decision(settle, joins, behind_s, _HOLD_LATE_S * self.clocks.speedup)
