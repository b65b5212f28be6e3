"""The onboard agent: one UAV's lifecycle from the ground to its target, with the swarm.

Lifecycle (status in its State messages):

1. ``starting``: open Zenoh, connect MAVSDK, wait until the vehicle is healthy.
2. ``waiting``: hold a liveliness token and publish State. Nothing arms until the *launch*: the
   mission's whole fleet is live, or an operator's go arrives (``swarmplan go``), or
   ``agent.min_fleet`` UAVs are live after ``agent.launch_wait_s``, or peers are already flying
   (this UAV joins a swarm that has left).
3. ``taking_off``: a one-item climb mission over its own start, through the safety gate; PX4
   takes off by itself to the item's (cruise) altitude and hovers there.
4. ``holding`` / ``flying`` / ``arrived``: the agent now takes part in planning rounds. The
   epoch protocol (:mod:`agent.protocol.epoch`) runs among the agents that are at cruise
   altitude, so the whole fleet departs together on the first epoch's plan clock. Each epoch:
   every member computes the allocation from the announcement's inputs
   (:mod:`agent.protocol.round`) and publishes its digest; it plans its own trajectory
   (:class:`~agent.runtime.planning.OwnPlanner`, in a worker thread) against the commits of
   higher-priority members and the ghosts of lost ones, commits it, and - once every
   higher-priority member has committed, or after ``_COMMIT_WAIT_S`` - passes it through the
   safety gate and uploads it (:class:`~agent.runtime.upload.Uploader`; in flight the vehicle
   flies the new item 0 at once).

The collaborators, each owning its state:

- :class:`~agent.runtime.link.SwarmLink`: everything heard from and said to the peers;
- :class:`~agent.runtime.ownship.Ownship`: the own vehicle's telemetry in ENU, trust rules;
- :class:`~agent.runtime.traffic.Traffic`: what the others fly, as obstacles (ghosts, the
  reaction horizon);
- :class:`~agent.runtime.hold.DepartureHold`: in an epoch whose members all hover, a hovering
  agent plans only once its higher-priority prefix has settled, may wait at its start, leaves
  when its plan says, and meanwhile neither checks deviation nor lets its plan pass the lower
  members still hovering at their starts;
- :class:`~agent.runtime.planning.OwnPlanner`, :class:`~agent.runtime.upload.Uploader`,
  :class:`~agent.runtime.watch.FlightWatch` (arrival, deviation, the vehicle link).

Clocks (:class:`~agent.runtime.clock.PlanClocks`): the protocol runs on this agent's own clock
(``MissionClock`` without speedup); plans run on the *epoch's plan clock*.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from agent.autopilot.safety_gate import check_mission
from agent.autopilot.vehicle import Vehicle
from agent.errors import VehicleError
from agent.mission.config import Mission
from agent.mission.headroom import headroom_warning
from agent.protocol.departure import is_departure_epoch
from agent.protocol.epoch import Adopt, EpochParams, PlanningRound, Replan
from agent.protocol.monitor import Conflict, Reach
from agent.protocol.round import RoundDecision, commit_trajectory, decide
from agent.runtime.clock import MissionClock, PlanClocks
from agent.runtime.events import EventLog
from agent.runtime.guard import Guard
from agent.runtime.heal import heal
from agent.runtime.hold import DepartureHold
from agent.runtime.lag import LoopLag
from agent.runtime.link import SwarmLink
from agent.runtime.memory import release_free_memory
from agent.runtime.ownship import ALT_TOLERANCE_M, Ownship
from agent.runtime.planning import OwnPlanner, ReplanSignal
from agent.runtime.sdnotify import Notifier
from agent.runtime.traffic import Traffic
from agent.runtime.upload import Uploader
from agent.runtime.watch import FlightWatch
from agent.swarm import keys
from agent.swarm.bus import Bus, BusConfig
from agent.swarm.membership import MembershipEvent
from agent.swarm.messages import READY, Go, Limits, PlanCommit, State, Status
from planners.scene import Trajectory

__all__ = ["Agent", "AgentOptions"]

log = logging.getLogger("agent.runtime.agent")

_COMMIT_WAIT_S = 2.0
"""Longest wait for higher-priority commits before uploading anyway [s, protocol clock]."""
_ROUND_POLL_S = 0.2
"""The round's loop looks at the plan clock and the commit wait this often [s, wall]."""
_POLL_S = 0.05
_LAUNCH_POLL_S = 2.0
"""Longest wait between two looks at the launch condition; every input that can make it due
wakes the wait at once, and so does the end of ``launch_wait_s`` [s, wall]."""
_PEER_STATES_WAIT_S = 1.0
"""Longest wait at the launch for a State from every live peer (is the swarm flying?) [s]."""
_DEVIATION_COOLDOWN_S = 3.0
"""At most one replan per lower peer hovering across the own plan this often [s]."""
_FIRST_EPOCH_WAIT_S = 10.0
"""Longest wait at cruise altitude, before the first epoch, for live peers still on their way
up [s, wall]. The fleet launches together (within the launch inputs and ``_PEER_STATES_WAIT_S``)
and climbs alike; the first epoch used to take whoever the announcer had heard was up when its
debounce ended (0.2 s after its own climb, while States of idle peers are drained every 0.5 s),
and flew without the others (epoch 1 lacked UAVs in 30 of 40 loaded 4-UAV runs), so that the
swarm's first allocation was not the one ``swarmplan plan`` printed."""


@dataclass(frozen=True)
class AgentOptions:
    """How this agent runs (from the ``run`` command line)."""

    uav_id: str
    vehicle_url: str
    bus: BusConfig
    clock: MissionClock = dataclasses.field(default_factory=MissionClock)
    events_path: Path | None = None
    connect_timeout_s: float = 30.0
    healthy_timeout_s: float = 60.0


class Agent:
    """One UAV's agent. ``await Agent(mission, options).run()`` until cancelled."""

    def __init__(self, mission: Mission, options: AgentOptions) -> None:
        self.mission = mission
        self.opts = options
        self.me = keys.validate_id(options.uav_id, "uav id")
        self.events = EventLog(options.events_path, self.me, options.clock)
        self.status = Status.STARTING
        self.decision: RoundDecision | None = None
        self.digest = ""
        self.launched = False
        self.replan = ReplanSignal()
        self._launch_inputs = asyncio.Event()
        """Set by what can make the launch due: a token, a peer's State, a go."""
        self._hover_replans_s: dict[str, float] = {}
        """When a lower UAV hovering off its plan last made this one replan [protocol s]."""
        self._plan_task: asyncio.Task[None] | None = None
        self._decide_task: asyncio.Task[None] | None = None
        self._link: SwarmLink | None = None
        self._clocks: PlanClocks | None = None
        self._started_s = options.clock.now_s() / options.clock.speedup

    # ------------------------------------------------------------------ wiring

    def _wire(self, bus: Bus) -> None:
        """The collaborators, over an open bus."""
        a, mission = self.mission.agent, self.mission
        holder: list[Traffic] = []
        link = SwarmLink(
            bus, mission.name, self.me, listener=self, own=lambda: self.ownship.report(),
            status=lambda: self.status,
            params=EpochParams(debounce_s=a.debounce_s, max_delay_s=max(2 * a.debounce_s, 0.4),
                               first_wait_s=_FIRST_EPOCH_WAIT_S,
                               base_seed=mission.allocation.seed),
            conflicts=lambda own, other: holder[0].conflicts(own, other),
            # Defence in depth: a commit the mission's vehicles could not fly never reaches a
            # plan.
            limits=Limits(plan_max_speed_m_s=a.vehicle_max_speed_m_s,
                          geofence=mission.scene.geofence),
            clock=self._proto_now, speedup=self.opts.clock.speedup, events=self.events,
            state_rate_hz=a.state_rate_hz, lease_s=a.lease_s,
            on_resume=lambda gap_s: self.ownship.note_resume(gap_s),
        )
        self._link = link
        self._clocks = clocks = PlanClocks(self.opts.clock, link.machine)
        self.ownship = Ownship(self.me, mission, clocks, self.events)
        self.traffic = Traffic(self.me, mission, link, clocks)
        holder.append(self.traffic)
        self.hold = DepartureHold(mission, clocks, self.ownship)
        self.planner = OwnPlanner(self.me, mission, link, clocks, self.ownship, self.traffic,
                                  self.hold, self.events, self.replan)
        self.uploader = Uploader(self.me, mission, link, clocks, self.ownship, self.planner,
                                 self.events, self.replan, self.set_status)
        self.watch = FlightWatch(self.me, mission, link, clocks, self.ownship, self.planner,
                                 self.hold, self.events, self.replan, lambda: self.decision,
                                 self.set_status)
        self.guard = Guard(mission.scene.safe_distance_m, mission.agent.state_rate_hz,
                           mission.scene.speed_m_s, clocks.speedup)
        self._background: set[asyncio.Task[None]] = set()

    @property
    def link(self) -> SwarmLink:
        assert self._link is not None, "the link exists once the bus is open"
        return self._link

    def _proto_now(self) -> float:
        """Protocol clock [s]: wall seconds (plus this agent's skew), never sped up."""
        return self.opts.clock.now_s() / self.opts.clock.speedup

    # ------------------------------------------------------------------ main

    async def run(self) -> None:
        """Run until cancelled (SIGTERM/SIGINT lead here); shuts down in reverse order."""
        a = self.mission.agent
        notifier = Notifier.from_environ()
        try:
            async with Bus.open(self.opts.bus) as bus:
                self._wire(bus)
                vehicle = Vehicle(self.me, on_shutdown=a.on_shutdown)
                self.ownship.vehicle = vehicle
                try:
                    await vehicle.connect(
                        self.opts.vehicle_url, timeout_s=self.opts.connect_timeout_s
                    )
                    await vehicle.wait_healthy(timeout_s=self.opts.healthy_timeout_s)
                    await self._set_cruise(vehicle)
                    self.status = Status.WAITING
                    vehicle.set_idle(True)
                    async with asyncio.TaskGroup() as tg:
                        # Pings come from this loop: a stuck loop stops them, systemd restarts.
                        tg.create_task(notifier.run_watchdog(), name="watchdog")
                        tg.create_task(self.link.run(), name="link")
                        tg.create_task(heal(self.link), name="heal")
                        tg.create_task(self._notify_ready(notifier), name="ready")
                        tg.create_task(self._lifecycle(vehicle), name="lifecycle")
                        tg.create_task(LoopLag(self._report_lag).run(), name="loop-lag")
                finally:
                    notifier.stopping(f"{self.me}: stopping")
                    self.status = Status.STOPPING
                    for task in (self._decide_task, self._plan_task):
                        if task is not None:
                            task.cancel()
                    with contextlib.suppress(Exception):
                        await asyncio.wait_for(vehicle.close(), 5.0)
        finally:
            notifier.close()
            self.events.close()

    async def _notify_ready(self, notifier: Notifier) -> None:
        """READY=1 once the vehicle is healthy and this UAV's token is out; then a status line."""
        await self.link.membership.started()
        notifier.ready(f"{self.me}: waiting for the launch")
        while True:
            await asyncio.sleep(2.0)
            cur = self.link.machine.current
            epoch = f"epoch {cur.epoch}" if cur is not None else "no epoch"
            notifier.status(f"{self.me}: {self.status.value}, {epoch}, "
                            f"{len(self.link.membership.live)} live")

    # ------------------------------------------------------------------ status

    def set_status(self, status: Status) -> None:
        """Change the status and tell the peers at once (it decides who plans in an epoch)."""
        if status != self.status:
            self.status = status
            if self.ownship.vehicle is not None:
                # a hovering UAV needs no 10 Hz position
                self.ownship.vehicle.set_idle(status in {Status.WAITING, Status.HOLDING,
                                                         Status.ARRIVED})
            self.link.publish_state_now()

    # ------------------------------------------------------------------ what the link says

    def on_adopt(self, adopt: Adopt) -> None:
        """A new epoch: the old epoch's planning stops now; the allocation is decided off the
        event loop (:meth:`_decide`).

        Every member decides at the same instant, and ``decide`` (MCTS and the target slots,
        70 ms of CPU at 20 UAVs) run in the loop stalled it: 20 agents and their vehicles
        on two cores held every loop about 1 s at each epoch (swarm-20 at x1 failed the sim's
        loop-lag limit at its first epoch). In a worker thread the loop keeps its timers
        (States, leases, the conflict monitor) while the allocation is computed.
        """
        if self._plan_task is not None:
            self._plan_task.cancel()
        if self._decide_task is not None:
            self._decide_task.cancel()  # a newer epoch overtook it: its decision is moot
        self.replan.clear()
        self.planner.adopt()
        self.hold.adopt(is_departure_epoch(adopt.announce))
        self._decide_task = asyncio.get_running_loop().create_task(
            self._decide(adopt), name=f"decide-e{adopt.announce.epoch}")

    async def _decide(self, adopt: Adopt) -> None:
        """The epoch's allocation, digest and targets; then this UAV's planning round."""
        ann = adopt.announce
        decision = await asyncio.to_thread(decide, self.mission, ann)
        self.decision = decision
        self.digest = decision.digest
        self.events.emit("epoch", epoch=ann.epoch, members=list(ann.members),
                         announcer=ann.announcer)
        self.events.emit("allocation", epoch=ann.epoch, digest=decision.digest,
                         channel=decision.allocation[self.me],
                         allocation=decision.allocation, objective=decision.objective)
        self.link.publish_digest(ann.epoch, decision.digest, decision.allocation)
        self._plan_task = asyncio.get_running_loop().create_task(
            self._plan_round(adopt.round, decision), name=f"plan-e{ann.epoch}")

    def on_round_changed(self, replan: Replan | None) -> None:
        if replan is not None:
            self.replan.conflict_with = replan.because_of
        self.replan.wake()

    def on_peer_state(self, state: State, now_s: float) -> None:
        if self.status is Status.FLYING:
            pos = self.ownship.enu()
            if pos is not None:
                me = Reach(self.me, pos, self.ownship.velocity_enu(),
                           age_s=self.ownship.position_age_s() * self.guard.speedup)
                conflict = self.guard.check(me, state)
                if conflict is not None:
                    self._conflict_hold(conflict)
                    return
        if self._hover_across_own(state.uav, now_s):
            log.info("%s: %s hovers off its plan across the own: replanning", self.me, state.uav)
            self.events.emit("peer_off_plan", uav=state.uav)
            self.replan.force("peer_off_plan")

    def on_peer_commit(self, commit: PlanCommit, accepted: bool) -> None:
        own, cur = self.planner.own, self.link.machine.current
        if accepted and own is not None and cur is not None and commit.uav not in cur.members \
                and self.status in READY and self.traffic.non_member_crosses(commit, own):
            log.info("%s: %s (not in this epoch) committed across the own plan: replanning",
                     self.me, commit.uav)
            self.replan.force("non_member", wake=False)

    def on_membership(self, event: MembershipEvent) -> None:
        pass  # the link records joins, losses and ghosts; the launch input follows

    def on_go(self, go: Go) -> None:
        pass  # the link records it (``go_received``); the launch input follows

    def on_launch_input(self) -> None:
        self._launch_inputs.set()

    def _hover_across_own(self, uav: str, now_s: float) -> bool:
        """Whether lower-priority ``uav`` hovers off its plan near the own remaining path.

        Prioritised planning has no rule for it (a lower UAV never makes a higher one replan),
        so this is one more replan trigger, rate-limited like the deviation replan: at most
        one per peer every ``_DEVIATION_COOLDOWN_S``.
        """
        cur, own = self.link.machine.current, self.planner.own
        if cur is None or own is None or self.planner.arrived or self.me not in cur.members \
                or uav not in cur.members[cur.members.index(self.me) + 1:] \
                or now_s - self._hover_replans_s.get(uav, -math.inf) < _DEVIATION_COOLDOWN_S:
            return False
        if not self.traffic.hovers_across(uav, own):
            return False
        self._hover_replans_s[uav] = now_s
        return True

    # ------------------------------------------------------------------ the round

    async def _plan_round(self, rnd: PlanningRound, decision: RoundDecision) -> None:
        """Plan, replan on conflicting higher-priority commits, upload when the plan starts."""
        assert self._clocks is not None
        clocks, planner, hold = self._clocks, self.planner, self.hold
        adopted_s = self._proto_now()
        uploaded_rev: int | None = None
        if hold.departing():
            self.events.emit("departure_hold", epoch=rnd.epoch)
        try:
            while True:
                if await self._link_back():
                    # What was planned before the loss is not what the vehicle flew meanwhile
                    # (its last mission): plan afresh from where it really is now.
                    self.replan.force("link_back", wake=False)
                departing = hold.departing()
                ready = not departing or hold.settled(rnd, with_own=False)
                if (rnd.needs_plan or self.replan.forced or rnd.own is None) and ready:
                    before = rnd.own.revision if rnd.own is not None else None
                    await planner.plan_once(rnd, decision)
                    if rnd.own is not None and rnd.own.revision != before:
                        uploaded_rev = None  # a new plan; an infeasible replan changes nothing
                all_in = len(rnd.constraints()) == rnd.rank
                waited = self._proto_now() - adopted_s >= _COMMIT_WAIT_S
                until_start_s = -clocks.plan_now() / clocks.speedup
                # After a discarded plan the own commit is older than what is known: the gate
                # refuses it again (a UAV retried one refused upload 6 times while hovering).
                due = (rnd.own is not None and uploaded_rev != rnd.own.revision
                       and not planner.discarded)
                if due and (all_in or waited) and until_start_s <= 0.0:
                    assert rnd.own is not None
                    verdict = hold.decision(rnd, departing)
                    if verdict == "late":
                        self.replan.force("late", wake=False)  # its schedule is behind it
                    elif verdict == "go":
                        revision = rnd.own.revision
                        if await self.uploader.upload(rnd):
                            uploaded_rev = revision
                            if not hold.departed:
                                hold.departed = True
                                self.events.emit(
                                    "departure_release", epoch=rnd.epoch,
                                    held_s=round(self._proto_now() - adopted_s, 3),
                                    settled=departing)
                self.replan.changed.clear()
                timeout: float | None = None
                if uploaded_rev is None or rnd.own is None or uploaded_rev != rnd.own.revision:
                    # Commits wake the wait; the poll is for the plan clock's start and the
                    # commit wait. (A zero timeout past the start spun the loop for the whole
                    # commit wait, and so does a departure hold.)
                    timeout = min(_ROUND_POLL_S, until_start_s) if until_start_s > 0.0 \
                        else _ROUND_POLL_S
                if rnd.needs_plan and timeout is None:
                    # A replan that came out infeasible (or could not start) leaves the round
                    # dirty: try again (an infeasible plan has slept a second already). Waiting
                    # for the next commit left a UAV on a plan a higher one had crossed, once
                    # for good (6.2 m flown), and others 15-29 s outside the geofence.
                    timeout = _ROUND_POLL_S
                if self.replan.forced:
                    timeout = 0.0  # now, not at the next unrelated message
                with contextlib.suppress(TimeoutError):
                    async with asyncio.timeout(timeout):
                        await self.replan.changed.wait()
        except asyncio.CancelledError:
            raise
        except Exception:
            log.exception("%s: planning round %d failed", self.me, rnd.epoch)
            self.events.emit("plan_failed", epoch=rnd.epoch)

    async def _link_back(self) -> bool:
        """Wait while the vehicle link is down; True when it was down.

        Meanwhile the position is stale and an upload cannot land, so the agent neither plans
        nor uploads: its vehicle flies its last mission, which the peers keep as this UAV's
        commit (its State says ``vehicle_link_up`` false).
        """
        vehicle = self.ownship.vehicle
        if vehicle is None or vehicle.state.link_ok:
            return False
        log.warning("%s: vehicle link down: no planning until it is back", self.me)
        while not vehicle.state.link_ok:
            await asyncio.sleep(_POLL_S)
        return True

    # ------------------------------------------------------------------ lifecycle

    def _launch_due(self) -> bool:
        live = self.link.membership.live
        fleet = {u.id for u in self.mission.fleet}
        a = self.mission.agent
        if self.link.duplicated(self.me):
            return False  # another agent claims this UAV's id: stay on the ground
        if self.link.go_received or (fleet and fleet <= live):
            return True
        if self._swarm_flying():
            return True
        waited = self._proto_now() - self._started_s >= a.launch_wait_s
        return waited and len(live) >= a.min_fleet

    async def _lifecycle(self, vehicle: Vehicle) -> None:
        """Wait for the launch, take off, then take part in planning rounds.

        At the swarm's launch every UAV first climbs over its start (a one-item mission through
        the safety gate; PX4 takes off by itself) and joins the epochs once at cruise altitude,
        so the fleet departs together on the first epoch's clock, with no take-off time to
        guess. A UAV that launches into a swarm already flying joins the epochs at once, from
        the ground (status ``joining``): its first plan departs after the estimated climb and
        its first upload arms it, so the swarm plans around it within a round.
        """
        await self._wait_launch_inputs(self._launch_due, math.inf)
        # Whether the swarm has left is in the peers' States: wait for every live peer's (they
        # answer this UAV's token at once), so a joiner never climbs alone and holds for a
        # launch that has long happened; a silent peer costs at most _PEER_STATES_WAIT_S.
        await self._wait_launch_inputs(self._peer_states_known, _PEER_STATES_WAIT_S)
        self.launched = True
        joining = self._swarm_flying()
        self.events.emit("go", joining=joining)
        release_free_memory()  # what the start-up freed
        await vehicle.wait_healthy(timeout_s=self.opts.healthy_timeout_s)
        if joining:
            self.set_status(Status.JOINING)
        else:
            await self._climb(vehicle)
            self.set_status(Status.HOLDING)
        self.link.feed_live()
        await self.watch.run(vehicle)

    async def _wait_launch_inputs(self, done: Callable[[], bool], timeout_s: float) -> None:
        """Until ``done()`` holds (checked at every launch input, when ``launch_wait_s`` runs
        out, and every ``_LAUNCH_POLL_S`` in case) or ``timeout_s`` has passed [s, wall]."""
        deadline_s = time.monotonic() + timeout_s
        while not done() and time.monotonic() < deadline_s:
            self._launch_inputs.clear()
            wait_s = min(_LAUNCH_POLL_S, max(0.0, deadline_s - time.monotonic()))
            until_wait_s = self._started_s + self.mission.agent.launch_wait_s - self._proto_now()
            if until_wait_s >= 0.0:
                wait_s = min(wait_s, until_wait_s + 0.01)
            with contextlib.suppress(TimeoutError):
                async with asyncio.timeout(wait_s):
                    await self._launch_inputs.wait()

    def _peer_states_known(self) -> bool:
        live = self.link.membership.live
        return all(u in self.link.peers for u in live if u != self.me)

    def _swarm_flying(self) -> bool:
        return any(p.state.status in READY - {Status.JOINING} for p in self.link.peers.values())

    def _conflict_hold(self, conflict: Conflict) -> None:
        """Brake into HOLD now (``agent.runtime.guard``), tell the swarm, plan from the hover."""
        log.warning("%s: %s predicted %.1f m away in %.1f s: holding", self.me, conflict.uav,
                    conflict.distance_m, conflict.in_s)
        self.events.emit("conflict_hold", uav=conflict.uav,
                         distance_m=round(conflict.distance_m, 2), in_s=round(conflict.in_s, 2))
        self.set_status(Status.HOLDING)
        vehicle = self.ownship.vehicle

        async def brake() -> None:
            if vehicle is not None:
                try:
                    await vehicle.hold(timeout_s=2.0)
                except VehicleError as e:
                    log.error("%s: hold for the conflict with %s failed: %s", self.me,
                              conflict.uav, e)
            self.replan.force("conflict_hold")

        task = asyncio.get_running_loop().create_task(brake(), name="conflict-hold")
        self._background.add(task)
        task.add_done_callback(self._background.discard)

    def _report_lag(self, lag_s: float) -> None:
        """A late event loop: every schedule of this agent slipped by as much."""
        log.warning("%s: event loop ran %.2f s late", self.me, lag_s)
        self.events.emit("loop_lag", lag_s=round(lag_s, 3))

    async def _set_cruise(self, vehicle: Vehicle) -> None:
        """MPC_XY_CRUISE = the mission's speed, so PX4 flies every plan's first leg at it.

        MAVSDK sends each item's speed as a DO_CHANGE_SPEED after its waypoint, and PX4 flies
        a mission from its start (and a new one in flight) at MPC_XY_CRUISE until the first
        runs: 5 m/s by default, while every plan is timed at the item speed
        (``planners.timing``). A vehicle that refuses keeps its default; the flight is then
        slower on its first leg, and the deviation rule catches what that costs.
        """
        warning = headroom_warning(self.mission)
        if warning is not None:
            log.warning("%s: %s", self.me, warning)
        try:
            await vehicle.set_param("MPC_XY_CRUISE", self.mission.scene.speed_m_s)
        except VehicleError as e:
            log.warning("%s: MPC_XY_CRUISE not set (%s): the first legs fly PX4's default",
                        self.me, e)

    async def _climb(self, vehicle: Vehicle) -> None:
        """Take off over the own start to cruise altitude, through the safety gate."""
        scene = self.mission.scene
        pos = self.ownship.enu()
        assert pos is not None
        climb = Trajectory(self.me, np.array([[pos[0], pos[1], scene.cruise_altitude_m]] * 2),
                           speed_m_s=scene.speed_m_s)
        home = vehicle.state.home
        gate = check_mission(scene, climb, None,
                             [commit_trajectory(c) for u, c in self.link.last_commit.items()
                              if u != self.me],
                             self.mission.origin, home_amsl_m=home.alt if home else None)
        if not gate.passed:
            reason = "; ".join(str(f) for f in gate.findings)
            self.events.emit("mission_rejected", epoch=0, uav=self.me, reason=reason)
            raise VehicleError(f"{self.me}: take-off refused by the safety gate: {reason}")
        self.set_status(Status.TAKING_OFF)
        for attempt in range(5):
            try:
                await vehicle.upload(gate.approved())
                await vehicle.arm_and_start()
                break
            except VehicleError as exc:
                log.warning("%s: take-off attempt %d failed: %s", self.me, attempt + 1, exc)
                await asyncio.sleep(1.0)
        else:
            raise VehicleError(f"{self.me}: could not take off")
        self.uploader.missions_uploaded += 1
        cruise_m = scene.cruise_altitude_m - ALT_TOLERANCE_M
        while not (vehicle.state.in_air and vehicle.state.relative_altitude_m >= cruise_m):
            await asyncio.sleep(_POLL_S)

    @property
    def missions_uploaded(self) -> int:
        """Missions the vehicle accepted, the take-off included."""
        return self.uploader.missions_uploaded
