"""The reaction horizon: what lower-priority members fly while they react to a new plan.

Prioritised planning makes a UAV of rank k plan against the commits of ranks < k only. That is
safe when every plan takes effect at the same instant, but in flight it does not: a lower-priority
member needs a few seconds (its higher-priority commits, its own replan, the upload, the in-flight
lead) before its new plan moves the vehicle, and all that time it flies what it committed
before. A higher-priority replan that ignores this can cut into it (issue 4: a thawed rank-0
agent replanned from where it was and flew 19.3 m from uav2, d_s 20 m).

So a planner also treats each lower-priority member's *current flight* as an obstacle, limited in
time (``Trajectory.until_s``) to ``now + H``, the reaction horizon: after H the member flies a
plan that was made against this one (or that does not conflict with it: the epoch machine makes it
replan otherwise). What a member may be flying now (:meth:`CommitLog.flying`): its latest commit,
and - while that one is younger than H - the commit before it from an older epoch (the member
may not have uploaded the new one yet).

Everything here is pure (no clock, no I/O): the runtime passes its protocol time, the plan-clock
shifts and the peers' latest States in.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from agent.protocol.round import commit_trajectory
from agent.swarm.messages import PlanCommit
from planners.geometry import point_segment_distance
from planners.safety import min_separation
from planners.scene import Trajectory

__all__ = [
    "HOVER_SPEED_M_S",
    "CommitLog",
    "align_shift",
    "close_at_departure",
    "commits_conflict",
    "escape_deadline",
    "escape_obstacles",
    "horizon_mission_s",
    "hovering_off_plan",
    "lasting_commits",
    "plan_conflicts",
    "reaction_obstacles",
]


@dataclass
class CommitLog:
    """Per UAV, its latest commit of each recent epoch and when that epoch's first one arrived."""

    keep_epochs: int = 4
    """Epochs remembered per UAV (older ones are forgotten)."""
    _latest: dict[str, dict[int, PlanCommit]] = field(default_factory=dict)
    _first_seen_s: dict[tuple[str, int], float] = field(default_factory=dict)

    def record(self, commit: PlanCommit, seen_s: float) -> None:
        """Remember ``commit`` (received at protocol time ``seen_s``) if it is the newest."""
        per = self._latest.setdefault(commit.uav, {})
        known = per.get(commit.epoch)
        if known is not None and known.revision >= commit.revision:
            return
        per[commit.epoch] = commit
        self._first_seen_s.setdefault((commit.uav, commit.epoch), seen_s)
        for old in sorted(per)[: -self.keep_epochs]:
            del per[old]
            self._first_seen_s.pop((commit.uav, old), None)

    def flying(self, uav: str, now_s: float, horizon_s: float) -> tuple[PlanCommit, ...]:
        """The commits ``uav`` may be flying at protocol time ``now_s`` (oldest first).

        Its latest commit; and the latest one of the epoch before, while the newest epoch's
        first commit is younger than ``horizon_s`` (the member may still be flying the old one).
        """
        per = self._latest.get(uav, {})
        if not per:
            return ()
        epochs = sorted(per)
        newest = per[epochs[-1]]
        young = now_s - self._first_seen_s[(uav, epochs[-1])] < horizon_s
        if len(epochs) >= 2 and young:
            return (per[epochs[-2]], newest)
        return (newest,)


def lasting_commits(
    members: Sequence[str],
    me: str,
    round_commits: Mapping[str, PlanCommit],
    latest: Mapping[str, PlanCommit],
) -> list[PlanCommit]:
    """The commits a member plans against for all time (not only up to a horizon).

    Every higher-priority member's commit of this round (its latest older one until it
    commits; its newest if that is from a later epoch: it moved on without this UAV), and every
    non-member's latest commit: a ghost (lost, its autopilot may fly on) or a live UAV in another
    epoch (a partial mesh), neither of which plans around this epoch's members.

    Args:
        members: the epoch's members in priority order; ``me`` among them.
        round_commits: this round's latest commit per higher-priority member.
        latest: the latest commit heard from every UAV (any epoch).
    """
    higher = members[: list(members).index(me)]
    out = []
    for uav in higher:
        c = round_commits.get(uav) or latest.get(uav)
        newest = latest.get(uav)
        if c is not None and newest is not None and newest.epoch > c.epoch:
            c = newest
        if c is not None:
            out.append(c)
    out += [c for uav, c in latest.items() if uav not in members and uav != me]
    return out


def horizon_mission_s(reaction_horizon_s: float, speedup: float, lead_s: float) -> float:
    """The reaction horizon on the plan clock [mission s].

    ``reaction_horizon_s`` covers the wall-clock steps (commit wait, planning, upload) and is
    ``speedup`` times longer in mission seconds; the in-flight lead is already in mission
    seconds (a new mission's first item lies ``lead_s`` ahead on the plan).
    """
    return reaction_horizon_s * speedup + lead_s


def align_shift(trajectory: Trajectory, position_enu: Sequence[float], at_s: float) -> float:
    """The time shift that puts ``trajectory`` where a UAV was seen at plan time ``at_s``.

    For a commit on an epoch's plan clock this agent never adopted (it was frozen or
    partitioned then): the point of the polyline nearest the reported position (horizontal) is
    where the UAV is on its plan, and the shift moves that point's time to ``at_s``. A UAV
    within its deviation margin of the plan is placed to within that margin.
    """
    points, times = trajectory.timed()
    xy = points[:, :2]
    p = np.asarray(position_enu[:2], dtype=np.float64)
    a, b = xy[:-1], xy[1:]
    d = point_segment_distance(p, a, b)
    i = int(np.argmin(d))
    seg = b[i] - a[i]
    seg_len = float(np.hypot(seg[0], seg[1]))
    frac = 0.0 if seg_len < 1e-9 else float(np.clip(np.dot(p - a[i], seg) / seg_len**2, 0, 1))
    tau = float(times[i] + frac * (times[i + 1] - times[i]))
    return at_s - tau


def reaction_obstacles(
    flights: Iterable[tuple[PlanCommit, float]], from_s: float, until_s: float
) -> list[Trajectory]:
    """Lower-priority flights as obstacles from ``from_s`` up to ``until_s`` (plan clock).

    A flight that ends by ``until_s`` holds at its target from then on, and stays an obstacle
    for all time: a UAV parked at its slot has nowhere to react to, and a higher-priority final
    approach that counted on it moving flew 11.4 m past it (d_s 20 m). Slots are at least 1.5 d_s
    apart (``planners.fleet.SLOT_SPACING_FACTOR``), so every slot keeps an approach clear of them.

    Args:
        flights: (commit, shift onto the current plan clock [s]) pairs.
        from_s: when the own plan's separation check starts (see ``Trajectory.clip_from``).
        until_s: now + the reaction horizon [s]; a moving flight gone by ``from_s`` is left out.
    """
    out = []
    for commit, shift in flights:
        traj = commit_trajectory(commit, shift)
        parked = traj.arrive_s <= until_s
        if not parked and not until_s > from_s:
            continue
        limited = dataclasses.replace(traj, until_s=math.inf if parked else until_s)
        out.append(limited.clip_from(from_s))
    return out


HOVER_SPEED_M_S = 1.0
"""A UAV slower than this hovers (``hovering_off_plan``) [m/s]."""


def hovering_off_plan(
    uav: str,
    expected_enu: Sequence[float],
    seen_enu: Sequence[float],
    speed_m_s: float,
    margin_m: float,
    at_s: float,
) -> Trajectory | None:
    """A member that hovers away from where its commit puts it now, as an obstacle held there
    for all time from ``at_s``; None while it flies its commit (or moves at all).

    Its commit is then not what it flies: its upload was refused or failed, or every plan it
    made since was refused, and it waits where it is. Its peers plan around the commit and
    may fly through the UAV itself (seen: 0.02 m, 20 UAVs at x1, a lower-priority UAV whose
    uploads the gate refused for 30 s while a higher one crossed its start). A hovering UAV
    does not react, so it is not limited to the reaction horizon.

    Args:
        expected_enu: where its latest commit says it is now [m].
        seen_enu: where its latest State says it is [m].
        speed_m_s: its horizontal speed from that State [m/s].
        margin_m: how far off its commit counts (``agent.deviation_margin_m``) [m].
        at_s: now, on the plan clock [s].
    """
    if speed_m_s > HOVER_SPEED_M_S or math.dist(expected_enu[:2], seen_enu[:2]) <= margin_m:
        return None
    here = [float(seen_enu[0]), float(seen_enu[1]), float(expected_enu[2])]
    return Trajectory(uav, np.array([here, here]), speed_m_s=1.0, depart_s=at_s)


def close_at_departure(
    obstacles: Sequence[Trajectory], start_enu: Sequence[float], depart_s: float, limit_m: float
) -> list[str]:
    """Ids of the obstacles nearer than ``limit_m`` to ``start_enu`` at ``depart_s``.

    No plan from that start can keep them at d_s: a lower-priority UAV already that close is
    not planned around (the swarm would freeze) but left to react, as before the horizon.
    """
    start = np.asarray(start_enu, dtype=np.float64)
    out = []
    for o in obstacles:
        if depart_s <= o.until_s and math.dist(o.position_at(depart_s), start) < limit_m:
            out.append(o.uav_id)
    return out


def escape_obstacles(
    obstacles: Sequence[Trajectory], too_close: Iterable[str], open_s: float
) -> list[Trajectory]:
    """The obstacles for an escape plan: those in ``too_close`` only from ``open_s`` on.

    A UAV already within d_s of a higher-priority plan or a ghost at its departure has no
    legal plan, and flying on (its old plan) keeps converging. The escape plan must keep d_s
    from them from ``open_s`` (a few seconds after departure) on, and from where they will be
    then even before (``Trajectory.clip_from`` holds them there), so it turns away from their path
    at once; until ``open_s`` the distance is what it is.
    """
    ids = set(too_close)
    return [o.clip_from(open_s) if o.uav_id in ids else o for o in obstacles]


def escape_deadline(
    kept: Mapping[str, float], too_close: Iterable[str], depart_s: float, fresh_s: float
) -> float:
    """When an escape from ``too_close`` must have opened d_s (its ``open_s``): the deadline an
    earlier escape from any of them set in this epoch while it is still ahead of the
    departure, else the fresh one (``fresh_s``, a window after the departure).

    Each replan used to start a fresh window, so the deadline only moved away: uav17, replanning
    every second, escaped uav16 for 10 s at 4-10 m beside it (3.80 m, 20 UAVs at x1).
    """
    ahead = [kept[u] for u in too_close if u in kept and depart_s < kept[u] < fresh_s]
    return min(ahead, default=fresh_s)


def commits_conflict(own: PlanCommit, other: PlanCommit, safe_distance_m: float) -> bool:
    """Whether two commits of one epoch come within d_s, from the later departure on.

    Before its departure a UAV flies its previous plan; it does not sit at this one's start.
    Compared over all time, a peer that had passed that start earlier was a phantom conflict
    (a needless replan, once after arrival, that flew a UAV 18 m from another).
    """
    return plan_conflicts(commit_trajectory(own), other, safe_distance_m)


def plan_conflicts(own: Trajectory, other: PlanCommit, safe_distance_m: float) -> bool:
    """:func:`commits_conflict` for a plan not committed yet."""
    t0_s = max(own.depart_s, other.depart_s)
    d_m, _ = min_separation(own.clip_from(t0_s), commit_trajectory(other).clip_from(t0_s))
    return d_m < safe_distance_m
