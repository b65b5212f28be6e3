"""One agent's prioritised planning within one epoch: a pure record of the round's commits.

Prioritised planning (Cap et al., asynchronous decentralised prioritised planning)
==================================================================================
Priority is the members' order (rank 0 highest). Each agent plans at once after adopting,
against the latest committed trajectory of every higher-priority member for this epoch (and
the ghosts the agent keeps itself), and commits it with revision 0, 1, ... When a
higher-priority member commits a new revision that conflicts with the agent's own committed
trajectory (the agent supplies the check, e.g. separation below d_s), the agent must replan
(``Replan``); several such commits arriving before it replans are folded into one replan, and a
conflicting one that arrives while it plans leaves ``needs_plan`` set after its commit.
Lower-priority commits never make it replan.

Termination: the rank-0 agent depends on no one in the epoch, so it commits exactly once. By
induction, once the agents of rank < k have made their last commit, the rank-k agent replans
at most once more and then never again. Agent k replans at most once per commit of a
higher-priority agent: R_k <= sum_{j<k} (R_j + 1), i.e. at most 2**k - 1 times, finite; in
practice far fewer, since only conflicting commits count and replans are folded.

In flight, a plan also keeps clear of what the lower-priority members are flying *now*, up to a
reaction horizon (``agent.protocol.horizon``; the runtime supplies those obstacles). That reads
lower-priority commits made before the plan started, as a snapshot; it never makes anyone
replan, so the trigger relation above (higher -> lower only) and with it the bound are
unchanged, and no plan depends on a commit that depends on it.
"""

from __future__ import annotations

from collections.abc import Callable

from agent.protocol.actions import Drop, Replan
from agent.swarm.messages import (
    EpochAnnounce,
    PlanCommit,
    RejectReason,
    Vec3,
    timing_fields,
    waypoints_of,
)
from planners.scene import Timing, Trajectory

__all__ = ["PlanningRound", "always_conflicts"]


def always_conflicts(own: PlanCommit, other: PlanCommit) -> bool:
    return True


class PlanningRound:
    """One agent's prioritised planning within one epoch (see the module docs)."""

    def __init__(
        self,
        announce: EpochAnnounce,
        me: str,
        conflicts: Callable[[PlanCommit, PlanCommit], bool] = always_conflicts,
    ) -> None:
        self.epoch = announce.epoch
        self.members = announce.members
        self.me = me
        self.rank = announce.members.index(me)
        self.higher = announce.members[: self.rank]
        self._conflicts = conflicts
        self._commits: dict[str, PlanCommit] = {}
        self._own: PlanCommit | None = None
        self._dirty = True
        self._planned_against: dict[str, int] = {}
        self.replans = 0
        """Plans committed after the first one, in this epoch."""

    @property
    def own(self) -> PlanCommit | None:
        return self._own

    @property
    def needs_plan(self) -> bool:
        """Not planned yet, or a conflicting higher-priority commit arrived since."""
        return self._dirty

    def constraints(self) -> tuple[PlanCommit, ...]:
        """Latest commits of the higher-priority members, in priority order.

        Call it when starting to plan: commits arriving after it are checked against the plan
        when it is committed.
        """
        out = tuple(self._commits[u] for u in self.higher if u in self._commits)
        self._planned_against = {c.uav: c.revision for c in out}
        return out

    def commits(self) -> dict[str, PlanCommit]:
        """Latest commit of every member seen so far (own included)."""
        return dict(self._commits)

    def commit(
        self,
        channel: str,
        waypoints_enu: tuple[Vec3, ...],
        speed_m_s: float,
        depart_s: float,
        timing: Timing | None = None,
    ) -> PlanCommit:
        """Record the own plan (made against ``constraints()``); the message to publish.

        Afterwards ``needs_plan`` is true again if a conflicting higher-priority commit arrived
        while planning (folded: no separate Replan is emitted for it).
        """
        revision = 0 if self._own is None else self._own.revision + 1
        if self._own is not None:
            self.replans += 1
        own = PlanCommit(
            self.epoch, self.me, revision, self.rank, channel, waypoints_enu, speed_m_s, depart_s,
            **timing_fields(timing),
        )
        self._own = own
        self._commits[self.me] = own
        # Commits that arrived while planning: still dirty if one of them conflicts.
        self._dirty = any(
            self._commits[u].revision > self._planned_against.get(u, -1)
            and self._conflicts(own, self._commits[u])
            for u in self.higher
            if u in self._commits
        )
        return own

    def commit_trajectory(self, channel: str, trajectory: Trajectory) -> PlanCommit:
        """``commit`` for a planners Trajectory (times on this epoch's plan clock)."""
        return self.commit(
            channel, waypoints_of(trajectory), trajectory.speed_m_s, trajectory.depart_s,
            trajectory.timing,
        )

    def on_commit(self, commit: PlanCommit) -> list[Drop | Replan]:
        """A peer's commit for this epoch."""
        if commit.uav == self.me:
            return [Drop(RejectReason.SENDER_MISMATCH, "a commit under this agent's own id")]
        if commit.uav not in self.members:
            return [Drop(RejectReason.NOT_MEMBER, f"{commit.uav} not in epoch {self.epoch}")]
        if commit.priority != self.members.index(commit.uav):
            return [Drop(RejectReason.OUT_OF_RANGE, f"{commit.uav}: wrong priority")]
        known = self._commits.get(commit.uav)
        if known is not None and commit.revision <= known.revision:
            return [Drop(RejectReason.STALE_EPOCH, f"{commit.uav}: old revision")]
        self._commits[commit.uav] = commit
        if commit.uav not in self.higher or self._dirty or self._own is None:
            return []
        if not self._conflicts(self._own, commit):
            return []
        self._dirty = True
        return [Replan(self.epoch, commit.uav)]
