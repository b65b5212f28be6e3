"""The departure: a hovering swarm plans in priority order and leaves on settled plans only.

Prioritised planning converges (:mod:`agent.protocol.epoch`: rank k replans at most once per
higher-priority commit), but when 20 agents all plan at once on shared CPUs most of those plans
are thrown away (each takes seconds, and a higher commit makes it stale), and a swarm that
departs on the first plans flies while they are still being replaced. In 20-UAV runs at x1,
3 of 5 came within 1-5 m of each other within 20 s of leaving a 40 m grid, with up to 10
replans per UAV in that time.

While every member hovers the swarm is safe where it is (the starts are d_s apart), and
waiting costs nothing but time. So in a *departure epoch* (every member of the announcement
airborne and hovering) a hovering UAV:

* plans only once its higher-priority prefix has *settled*: every higher member has committed
  in this epoch and no two of those commits come within d_s of each other. No member of a
  settled prefix has a reason to replan (a replan needs a conflicting higher-priority commit),
  so it is a fixed point of prioritised planning, and a plan made against it joins it. Rank 0
  plans at once, rank k after ranks < k: one plan each, with the CPU to itself, as the
  centralised planner would;
* may wait at its start for the higher ones to pass (``plan_own``'s ``may_wait``) instead of
  detouring round them, and leaves when its plan says (``depart_s``);
* uploads only while its own commit still joins the settled prefix; released after its plan's
  departure it plans again from where it hovers (the old schedule is behind it).

A hold has a deadline (``HOLD_MAX_S`` past the plan clock's start): then the UAV leaves on
what it has, as before the departure rule, so that no fault keeps a swarm hovering; a commit
whose departure is behind it by then is planned again from the hover first
(:func:`hold_decision`).

Pure: the runtime passes the commits in.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from typing import Literal

from agent.protocol.horizon import HOVER_SPEED_M_S
from agent.protocol.round import commit_trajectory
from agent.swarm.messages import EpochAnnounce, PlanCommit
from planners.fleet import DEPARTURE_HOLD_S
from planners.safety import min_separation

__all__ = ["HOLD_MAX_S", "Hold", "hold_decision", "is_departure_epoch", "settled"]

Hold = Literal["go", "hold", "late"]

HOLD_MAX_S = DEPARTURE_HOLD_S
"""Longest hold past the plan clock's start [s, wall]: then a UAV leaves on what it has
(``planners.fleet.DEPARTURE_HOLD_S``, which ``swarmplan plan`` assumes too)."""


def is_departure_epoch(announce: EpochAnnounce) -> bool:
    """Whether every member of ``announce`` is airborne and hovering in its snapshot."""
    return bool(announce.snapshot) and all(
        s.airborne and math.hypot(*s.velocity_enu[:2]) <= HOVER_SPEED_M_S
        for s in announce.snapshot
    )


def hold_decision(settle: bool, joins_settled: bool, behind_s: float, late_s: float) -> Hold:
    """Whether a UAV not yet sent on its way uploads its commit now.

    Args:
        settle: the hold's settled-prefix rule applies (a departure, within its deadline).
        joins_settled: the own commit joins the settled prefix.
        behind_s: how far the plan clock is past the commit's departure less the spin-up
            (negative: the departure is still ahead) [s, plan clock].
        late_s: how far behind a hovering vehicle may still fly it [s, plan clock].

    Returns:
        "hold" while (``settle``) the commit does not join the settled prefix or its
        departure is ahead; "late" when its schedule is behind the vehicle (plan again from
        the hover), with or without ``settle``: a plan made 60 s earlier, flown as it was past
        the deadline, put nine UAVs 370-420 m behind their plans; else "go".
    """
    if settle and not joins_settled:
        return "hold"
    if behind_s < 0.0:
        return "hold"
    return "late" if behind_s > late_s else "go"


def settled(chain: Sequence[PlanCommit | None], safe_distance_m: float) -> bool:
    """Whether every commit of ``chain`` (in priority order, None for a member that has not
    committed) is there and no two of them come within ``safe_distance_m``."""
    if any(c is None for c in chain):
        return False
    got = [c for c in chain if c is not None]
    return not any(_conflict(got[j], got[i], safe_distance_m)
                   for j in range(1, len(got)) for i in range(j))


@functools.lru_cache(maxsize=8192)
def _conflict(a: PlanCommit, b: PlanCommit, safe_distance_m: float) -> bool:
    """Whether two commits of a departure come within d_s at any time, their waits at the
    starts included (cached: every commit of a 20-UAV prefix is judged against 19 others, again
    and again).

    A commit made in flight says nothing true about the time before its departure (the UAV
    flew its previous plan, judged when that was committed), and that time is past when it
    arrives: both are judged from the later such departure only. Judged from the start, the
    hover at its first waypoint that the commit implies met the peers that had flown past that
    point, and the UAVs below held their departure for a minute.
    """
    ta, tb = commit_trajectory(a), commit_trajectory(b)
    from_s = max((c.depart_s for c in (a, b) if c.in_flight), default=-math.inf)
    if math.isfinite(from_s):
        ta, tb = ta.clip_from(from_s), tb.clip_from(from_s)
    d_m, _ = min_separation(ta, tb)
    return d_m < safe_distance_m
