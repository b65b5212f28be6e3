"""What the other UAVs fly, on the current epoch's plan clock: the obstacles of the own plans.

Ghosts: a lost member's last commit stays an obstacle for every later plan (including its hold
at the target afterwards: its autopilot may still be flying it), until it is back as a member of
an epoch this agent adopted (a rejoined UAV keeps flying that plan until then). The same holds
for a live UAV that is not a member of this agent's epoch (after a freeze the Zenoh mesh can stay
partial: it plans in another epoch, without this epoch's members): its latest commit is an
obstacle for all time, and a new commit of it that crosses the own plan makes this agent replan
(one-way: it does not see this epoch's commits as constraints).

Reaction horizon (:mod:`agent.protocol.horizon`): a plan also keeps d_s from what every
lower-priority member is flying now (its latest commit, and while that is young the one before),
up to ``now + H`` on the plan clock, H = ``agent.reaction_horizon_s`` x speedup + the in-flight
lead: that long a lower-priority member may need to react to this plan (commit wait, its replan,
the upload, the lead). Commits on the plan clock of an epoch this agent never adopted (it was
frozen or cut off then) are placed in time from the member's latest State, and so are the
lower-priority flights of peers seen moving (a vehicle lagging its schedule flies the same path
later).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from agent.mission.config import Mission
from agent.protocol.departure import HOLD_MAX_S
from agent.protocol.epoch import PlanningRound
from agent.protocol.horizon import (
    HOVER_SPEED_M_S,
    align_shift,
    commits_conflict,
    horizon_mission_s,
    hovering_off_plan,
    lasting_commits,
    reaction_obstacles,
)
from agent.protocol.round import RoundDecision, commit_trajectory
from agent.runtime.clock import PlanClocks
from agent.runtime.link import SwarmLink
from agent.runtime.peers import Peer
from agent.swarm.messages import PlanCommit, Status
from planners.safety import min_separation
from planners.scene import Trajectory

__all__ = ["LEAD_S", "Traffic"]

LEAD_S = 1.5
"""An in-flight mission's first item is where the plan will be this long after departure [s]."""
_HOVER_STATE_AGE_S = 3.0
"""A lower peer's State this old still holds it where it hovers (``hovering_off_plan``): a
busy agent's loop stalls 1.3-1.8 s when an epoch starts (20 UAVs at x1), and a hovering UAV
whose last State was 1 s old was left out, and flown through at 1.0 m [s, protocol clock]."""


class Traffic:
    """The peers' commits, ghosts and States (held by the link) as trajectories."""

    def __init__(self, uav: str, mission: Mission, link: SwarmLink, clocks: PlanClocks) -> None:
        self.me = uav
        self.mission = mission
        self.link = link
        self.clocks = clocks

    def replan_distance_m(self) -> float:
        """Closer than this to the own plan makes it replan: d_s + half the planning margin.

        Plans keep d_s plus ``separation_margin_m``, which the vehicles' tracking error on
        the way (accelerating from a hover, cutting corners) uses up. Judged at d_s only, a
        higher plan that came to 21.5 m of this one's was left alone, and the two flew 18.5 m
        apart at speedup 1; half the margin keeps the replan rule (one per higher commit).
        """
        return self.mission.scene.safe_distance_m + 0.5 * self.mission.planner.separation_margin_m

    def conflicts(self, own: PlanCommit, other: PlanCommit) -> bool:
        """A higher-priority commit that eats half the planning margin forces a replan (the
        epoch machine's rule)."""
        return commits_conflict(own, other, self.replan_distance_m())

    # ------------------------------------------------------------------ placing commits

    def commit_shift(self, c: PlanCommit) -> float:
        """Shift of a commit's times onto the current plan clock [mission s].

        Exact for epochs this agent adopted; otherwise from where the UAV's latest State put
        it on that plan (:func:`agent.protocol.horizon.align_shift`), or 0 without one.
        """
        cur = self.link.machine.current
        if cur is None or c.epoch == cur.epoch:
            return 0.0
        shift = self.clocks.shift_to_current(c.epoch)
        if shift is not None:
            return shift
        peer = self.link.peers.get(c.uav)
        if peer is None:
            return 0.0
        return align_shift(commit_trajectory(c), peer.state.position_enu,
                           self.clocks.plan_s(peer.received_s))

    def flight_shift(self, c: PlanCommit) -> float:
        """Like ``commit_shift``, but for a peer seen moving, from where its latest State puts
        it on the commit: a vehicle that lags its schedule (late upload, slow start) flies the
        same path later than the commit says, and that is what it will fly until it reacts."""
        peer, cur = self.link.peers.get(c.uav), self.link.machine.current
        if peer is None or cur is None or not peer.state.vehicle_link_up \
                or not _moving(peer) or self.clocks.proto_now() - peer.received_s > 1.0:
            return self.commit_shift(c)
        return self._seen_shift(c, peer)

    def _seen_shift(self, c: PlanCommit, peer: Peer) -> float:
        """``commit_shift`` plus the shift that puts the commit where ``peer``'s State saw the
        UAV when it arrived."""
        base = self.commit_shift(c)
        return base + align_shift(commit_trajectory(c, base), peer.state.position_enu,
                                  self.clocks.plan_s(peer.received_s))

    # ------------------------------------------------------------------ obstacles

    def lasting(self, rnd: PlanningRound) -> list[Trajectory]:
        """Higher-priority commits, and the latest commit of every non-member: a ghost, or a
        live UAV in another epoch (a partial mesh after a freeze: it does not plan around
        this epoch's members, so they keep clear of it for all time)."""
        current = {c.uav: c for c in rnd.constraints()}
        out = [commit_trajectory(c, self.ghost_shift(c) if c.uav not in rnd.members
                                 else self.commit_shift(c))
               for c in lasting_commits(rnd.members, self.me, current, self.link.last_commit)]
        return out + self.lost_hovering(rnd.members)

    def ghost_shift(self, c: PlanCommit) -> float:
        """Like ``commit_shift``, but for a lost peer last seen moving, from where that last
        State put it on its commit: its vehicle flies on from there, as late or early as it
        was. On the commit's own schedule a ghost ran 30 m ahead of a vehicle released 3 s
        late, and a survivor that crossed behind the ghost passed 10.9 m in front of the
        vehicle (partition flight, d_s 20 m)."""
        # a peer back in the mesh but not a member yet has fresh States
        peer = self.link.peers.get(c.uav) or self.link.lost_peers.get(c.uav)
        if peer is None or not _moving(peer):
            return self.commit_shift(c)
        return self._seen_shift(c, peer)

    def lost_hovering(self, members: Sequence[str]) -> list[Trajectory]:
        """Lost peers that hovered when last seen (not arrived), held there for all time.

        A vehicle held by its agent (the departure hold, a conflict hold) waits where it is
        once the agent is gone: uav7, killed in its departure hold, hovered at its start while
        its ghost (its commit) left on schedule, and uav8 flew past the hovering vehicle at
        11.6 m (20 UAVs, x1, d_s 20 m). Such a ghost is both its commit and this hover."""
        out = []
        for uav, peer in self.link.lost_peers.items():
            if uav in members or uav == self.me or peer.state.status is Status.ARRIVED \
                    or _moving(peer):
                continue
            here = np.array([peer.state.position_enu] * 2, dtype=np.float64)
            out.append(Trajectory(uav, here, speed_m_s=1.0))
        return out

    def obstacles(self, rnd: PlanningRound, from_s: float) -> list[Trajectory]:
        """Higher-priority commits of this epoch (or their latest older one) and the ghosts,
        from ``from_s`` on (the own departure) on the current plan clock."""
        return [t.clip_from(from_s) for t in self.lasting(rnd)]

    def reaction_set(self, rnd: PlanningRound, from_s: float, decision: RoundDecision | None,
                     departure_epoch: bool) -> list[Trajectory]:
        """What the lower-priority members fly while they react to a plan started now, as
        obstacles from ``from_s`` up to now + the reaction horizon (module docs)."""
        a = self.mission.agent
        if a.reaction_horizon_s <= 0.0:
            return []  # turned off: prioritised planning as before
        horizon_s = horizon_mission_s(a.reaction_horizon_s, self.clocks.speedup, LEAD_S)
        now = self.clocks.proto_now()
        lower = rnd.members[rnd.rank + 1:]
        flights = [(c, self.flight_shift(c)) for uav in lower
                   for c in self.link.commit_log.flying(uav, now, a.reaction_horizon_s)]
        until_s = max(self.clocks.plan_now(), 0.0) + horizon_s
        return reaction_obstacles(flights, from_s, until_s) + self.hovering_off_plan(lower) \
            + self.still_at_start(rnd, from_s, decision, departure_epoch)

    def still_at_start(self, rnd: PlanningRound, from_s: float, decision: RoundDecision | None,
                       departure_epoch: bool) -> list[Trajectory]:
        """In a departure epoch, the lower-priority members that have not planned yet, held at
        their starts until the hold's deadline: they leave only after this UAV has committed
        (:mod:`agent.protocol.departure`), so a plan that passes a start would pass them
        hovering."""
        if not departure_epoch or decision is None or decision.epoch != rnd.epoch:
            return []
        commits = rnd.commits()
        until_s = max(self.clocks.plan_now(), 0.0) + HOLD_MAX_S * self.clocks.speedup
        alt = self.mission.scene.cruise_altitude_m
        return [Trajectory(uav, np.array([[*decision.positions[uav], alt]] * 2), speed_m_s=1.0,
                           depart_s=from_s, until_s=until_s)
                for uav in rnd.members[rnd.rank + 1:] if uav not in commits]

    def hovering_off_plan(self, uavs: Sequence[str]) -> list[Trajectory]:
        """Those of ``uavs`` that hover away from their latest commit, held where they are
        (:func:`agent.protocol.horizon.hovering_off_plan`); only in flight and from fresh
        States."""
        now_s, plan_now = self.clocks.proto_now(), self.clocks.plan_now()
        if plan_now < 0.0:
            return []  # before the epoch's departure everybody hovers at its plan's start
        out = []
        for uav in uavs:
            peer, commit = self.link.peers.get(uav), self.link.last_commit.get(uav)
            speed_m_s = math.hypot(*peer.state.velocity_enu[:2]) if peer is not None else 0.0
            if peer is None or commit is None or now_s - peer.received_s > _HOVER_STATE_AGE_S \
                    or not peer.state.vehicle_link_up or speed_m_s > HOVER_SPEED_M_S:
                continue  # (moving: it flies; this runs for every State of a lower peer)
            expected = [float(x) for x in commit_trajectory(
                commit, self.commit_shift(commit)).position_at(plan_now)]
            held = hovering_off_plan(uav, expected, peer.state.position_enu, speed_m_s,
                                     self.mission.agent.deviation_margin_m, plan_now)
            if held is not None:
                out.append(held)
        return out

    # ------------------------------------------------------------------ replan triggers

    def hovers_across(self, uav: str, own: Trajectory) -> bool:
        """Whether lower-priority ``uav`` hovers off its plan near the own remaining plan
        (within the replan distance)."""
        held = self.hovering_off_plan([uav])
        if not held:
            return False
        from_s = max(self.clocks.plan_now(), own.depart_s)
        d_m, _ = min_separation(own.clip_from(from_s), held[0])
        return d_m < self.replan_distance_m()

    def non_member_crosses(self, commit: PlanCommit, own: Trajectory) -> bool:
        """Whether a non-member's new commit comes within d_s of the own plan (it will not
        replan around this UAV, so this UAV must replan around it)."""
        theirs = commit_trajectory(commit, self.commit_shift(commit))
        from_s = max(self.clocks.plan_now(), own.depart_s)
        d_m, _ = min_separation(own.clip_from(from_s), theirs.clip_from(from_s))
        return d_m < self.mission.scene.safe_distance_m


def _moving(peer: Peer) -> bool:
    """Whether the peer's State says it flies (faster than a hover)."""
    return math.hypot(*peer.state.velocity_enu[:2]) > HOVER_SPEED_M_S
