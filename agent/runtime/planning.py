"""The own plan of one round: where it starts, what it is planned against, and its commit.

Each plan runs :func:`planners.planning.plan_own` in a worker thread against the obstacles of
:class:`agent.runtime.traffic.Traffic`: the higher-priority commits and the ghosts, and the
lower-priority flights of the reaction horizon. A lower-priority UAV already too close at
departure is left out (event ``horizon_relaxed``), and when the whole set makes planning
infeasible the plan is made without it (same event), so the swarm never freezes. A UAV already
within d_s of a higher-priority plan or a non-member at departure (no legal plan exists; its old
one keeps converging) makes an escape plan instead: d_s from them only from
``_ESCAPE_SEPARATIONS`` d_s of flight on (or by the deadline an earlier escape from them set in
this epoch, while that is ahead and feasible: replans do not postpone it), and away from where
they will be then (event ``escape``; the safety gate checks the same).

Termination with the horizon. What makes an agent replan is a conflicting commit of a
*higher*-priority member of the epoch (or its own deviation); lower-priority commits never
trigger a replan, they are only read, as a snapshot, when a plan starts. So the bound of
:mod:`agent.protocol.epoch` (rank 0 commits once per trigger, R_k <= sum_{j<k} (R_j + 1)) still
holds, and the dependency order stays acyclic in time.
"""

from __future__ import annotations

import asyncio
import collections
import dataclasses
import logging
import math
import time

import numpy as np

from agent.mission.config import Mission
from agent.protocol.epoch import PlanningRound
from agent.protocol.horizon import (
    close_at_departure,
    escape_deadline,
    escape_obstacles,
    plan_conflicts,
)
from agent.protocol.round import RoundDecision, channel_constraint, own_task
from agent.runtime.clock import PlanClocks
from agent.runtime.events import EventLog
from agent.runtime.hold import DepartureHold
from agent.runtime.link import SwarmLink
from agent.runtime.ownship import Ownship
from agent.runtime.traffic import Traffic
from planners.fleet import uav_seed
from planners.planning import plan_own
from planners.scene import Trajectory

__all__ = ["ARRIVED_M", "OwnPlanner", "ReplanSignal"]

log = logging.getLogger("agent.runtime.planning")

ARRIVED_M = 5.0
"""Within this of its target a UAV is there [m]."""
_REFUSED_RETRY_S = 0.5
"""Pause before planning again when the own telemetry cannot be trusted [s, wall]."""
_REPLAN_AHEAD_S = 0.3
"""A replan in flight starts where the vehicle will be this long from now [s, wall], or, after
slow plans, ``_AHEAD_PER_PLAN`` times the slowest of the last few (up to ``_REPLAN_AHEAD_MAX_S``):
a plan that takes longer than its lead starts behind the vehicle, which has flown on along its
old path; where the new path bends away from it the vehicle is then off its schedule at once,
and replans again (245 deviation replans in one 20-UAV run on 2 cores, plans of 1.5-6 s)."""
_AHEAD_PER_PLAN = 1.5
_REPLAN_AHEAD_MAX_S = 3.0
_PLAN_TIMES_KEPT = 3
_ESCAPE_SEPARATIONS = 2.0
"""An escape plan must be d_s clear of what it escapes after flying this many d_s [1]."""


class ReplanSignal:
    """Whether the own plan must be made again now (and why), and the wake-up of the round's
    loop.

    Causes (the ``cause`` of the ``plan`` event; ``conflict`` and ``first`` come from the
    round itself): ``deviation`` (off the plan's clock or path), ``link_back`` (the vehicle
    link returned), ``refused`` (the safety gate refused the upload), ``upload_failed``,
    ``discarded`` (a newer higher commit crossed the plan before its commit), ``margin`` (one
    ate into the margin while planning), ``late`` (released from the departure hold behind
    schedule), ``peer_off_plan`` (a lower UAV hovers across the plan), ``non_member`` (a UAV of
    another epoch committed across it), ``untrusted`` (the own telemetry was stale: retried).
    """

    def __init__(self) -> None:
        self.forced = False
        """Plan again at the next chance, whatever the round says."""
        self.cause = ""
        """Why (the first cause since the last plan started)."""
        self.conflict_with = ""
        """The higher-priority member whose commit last conflicted with the own plan."""
        self.changed = asyncio.Event()
        """Set by whatever may change what the round's loop does next."""

    def force(self, cause: str, *, wake: bool = True) -> None:
        """Plan again now (``wake``), not at the next unrelated message, because of ``cause``."""
        if not self.forced:
            self.cause = cause
        self.forced = True
        if wake:
            self.changed.set()

    def taken(self) -> str:
        """A plan starts: the cause it answers; the signal is cleared."""
        cause, self.forced, self.cause = self.cause, False, ""
        return cause

    def clear(self) -> None:
        """A new epoch: nothing forced any more."""
        self.forced, self.cause = False, ""

    def wake(self) -> None:
        self.changed.set()


@dataclasses.dataclass
class _Against:
    """What the own latest revision was planned against, for the safety gate."""

    epoch: int
    revision: int
    reaction: tuple[Trajectory, ...] = ()
    """The lower-priority flights of the reaction horizon."""
    parked: tuple[Trajectory, ...] = ()
    """Lower-priority UAVs parked at their slots that the plan went around."""
    escaped: tuple[str, ...] = ()
    """UAVs an escape plan opens the distance to (see ``escape_obstacles``)."""
    open_s: float = math.inf
    """When the escape must have opened d_s [plan s]."""


class OwnPlanner:
    """Plans, commits and remembers the own trajectory of the current epoch."""

    def __init__(self, uav: str, mission: Mission, link: SwarmLink, clocks: PlanClocks,
                 ownship: Ownship, traffic: Traffic, hold: DepartureHold, events: EventLog,
                 replan: ReplanSignal) -> None:
        self.me = uav
        self.mission = mission
        self.link = link
        self.clocks = clocks
        self.ownship = ownship
        self.traffic = traffic
        self.hold = hold
        self.events = events
        self.replan = replan
        self.arrived = False
        """At the target of the latest plan (set by the flight watch, cleared by an upload)."""
        self.discarded = False
        """The latest plan was discarded before its commit (``plan_once``): replan first."""
        self._own: tuple[Trajectory, int] | None = None
        """This UAV's latest plan and the epoch whose plan clock it is on."""
        self._against: _Against | None = None
        self._escape_deadlines: dict[str, float] = {}
        """Per escaped UAV, when this epoch's escape from it must have opened d_s [plan s]."""
        self._plan_walls: collections.deque[float] = collections.deque(maxlen=_PLAN_TIMES_KEPT)
        """Wall time of the latest own plans [s] (how far ahead the next one must start)."""

    @property
    def own(self) -> Trajectory | None:
        """This UAV's latest plan, on the current epoch's plan clock."""
        if self._own is None:
            return None
        traj, epoch = self._own
        cur = self.link.machine.current
        if cur is None or epoch == cur.epoch:
            return traj
        shift = self.clocks.shift_to_current(epoch)
        return dataclasses.replace(traj, depart_s=traj.depart_s + (shift or 0.0))

    def adopt(self) -> None:
        """A new epoch: deadlines on the old plan clock and a discarded plan no longer count
        (ghosts and old plans move onto the new plan clock only when used)."""
        self.discarded = False
        self._escape_deadlines = {}

    # ------------------------------------------------------------------ where a plan starts

    def check_from(self, depart_s: float) -> float:
        """From when separation is checked: a moving UAV is on its previous plan until
        ``depart_s``; one that hovers or sits on the ground is at the start from now on."""
        now = max(0.0, self.clocks.plan_now())
        return max(now, depart_s) if self.ownship.speed_m_s() > 1.0 else now

    def departure(
        self, decision: RoundDecision
    ) -> tuple[tuple[float, float], float, tuple[float, float] | None]:
        """Where the next plan starts, when on the current epoch's plan clock, and the
        vehicle's velocity then (None from a hover: the plan's first waypoint is no turn).

        Before the epoch's plan takes effect that is the announced snapshot at t = 0; after,
        where the vehicle will be ``_REPLAN_AHEAD_S`` from now. From a hover the vehicle needs
        v/(2a) longer than the constant-speed schedule, so departure is moved by that much.
        """
        now = self.clocks.plan_now()
        v = self.ownship.velocity_enu()
        moving = math.hypot(v[0], v[1]) > 1.0
        if now < 0.0:
            start, depart_s = decision.positions[self.me], 0.0
            moving = moving and decision.airborne.get(self.me, False)
        else:
            ahead_s = self._replan_ahead_s()
            snap = self.link.snapshot(self.me, ahead_s)
            assert snap is not None
            start = (snap.position_enu[0], snap.position_enu[1])
            depart_s = now + ahead_s * self.clocks.speedup
        if not moving:
            depart_s += self.ownship.spin_up_s()
        return start, depart_s + self.ownship.climb_s(), (v[0], v[1]) if moving else None

    def _replan_ahead_s(self) -> float:
        """How far ahead of now a replan in flight starts [s, wall] (``_REPLAN_AHEAD_S``)."""
        slowest_s = max(self._plan_walls, default=0.0)
        return min(_REPLAN_AHEAD_MAX_S, max(_REPLAN_AHEAD_S, _AHEAD_PER_PLAN * slowest_s))

    # ------------------------------------------------------------------ planning

    async def plan_once(self, rnd: PlanningRound, decision: RoundDecision) -> None:
        """One plan of the own UAV in ``rnd``, committed unless infeasible or already stale."""
        scene = self.mission.scene
        first = rnd.own is None
        if self.clocks.plan_now() >= 0.0 and not self.ownship.telemetry_trusted():
            # A replan from a stale position would send the vehicle back to where it was.
            self.replan.force("untrusted", wake=False)
            await asyncio.sleep(_REFUSED_RETRY_S)
            return
        start, depart_s, velocity = self.departure(decision)
        forced = self.replan.forced
        cause = self.replan.taken() if forced else ("first" if first else "conflict")
        because_of = self.replan.conflict_with if cause == "conflict" else ""
        target = decision.targets[self.me]
        channel = channel_constraint(self.mission, scene.channel(decision.allocation[self.me]),
                                     start)
        if math.dist(start, target) <= ARRIVED_M:
            parked = np.array([[*target, scene.cruise_altitude_m]] * 2)
            self.commit(rnd, decision, Trajectory(self.me, parked, speed_m_s=scene.speed_m_s,
                                                  depart_s=depart_s), 0.0, cause, because_of)
            if self.arrived:  # at the target of this plan too (sim waits for it after a plan)
                self.events.emit("target_reached", uav=self.me, epoch=rnd.epoch)
            return
        task = own_task(decision, self.me, start, depart_s, velocity)
        from_s = self.check_from(depart_s)
        others = self.traffic.obstacles(rnd, from_s)
        planned_against = {c.uav: c.revision for c in rnd.constraints()}
        lower = self.traffic.reaction_set(rnd, from_s, decision, self.hold.departure_epoch)
        # A lower-priority UAV parked at its slot does not react (horizon.reaction_obstacles):
        # it is planned around like a higher one, and escaped from if already too close, never
        # relaxed away (a relaxed parked uav14 was flown through at 0.65 m, 20 UAVs at x1).
        at_slots = [o for o in lower if math.isinf(o.until_s)]
        others += at_slots
        lower = [o for o in lower if not math.isinf(o.until_s)]
        close = close_at_departure(lower, (*start, scene.cruise_altitude_m), depart_s,
                                   scene.safe_distance_m)
        if close:
            self.events.emit("horizon_relaxed", epoch=rnd.epoch, uavs=sorted(set(close)),
                             reason="too close at departure")
            lower = [o for o in lower if o.uav_id not in close]
        seed = uav_seed(rnd.epoch * 1_000_003 + (0 if first else rnd.replans + 1),
                        self.me) % (2**63)
        # A departing UAV leaves when its plan says: it may wait at its start for the higher
        # ones to pass instead of detouring round them (agent.protocol.departure).
        may_wait = self.hold.departing()
        params = self.mission.planner
        t0 = time.perf_counter()
        result = await asyncio.to_thread(
            plan_own, scene, task, channel, [*others, *lower], params, seed, may_wait=may_wait)
        if result.trajectory is None and lower:
            log.info("%s: infeasible with the lower-priority flights; planning without them",
                     self.me)
            self.events.emit("horizon_relaxed", epoch=rnd.epoch,
                             uavs=sorted({o.uav_id for o in lower}), reason="infeasible")
            lower = []
            result = await asyncio.to_thread(
                plan_own, scene, task, channel, others, params, seed, may_wait=may_wait)
        escape = sorted(set(close_at_departure(
            others, (*start, scene.cruise_altitude_m), depart_s, scene.safe_distance_m)))
        fresh_s = depart_s + _ESCAPE_SEPARATIONS * scene.safe_distance_m / scene.speed_m_s
        open_s = fresh_s
        if result.trajectory is None and escape:
            # Already inside d_s of a plan that will not move for this UAV: open the distance,
            # by the deadline an earlier escape from them set if that is still ahead.
            log.warning("%s: within d_s of %s at departure: escape plan", self.me, escape)
            for open_s in sorted({escape_deadline(self._escape_deadlines, escape, depart_s,
                                                  fresh_s), fresh_s}):
                self.events.emit("escape", epoch=rnd.epoch, uavs=escape,
                                 open_s=round(open_s, 3), kept=open_s < fresh_s)
                result = await asyncio.to_thread(
                    plan_own, scene, task, channel,
                    [*escape_obstacles(others, escape, open_s), *lower], params, seed,
                    may_wait=may_wait)
                if result.trajectory is not None:
                    self._escape_deadlines.update(dict.fromkeys(escape, open_s))
                    break
        else:
            escape = []
        plan_time_s = time.perf_counter() - t0
        self._plan_walls.append(plan_time_s)
        if result.trajectory is None:
            reasons = "; ".join(f"{v.kind}: {v.detail}" for v in result.violations)
            log.warning("%s: epoch %d plan infeasible: %s", self.me, rnd.epoch, reasons)
            self.events.emit("plan_infeasible", epoch=rnd.epoch, reason=reasons)
            await asyncio.sleep(1.0)  # retried (the peers may have moved on) without spinning
            return
        # Higher-priority commits that arrived while planning were not in ``others``; those
        # that were are kept at d_s by the plan (judging them again at d_s + half the margin
        # replanned a UAV squeezed beside a neighbour's slot every 1.5 s for 50 s). One that
        # comes within d_s is not committed: the gate would refuse the upload (all 48 refusals
        # of a 20-UAV run were such plans), and meanwhile the peers would plan around a commit
        # this vehicle never flies. It keeps flying its previous one, which they know. One
        # that only eats into the margin is committed and flown, and replaced at once.
        newer = [c for c in rnd.constraints() if planned_against.get(c.uav) != c.revision]
        plan = result.trajectory
        stale = sorted(c.uav for c in newer if plan_conflicts(plan, c, scene.safe_distance_m))
        if stale:
            log.info("%s: plan crossed by newer commits of %s: planning again", self.me, stale)
            self.events.emit("plan_discarded", epoch=rnd.epoch, uavs=stale)
            self.replan.force("discarded", wake=False)
            self.discarded = True
            return
        self.commit(rnd, decision, plan, plan_time_s, cause, because_of)
        assert rnd.own is not None
        self._against = _Against(rnd.epoch, rnd.own.revision, tuple(lower), tuple(at_slots),
                                 tuple(escape), open_s)
        if any(self.traffic.conflicts(rnd.own, c) for c in newer):
            self.replan.force("margin", wake=False)

    def commit(self, rnd: PlanningRound, decision: RoundDecision, traj: Trajectory,
               plan_time_s: float, cause: str, because_of: str = "") -> None:
        """Commit ``traj`` as the own next revision: published, and the own plan from now."""
        wps = tuple((float(p[0]), float(p[1]), float(p[2])) for p in traj.waypoints)
        commit = rnd.commit(decision.allocation[self.me], wps, traj.speed_m_s, traj.depart_s,
                            traj.timing)
        self.discarded = False
        self._own = (traj, rnd.epoch)
        self.link.publish_commit(commit)
        self.events.emit(
            "plan", epoch=rnd.epoch, uav=self.me, revision=commit.revision,
            channel=commit.channel, waypoints_enu=[list(w) for w in wps],
            speed_m_s=traj.speed_m_s, depart_s=traj.depart_s,
            target_enu=list(decision.targets[self.me]), plan_time_s=round(plan_time_s, 4),
            cause=cause, **({"because_of": because_of} if because_of else {}),
        )

    def gate_obstacles(self, rnd: PlanningRound, from_s: float) -> list[Trajectory]:
        """What the safety gate checks: the planner's obstacles now, and the lower-priority
        flights the own latest plan was made against."""
        out = self.traffic.obstacles(rnd, from_s)
        own, against = rnd.own, self._against
        if own is None or against is None or (against.epoch, against.revision) != (
                rnd.epoch, own.revision):
            return out
        out += [t.clip_from(from_s) for t in against.parked]
        if against.escaped:
            out = escape_obstacles(out, against.escaped, against.open_s)
        out += [t.clip_from(from_s) for t in against.reaction if t.until_s > from_s]
        return out
