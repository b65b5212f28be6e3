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
   epoch protocol (:mod:`agent.protocol.epoch`) runs among the agents that are at cruise altitude,
   so the whole fleet departs together on the first epoch's plan clock. Each epoch: every member
   computes the allocation from the announcement's inputs (:mod:`agent.protocol.round`) and
   publishes its digest; it plans its own trajectory (``plan_own``, in a worker thread) against the
   commits of higher-priority members and the ghosts of lost ones, commits it, and - once every
   higher-priority member has committed, or after ``_COMMIT_WAIT_S`` - passes it through the
   safety gate and uploads it (in flight: the vehicle flies the new item 0 at once).

Departure (:mod:`agent.protocol.departure`): in an epoch whose members all hover, a hovering agent
plans only once its higher-priority prefix has settled (all committed, pairwise clear), may wait at
its start for them to pass, leaves when its plan says, and meanwhile neither checks deviation
nor lets its plan pass the lower members still hovering at their starts.

Clocks: the protocol runs on this agent's own clock (``MissionClock`` without speedup); plans
run on the *epoch's plan clock*, whose zero is ``start_in_s`` after this agent received the
announcement, counted in mission seconds (``speedup`` times faster in ``sim``). No absolute time
is compared between agents, so skewed system clocks are harmless.

Ghosts: a lost member's last commit stays an obstacle for every later plan (including its hold
at the target afterwards: its autopilot may still be flying it), until it is back as a member of
an epoch this agent adopted (a rejoined UAV keeps flying that plan until then). The same holds
for a live UAV that is not a member of this agent's epoch (after a freeze the Zenoh mesh can stay
partial: it plans in another epoch, without this epoch's members): its latest commit is an
obstacle for all time, and a new commit of it that crosses the own plan makes this agent replan
(one-way: it does not see this epoch's commits as constraints).

Reaction horizon (:mod:`agent.protocol.horizon`): a plan also keeps d_s from what every
lower-priority member is flying now (its latest commit, and while that is young the one before), up
to ``now + H`` on the plan clock, H = ``agent.reaction_horizon_s`` x speedup + the in-flight lead:
that long a lower-priority member may need to react to this plan (commit wait, its replan, the
upload, the lead). The safety gate checks the same set. A lower-priority UAV already too close
at departure is left out (event ``horizon_relaxed``), and when the whole set makes planning
infeasible the plan is made without it (as before the horizon, same event), so the swarm never
freezes. A UAV already within d_s of a higher-priority plan or a non-member at departure (no
legal plan exists; its old one keeps converging) makes an escape plan instead: d_s from them
only from ``_ESCAPE_SEPARATIONS`` d_s of flight on (or by the deadline an earlier escape from
them set in this epoch, while that is ahead and feasible: replans do not postpone it), and away
from where they will be then (event ``escape``; the gate checks the same). Commits on the plan
clock of an epoch this agent never adopted (it was frozen or cut off then) are placed in time
from the member's latest State, and so are the lower-priority flights of peers seen moving (a
vehicle lagging its schedule flies the same path later).

Termination with the horizon. What makes an agent replan is unchanged: a conflicting commit of a
*higher*-priority member of the epoch (or its own deviation); lower-priority commits never
trigger a replan, they are only read, as a snapshot, when a plan starts. So the bound of
:mod:`agent.protocol.epoch` (rank 0 commits once per trigger, R_k <= sum_{j<k} (R_j + 1)) still
holds, and the dependency order stays acyclic in time: a plan depends on higher-priority commits of
this epoch and on lower-priority commits made *before* it started (the lower ones' new commits
in this epoch depend on it, and are made afterwards). A lower-priority member that then finds a
conflict replans, as before, at most once per higher-priority commit.

Resume: a process that was stopped (SIGSTOP, a long GC pause) sees stale telemetry for a moment
(MAVSDK delivers the queued samples first): for ``_RESUME_SETTLE_S`` after a gap, and while the
vehicle link is down, it neither checks deviation nor replans from its own position.

Deviation: off or behind its own plan by more than ``agent.deviation_margin_m``, the agent
replans from where it will be and commits a new revision; lower-priority members whose plans
now conflict replan in turn (prioritised planning). A position sample is judged against where
the plan was when the sample was taken, so a frozen sample (a silent link) is no deviation.

Vehicle link loss: the vehicle flies on with its last mission; the agent says so in its State
(``vehicle_link_up`` false), plans and uploads nothing until the link is back (its position is
stale and no upload could land), and the peers keep its last commit as its trajectory. Once the
link returns it plans afresh from where the vehicle really is.
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import dataclasses
import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pymap3d

from agent.autopilot.safety_gate import ApprovedMission, UploadLimits, check_mission
from agent.autopilot.vehicle import Vehicle, VehicleState
from agent.errors import VehicleError
from agent.mission.config import Mission
from agent.protocol.departure import HOLD_MAX_S, Hold, hold_decision, is_departure_epoch, settled
from agent.protocol.epoch import (
    Action,
    Adopt,
    AnnounceDue,
    DigestMismatch,
    Drop,
    EpochMachine,
    EpochParams,
    PlanningRound,
    Replan,
    Republish,
)
from agent.protocol.horizon import (
    HOVER_SPEED_M_S,
    CommitLog,
    align_shift,
    close_at_departure,
    commits_conflict,
    escape_deadline,
    escape_obstacles,
    horizon_mission_s,
    hovering_off_plan,
    lasting_commits,
    plan_conflicts,
    reaction_obstacles,
)
from agent.protocol.round import (
    RoundDecision,
    channel_constraint,
    clip_from,
    commit_trajectory,
    decide,
    own_task,
    reach_after,
)
from agent.runtime.clock import MissionClock
from agent.runtime.events import EventLog
from agent.runtime.memory import release_free_memory
from agent.runtime.sdnotify import Notifier
from agent.swarm import keys
from agent.swarm.bus import Bus, BusConfig, BusError, Mailbox, new_instance_id
from agent.swarm.membership import Membership, MembershipEvent, unseen_announcers
from agent.swarm.messages import (
    AllocationDigest,
    Decoder,
    EpochAnnounce,
    Go,
    Limits,
    MemberSnapshot,
    PlanCommit,
    RejectReason,
    State,
    Status,
    encode,
)
from planners.fleet import uav_seed
from planners.planning import merge_short_legs, plan_own
from planners.safety import min_separation
from planners.scene import Channel, Trajectory

__all__ = ["Agent", "AgentOptions"]

log = logging.getLogger("agent.runtime.agent")

_READY = frozenset({Status.JOINING, Status.HOLDING, Status.FLYING, Status.ARRIVED})
"""Statuses of agents that take part in planning rounds."""
_LAUNCHED = frozenset({Status.TAKING_OFF, *_READY})
_COMMIT_WAIT_S = 2.0
"""Longest wait for higher-priority commits before uploading anyway [s, protocol clock]."""
_POLL_S = 0.05
_TICK_S = 0.1
"""Epoch timers are polled this often (the machine asks >= 10 Hz; pending announcements are
polled exactly when due, see ``_tick``) [s, wall]."""
_IDLE_POLL_S = 1.0
"""Tick period while not taking part in rounds (waiting, taking off) [s, wall]."""
_LAUNCH_POLL_S = 2.0
"""Longest wait between two looks at the launch condition; every input that can make it due
wakes the wait at once, and so does the end of ``launch_wait_s`` [s, wall]."""
_IDLE_STATE_PERIOD_S = 2.0
"""State period while idle (waiting, holding, arrived): nothing in it moves but the sequence
number; a change of status, epoch or vehicle link goes out at once, and liveliness does not
depend on it. Every State costs each of 19 peers a Zenoh delivery and a decode
(``python -m bench.idle``, see the README). With 5 s two 20-UAV runs at x1 fell apart
(vehicle links and Zenoh peers lost, load 66-96); the cause is not proven (the announcer
extrapolated idle States up to 5 s old, fixed in ``_snapshot``), so 2 s again [s, wall]."""
_IDLE = frozenset({Status.WAITING, Status.HOLDING, Status.ARRIVED})
_AT_ONCE = (keys.Topic.EPOCH, keys.Topic.ALLOC, keys.Topic.PLAN)
"""Topics handled as they arrive; States are drained in batches (``_receive_states``)."""
_IDLE_DRAIN_S = 0.5
"""States are drained this often while idle: the peers' idle States change nothing but their
sequence numbers, and joins and losses drain at once [s, wall]."""
_HOVER_STATE_AGE_S = 3.0
"""A lower peer's State this old still holds it where it hovers (``_hovering_off_plan``): a
busy agent's loop stalls 1.3-1.8 s when an epoch starts (20 UAVs at x1), and a hovering UAV
whose last State was 1 s old was left out, and flown through at 1.0 m [s, protocol clock]."""
_ANSWER_S = 2.0
"""How long after a join or loss States are drained at the fast rate [s, wall]."""
_STATE_RING = 1024
"""States kept between two drains (the oldest go first): 0.5 s of 100 peers at 20 Hz."""
_TRIM_PERIOD_S = 30.0
"""How often the heaps' free pages go back to the OS in flight (:mod:`agent.runtime.memory`) [s]."""
_DEVIATION_COOLDOWN_S = 3.0
_ACCEL_M_S2 = 3.0
"""Horizontal acceleration assumed when a plan starts from a hover [m/s^2] (PX4 MPC_ACC_HOR)."""
_ALT_TOLERANCE_M = 1.5
_AIRBORNE_UP_M = 2.0
"""A peer reporting more than this above the origin is in the air [m]."""
_CLIMB_M_S = 3.0
"""Climb rate assumed for the take-off (PX4 MPC_Z_VEL_MAX_UP) [m/s]."""
_SPOOL_UP_S = 3.0
"""From arming to leaving the ground, plus the vertical acceleration phases [s]."""
_REFUSED_RETRY_S = 0.5
"""Pause after the safety gate refused a plan, before planning again [s, wall]."""
_LEAD_S = 1.5
"""An in-flight mission's first item is where the plan will be this long after departure [s]."""
_REPLAN_AHEAD_S = 0.3
"""A replan in flight starts where the vehicle will be this long from now [s, wall], or, after
slow plans, ``_AHEAD_PER_PLAN`` times the slowest of the last few (up to ``_REPLAN_AHEAD_MAX_S``):
a plan that takes longer than its lead starts behind the vehicle, which has flown on along its
old path; where the new path bends away from it the vehicle is then off its schedule at once,
and replans again (245 deviation replans in one 20-UAV run on 2 cores, plans of 1.5-6 s)."""
_AHEAD_PER_PLAN = 1.5
_REPLAN_AHEAD_MAX_S = 3.0
_PLAN_TIMES_KEPT = 3
_ARRIVED_M = 5.0
_POSITION_STALE_S = 1.0
"""A position sample older than this says nothing about deviation [s, wall] (PX4 sends 50 Hz)."""
_HEAL_COOLDOWN_S = 10.0
"""Shortest time between two reopenings of the Zenoh session [s, protocol clock]."""
_ESCAPE_SEPARATIONS = 2.0
"""An escape plan must be d_s clear of what it escapes after flying this many d_s [1]."""
_RESUME_GAP_S = 1.0
"""A pause of the event loop longer than this means the process was stopped [s, wall]."""
_RESUME_SETTLE_S = 1.0
"""After such a pause, own telemetry is not trusted for this long [s, wall]."""
_HOLD_LATE_S = 0.5
"""A plan released from the departure hold this much behind its schedule is made again from
the hover [s, wall]: flown late, its first item would be ahead of the vehicle."""
_PEER_STATES_WAIT_S = 1.0
"""Longest wait at the launch for a State from every live peer (is the swarm flying?) [s]."""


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


@dataclass
class _Peer:
    state: State
    received_s: float
    """Protocol clock when it arrived [s]."""


class Agent:
    """One UAV's agent. ``await Agent(mission, options).run()`` until cancelled."""

    def __init__(self, mission: Mission, options: AgentOptions) -> None:
        self.mission = mission
        self.opts = options
        self.me = keys.validate_id(options.uav_id, "uav id")
        self.clock = options.clock
        self.events = EventLog(options.events_path, self.me, self.clock)
        self.instance = new_instance_id()
        a = mission.agent
        # Defence in depth: a commit the mission's vehicles could not fly never reaches a plan.
        self.decoder = Decoder(mission.name, Limits(plan_max_speed_m_s=a.vehicle_max_speed_m_s,
                                                    geofence=mission.scene.geofence))
        self.machine = EpochMachine(
            self.me,
            EpochParams(debounce_s=a.debounce_s, max_delay_s=max(2 * a.debounce_s, 0.4),
                        base_seed=mission.allocation.seed),
            conflicts=self._conflicts,
        )
        self.status = Status.STARTING
        self.peers: dict[str, _Peer] = {}
        self.last_commit: dict[str, PlanCommit] = {}
        self.ghosts: dict[str, PlanCommit] = {}
        self.commit_log = CommitLog()
        """Recent commits per peer and epoch: what lower-priority members may be flying."""
        self._reaction: tuple[int, int, tuple[Trajectory, ...]] | None = None
        """(epoch, revision, lower-priority flights) the own latest plan was made against."""
        self._parked: tuple[int, int, tuple[Trajectory, ...]] | None = None
        """Lower-priority UAVs parked at their slots that the own latest plan went around."""
        self._hover_replans_s: dict[str, float] = {}
        """When a lower UAV hovering off its plan last made this one replan [protocol s]."""
        self._escape: tuple[int, int, tuple[str, ...], float] | None = None
        """(epoch, revision, uavs, open_s) of an escape plan (see ``escape_obstacles``)."""
        self._escape_deadlines: dict[str, float] = {}
        """Per escaped UAV, when this epoch's escape from it must have opened d_s [plan s]."""
        self._departure_epoch = False
        """Whether the current epoch is a departure (agent.protocol.departure): every member
        hovered."""
        self._departed = True
        """False from a departure epoch's adoption (agent.protocol.departure: every member hovered)
        until this UAV's first upload in it."""
        self._settle_until_s = -math.inf
        self._plan_walls: collections.deque[float] = collections.deque(maxlen=_PLAN_TIMES_KEPT)
        """Wall time of the latest own plans [s] (how far ahead the next one must start)."""
        self._last_tick_s: float | None = None
        self.go_received = False
        self.launched = False
        self.started_s = self._proto_now()
        self.decision: RoundDecision | None = None
        self.digest = ""
        self._own: tuple[Trajectory, int] | None = None
        """This UAV's latest plan and the epoch whose plan clock it is on."""
        self.missions_uploaded = 0
        self.arrived = False
        self._force_replan = False
        self._last_deviation_s = -math.inf
        self._round_changed = asyncio.Event()
        self._launch_inputs = asyncio.Event()
        """Set by what can make the launch due: a token, a peer's State, a go."""
        self._state_busy = asyncio.Event()
        """Set when this agent may stop being idle (a status, an epoch): State at full rate."""
        self._seq = 0
        self._bus: Bus | None = None
        self._vehicle: Vehicle | None = None
        self._membership: Membership | None = None
        self._states: Mailbox | None = None
        """Peers' States waiting to be drained (``_receive_states``)."""
        self._answers_until_s = 0.0
        """Until then States are drained at the fast rate (answers to a token) [s, monotonic]."""
        self._drain_wake = asyncio.Event()
        """Ends the drain loop's wait (a membership event: answers are coming)."""
        self._discarded = False
        """The latest plan was discarded before its commit (``_plan_once``): replan first."""
        self._plan_task: asyncio.Task[None] | None = None
        self._joined_s: dict[str, float] = {}
        self._excluded_s: float | None = None
        """When an announcement without this UAV arrived, since the last epoch adopted."""
        """When each peer's token last appeared [s, protocol clock]."""

    # ------------------------------------------------------------------ clocks

    def _proto_now(self) -> float:
        """Protocol clock [s]: wall seconds (plus this agent's skew), never sped up."""
        return self.clock.now_s() / self.clock.speedup

    def _plan_now(self) -> float:
        """Current epoch's plan clock [mission s]; -inf before the first epoch."""
        cur = self.machine.current
        if cur is None:
            return -math.inf
        zero = self.machine.plan_starts_s[cur.epoch]
        return (self._proto_now() - zero) * self.clock.speedup

    @property
    def own(self) -> Trajectory | None:
        """This UAV's latest plan, on the current epoch's plan clock."""
        if self._own is None:
            return None
        traj, epoch = self._own
        cur = self.machine.current
        if cur is None or epoch == cur.epoch:
            return traj
        return dataclasses.replace(traj, depart_s=traj.depart_s + self._shift_to_current(epoch))

    def _shift_to_current(self, epoch: int) -> float:
        offset = self.machine.plan_offset_s(epoch)
        return 0.0 if offset is None else offset * self.clock.speedup

    # ------------------------------------------------------------------ vehicle <-> ENU

    def _enu(self, vs: VehicleState) -> tuple[float, float, float] | None:
        if vs.position is None:
            return None
        o = self.mission.origin
        e, n, u = pymap3d.geodetic2enu(
            vs.position.lat, vs.position.lon, vs.position.alt,
            o.lat, o.lon, o.alt,
        )
        return (float(e), float(n), float(u))

    def _velocity_enu(self, vs: VehicleState) -> tuple[float, float, float]:
        if vs.velocity_ned_m_s is None:
            return (0.0, 0.0, 0.0)
        vn, ve, vd = vs.velocity_ned_m_s
        return (float(ve), float(vn), float(-vd))

    # ------------------------------------------------------------------ main

    async def run(self) -> None:
        """Run until cancelled (SIGTERM/SIGINT lead here); shuts down in reverse order."""
        a = self.mission.agent
        notifier = Notifier.from_environ()
        try:
            async with Bus.open(self.opts.bus) as bus:
                self._bus = bus
                vehicle = Vehicle(self.me, on_shutdown=a.on_shutdown)
                self._vehicle = vehicle
                try:
                    await vehicle.connect(
                        self.opts.vehicle_url, timeout_s=self.opts.connect_timeout_s
                    )
                    await vehicle.wait_healthy(timeout_s=self.opts.healthy_timeout_s)
                    self.status = Status.WAITING
                    vehicle.set_idle(True)
                    membership = Membership(bus, self.mission.name, self.me, self.instance,
                                            clock=self._proto_now)
                    self._membership = membership
                    membership.listen(self._on_membership)
                    async with asyncio.TaskGroup() as tg:
                        # Pings come from this loop: a stuck loop stops them, systemd restarts.
                        tg.create_task(notifier.run_watchdog(), name="watchdog")
                        # Subscribed before the token is out: the peers answer the token with
                        # their State at once, and Zenoh only sends to subscribers it knows.
                        tg.create_task(self._receive(bus), name="receive")
                        tg.create_task(self._receive_states(bus), name="states")
                        tg.create_task(membership.run(), name="membership")
                        tg.create_task(self._notify_ready(membership, notifier), name="ready")
                        tg.create_task(self._publish_state(bus), name="state")
                        tg.create_task(self._lifecycle(vehicle), name="lifecycle")
                        tg.create_task(self._tick(), name="tick")
                        tg.create_task(self._heal(bus, membership), name="heal")
                finally:
                    notifier.stopping(f"{self.me}: stopping")
                    self.status = Status.STOPPING
                    if self._plan_task is not None:
                        self._plan_task.cancel()
                    with contextlib.suppress(Exception):
                        await asyncio.wait_for(vehicle.close(), 5.0)
        finally:
            notifier.close()
            self.events.close()

    async def _notify_ready(self, membership: Membership, notifier: Notifier) -> None:
        """READY=1 once the vehicle is healthy and this UAV's token is out; then a status line."""
        await membership.started()
        notifier.ready(f"{self.me}: waiting for the launch")
        while True:
            await asyncio.sleep(2.0)
            cur = self.machine.current
            epoch = f"epoch {cur.epoch}" if cur is not None else "no epoch"
            notifier.status(f"{self.me}: {self.status.value}, {epoch}, "
                            f"{len(membership.live)} live")

    # ------------------------------------------------------------------ inputs

    def _on_membership(self, event: MembershipEvent) -> None:
        self._drain_states()  # what the peer said before it came or went comes first
        self._answers_until_s = time.monotonic() + _ANSWER_S
        self._drain_wake.set()  # the fast rate from now, not after the idle period under way
        kind = {"join": "member_joined", "loss": "member_lost", "duplicate": "duplicate_id"}
        self.events.emit(kind[event.kind], uav=event.uav)
        if event.kind == "duplicate":
            log.error("%s: two agents claim UAV id %s: it takes no part in planning until one "
                      "leaves", self.me, event.uav)
        if event.kind == "join":
            self._joined_s[event.uav] = self._proto_now()
        if event.kind == "loss" and event.uav in self.last_commit:
            self.ghosts[event.uav] = self.last_commit[event.uav]
        # A join keeps the ghost: the UAV flies that plan until it is a member (see _adopt).
        if event.kind == "loss":
            self.peers.pop(event.uav, None)
        if event.kind == "join" and event.uav != self.me and self.status is not Status.STARTING:
            # The joiner decides from the peers' States whether the swarm is flying (it joins
            # from the ground) or not (it waits for the launch): tell it now, not in a period.
            self._publish(keys.Topic.STATE, self._state_message())
        self._launch_inputs.set()
        self._feed_live()

    def _silent_peers(self, since_s: float, idle_since_s: float) -> list[str]:
        """Peers with a live token but no State since ``since_s`` (or since they joined);
        ``idle_since_s`` for a peer whose last State said it is idle (it publishes less)."""
        live = self._membership.live if self._membership is not None else frozenset()
        silent = []
        for uav in live - {self.me}:
            if self._duplicated(uav):
                continue  # heard, but its States are not taken: whose would they be?
            peer = self.peers.get(uav)
            heard_s = max(peer.received_s if peer is not None else -math.inf,
                          self._joined_s.get(uav, -math.inf))
            idle = peer is not None and peer.state.status in _IDLE
            if heard_s < (idle_since_s if idle else since_s):
                silent.append(uav)
        return sorted(silent)

    async def _heal(self, bus: Bus, membership: Membership) -> None:
        """Reopen the Zenoh session when a peer's token is live but its State stopped coming,
        when peers follow the epochs of an announcer whose token this agent does not see,
        when this agent hears State from a UAV without a token, or when announcements keep
        leaving this UAV out: each is a link that works one way only, or not at all.

        A token without traffic is a transport that Zenoh left half-open (seen after a peer was
        frozen for longer than the lease, see :meth:`agent.swarm.bus.Bus.reopen`): that peer and
        this agent cannot hear each other, and neither would notice. A live agent publishes
        State at ``state_rate_hz``; silence for ``3 lease + 5 periods`` is not load (for an
        idle peer, which publishes every ``_IDLE_STATE_PERIOD_S``: 3 lease + 2 such periods).
        The check restarts its clock after this process itself stalled (SIGSTOP), since then every
        peer looks silent until its next State arrives.
        """
        a = self.mission.agent
        silent_s = 3 * a.lease_s + 5 / a.state_rate_hz
        idle_silent_s = max(silent_s, 3 * a.lease_s + 2 * _IDLE_STATE_PERIOD_S)
        period_s = 0.5
        last_check = baseline = last_heal = self._proto_now()
        unseen_since: dict[str, float] = {}
        while True:
            await asyncio.sleep(period_s)
            now = self._proto_now()
            if now - last_check > 2 * period_s + 0.5:
                baseline = now  # this process was stalled: give the peers time to be heard
            last_check = now
            silent = self._silent_peers(now - silent_s, now - idle_silent_s)
            # The other way round: peers follow an announcer whose token is not seen here.
            live = membership.live
            fresh = [(u, p.state.epoch_announcer) for u, p in self.peers.items()
                     if now - p.received_s <= silent_s]
            unseen = unseen_announcers(fresh, live, self.me)
            # ... or this agent hears a UAV whose token it does not see.
            unseen |= {u for u, _ in fresh if u not in live and not self._duplicated(u)}
            unseen_since = {u: unseen_since.get(u, now) for u in unseen}
            unseen = {u for u, t in unseen_since.items() if now - t >= silent_s}
            # ... or announcers keep leaving this UAV out (they do not see its token).
            if self.status in _READY and self._excluded_s is not None \
                    and now - self._excluded_s >= silent_s and not self._duplicated(self.me):
                unseen.add(self.me)
            if not (silent or unseen) or now - last_heal < _HEAL_COOLDOWN_S \
                    or now - baseline < silent_s:
                continue
            last_heal = now
            log.warning("%s: no State from %s, peers follow unseen %s, for %.1f s: "
                        "reopening Zenoh", self.me, ", ".join(silent) or "-",
                        ", ".join(sorted(unseen)) or "-", silent_s)
            self.events.emit("bus_reopened", silent=silent, unseen=sorted(unseen))
            unseen_since.clear()
            self._excluded_s = None
            try:
                await bus.reopen()
                await membership.resync()
            except BusError as exc:
                log.error("%s: %s", self.me, exc)
            baseline = self._proto_now()

    def _participants(self) -> set[str]:
        """Live UAVs at cruise altitude: the members of the next epoch."""
        live = self._membership.live if self._membership is not None else frozenset()
        dup = self._membership.duplicates if self._membership is not None else frozenset()
        return {
            u for u in live
            if u != self.me and u not in dup and u in self.peers
            and self.peers[u].state.status in _READY
        }

    def _duplicated(self, uav: str) -> bool:
        """Two agents claim ``uav`` (two liveliness tokens): nobody plans with it, and if it
        is this UAV's id, this agent neither announces, adopts, launches nor uploads."""
        return self._membership is not None and uav in self._membership.duplicates

    def _feed_live(self) -> None:
        if self.status not in _READY:
            return
        self._act(self.machine.notify_live(self._participants(), self._proto_now()))

    async def _receive(self, bus: Bus) -> None:
        """Announcements, digests, commits and the go, each handled as it arrives."""
        m = self.mission.name
        sub = bus.subscribe(*(keys.topic_all(m, t) for t in _AT_ONCE), keys.go(m))
        async for key, payload in sub:
            self._accept(key, payload)

    async def _receive_states(self, bus: Bus) -> None:
        """Peers' States, drained from a Zenoh ring every ``_TICK_S`` (``_IDLE_DRAIN_S`` while
        idle) instead of one Python callback and loop wake-up per sample: at 20 UAVs in flight
        each agent receives 95 States a second. Membership events drain it first, so a State
        is never handled after the loss or join that followed it, and for ``_ANSWER_S`` after
        one it is drained at the fast rate: peers answer a new token with their State at once,
        and the launch waits for those answers."""
        self._states = bus.mailbox(keys.topic_all(self.mission.name, keys.Topic.STATE),
                                   capacity=_STATE_RING)
        try:
            while True:
                self._drain_states()
                slow = self._state_idle() and time.monotonic() >= self._answers_until_s
                self._drain_wake.clear()
                with contextlib.suppress(TimeoutError):
                    async with asyncio.timeout(_IDLE_DRAIN_S if slow else _TICK_S):
                        await self._drain_wake.wait()
        finally:
            self._states.close()
            self._states = None

    def _drain_states(self) -> None:
        if self._states is not None:
            for key, payload in self._states.drain():
                self._accept(key, payload)

    def _accept(self, key: str, payload: bytes) -> None:
        msg = self.decoder.decode(key, payload)
        if msg is None:
            rejected = self.decoder.last_rejection
            self.events.emit("dropped", reason="invalid",
                             why=str(rejected.reason) if rejected is not None else "",
                             key=key[-64:])
            return
        self._on_message(msg)

    def _on_message(self, msg: object) -> None:
        now = self._proto_now()
        if isinstance(msg, Go):
            if not self.go_received:
                self.go_received = True
                self.events.emit("go_received")
                self._launch_inputs.set()
            return
        if isinstance(msg, State):
            if msg.uav == self.me:
                if msg.instance != self.instance:
                    self.events.emit("duplicate_id", uav=msg.uav)
                return
            if self._duplicated(msg.uav):
                return  # whose State is it? Neither is planned with (nor raises epochs)
            was_ready = msg.uav in self._participants()
            before = self.peers.get(msg.uav)
            if before is not None and before.state.vehicle_link_up != msg.vehicle_link_up:
                self.events.emit("peer_vehicle_link", uav=msg.uav, up=msg.vehicle_link_up)
            if before is None or before.state.status != msg.status:
                self._launch_inputs.set()  # a new peer, or one that took off (swarm flying)
            self.peers[msg.uav] = _Peer(msg, now)
            if self.status in _READY:
                self._act(self.machine.notify_state(msg, now))
                if was_ready != (msg.uav in self._participants()):
                    self._feed_live()
                if self._hover_across_own(msg.uav, now):
                    log.info("%s: %s hovers off its plan across the own: replanning", self.me,
                             msg.uav)
                    self.events.emit("peer_off_plan", uav=msg.uav)
                    self._force_replan = True
                    self._round_changed.set()
            return
        if isinstance(msg, PlanCommit):
            if msg.uav == self.me:
                return
            known = self.last_commit.get(msg.uav)
            newer = known is None or (msg.epoch, msg.revision) > (known.epoch, known.revision)
            if self._duplicated(msg.uav):  # an obstacle (as a non-member), never a member's
                if newer:
                    self.last_commit[msg.uav] = msg
                self.events.emit("dropped", reason="duplicate_id", uav=msg.uav)
                return
            actions = self.machine.notify_commit(msg, now) if self.status in _READY else []
            if newer and not any(isinstance(a, Drop) for a in actions):
                # a late or replayed (stale-epoch) commit must not become the peer's obstacle
                self.last_commit[msg.uav] = msg
                self.commit_log.record(msg, now)
                if self._non_member_conflicts(msg):
                    log.info("%s: %s (not in this epoch) committed across the own plan: "
                             "replanning", self.me, msg.uav)
                    self._force_replan = True
            if self.status in _READY:
                self._act(actions)
                self._round_changed.set()
            return
        if self.status not in _READY:
            return
        sender = msg.announcer if isinstance(msg, EpochAnnounce) else getattr(msg, "uav", "")
        if self._duplicated(sender) or self._duplicated(self.me):
            self.events.emit("dropped", reason="duplicate_id", uav=sender)
            return
        if isinstance(msg, EpochAnnounce):
            if msg.announcer != self.me:
                actions = self.machine.notify_announce(msg, now)
                left_out = any(isinstance(a, Drop) and a.reason is RejectReason.NOT_MEMBER
                               for a in actions)
                live = self._membership.live if self._membership is not None else frozenset()
                if left_out and self._excluded_s is None and msg.announcer in live \
                        and not self._duplicated(msg.announcer):
                    self._excluded_s = now  # a newer epoch without this UAV (see _heal)
                self._act(actions)
        elif isinstance(msg, AllocationDigest) and msg.uav != self.me:
            self._act(self.machine.notify_digest(msg, now))

    # ------------------------------------------------------------------ protocol actions

    def _act(self, actions: Sequence[Action]) -> None:
        for action in actions:
            if isinstance(action, AnnounceDue):
                if not self._duplicated(self.me):
                    self._announce(action)
            elif isinstance(action, Adopt):
                self._adopt(action)
            elif isinstance(action, Republish):
                self._publish(keys.Topic.EPOCH, action.announce)
            elif isinstance(action, Replan):
                self._round_changed.set()
            elif isinstance(action, DigestMismatch):
                log.error("%s: epoch %d digest of %s differs", self.me, action.epoch, action.uav)
                self.events.emit("digest_mismatch", epoch=action.epoch, uav=action.uav)
            elif isinstance(action, Drop):
                self.events.emit("dropped", reason=str(action.reason))

    def _publish(self, topic: keys.Topic, msg: State | EpochAnnounce | AllocationDigest
                 | PlanCommit) -> None:
        if self._bus is not None:
            self._bus.publish(keys.uav_key(self.mission.name, topic, self.me), encode(msg))

    def _snapshot(self, uav: str, ahead_s: float) -> MemberSnapshot | None:
        """Where ``uav`` will be ``ahead_s`` protocol seconds from now, from its latest State."""
        now = self._proto_now()
        if uav == self.me:
            vs = self._vehicle.state if self._vehicle is not None else None
            pos = self._enu(vs) if vs is not None else None
            if vs is None or pos is None:
                return None
            # a silent link freezes the last sample: dead-reckon over its age as for a peer
            age = max(0.0, time.monotonic() - vs.position_time_s) if vs.position_time_s > 0 \
                else 0.0
            vel, airborne = self._velocity_enu(vs), vs.in_air
        else:
            peer = self.peers.get(uav)
            if peer is None:
                return None
            pos, vel = peer.state.position_enu, peer.state.velocity_enu
            age, airborne = now - peer.received_s, pos[2] > _AIRBORNE_UP_M
            if peer.state.status in _IDLE:
                # It hovers (or waits): an idle State can be an idle period old, and the
                # velocity it carries was the vehicle's at a status change, not since.
                vel = (0.0, 0.0, 0.0)
        dt = (ahead_s + age) * self.clock.speedup
        predicted = (pos[0] + vel[0] * dt, pos[1] + vel[1] * dt, pos[2])
        flying = self.last_commit.get(uav)
        return MemberSnapshot(uav, predicted, vel, airborne,
                              flying.channel if flying is not None else "")

    def _announce(self, due: AnnounceDue) -> None:
        snaps: dict[str, MemberSnapshot] = {}
        for uav in due.members:
            snap = self._snapshot(uav, due.start_in_s)
            if snap is None:
                return  # a member's state is missing: the machine asks again at the next poll
            snaps[uav] = snap
        announce = due.build(snaps)
        self._publish(keys.Topic.EPOCH, announce)
        self._act(self.machine.notify_announce(announce, self._proto_now()))

    def _adopt(self, adopt: Adopt) -> None:
        ann = adopt.announce
        self._excluded_s = None
        self._state_busy.set()  # peers see the new digest at the full rate
        for uav in ann.members:
            self.ghosts.pop(uav, None)  # a member again: its commits count from now on
        decision = decide(self.mission, ann)
        self.decision = decision
        self._departure_epoch = is_departure_epoch(ann)
        self._departed = not self._departure_epoch
        self.digest = decision.digest
        self.events.emit("epoch", epoch=ann.epoch, members=list(ann.members),
                         announcer=ann.announcer)
        self.events.emit("allocation", epoch=ann.epoch, digest=decision.digest,
                         channel=decision.allocation[self.me],
                         allocation=decision.allocation, objective=decision.objective)
        self._publish(keys.Topic.ALLOC, AllocationDigest(
            ann.epoch, self.me, decision.digest, tuple(sorted(decision.allocation.items()))))
        self._act(self.machine.set_own_digest(decision.digest))
        # Ghosts and old plans move onto the new epoch's plan clock only when used.
        if self._plan_task is not None:
            self._plan_task.cancel()
        self._force_replan = False
        self._discarded = False
        self._escape_deadlines = {}  # deadlines on the old epoch's plan clock
        self._plan_task = asyncio.get_running_loop().create_task(
            self._plan_round(adopt.round, decision), name=f"plan-e{ann.epoch}")

    def _conflicts(self, own: PlanCommit, other: PlanCommit) -> bool:
        """A higher-priority commit that eats half the planning margin forces a replan."""
        return commits_conflict(own, other, self._replan_distance_m())

    def _replan_distance_m(self) -> float:
        """Closer than this to the own plan makes it replan: d_s + half the planning margin.

        Plans keep d_s plus ``separation_margin_m``, which the vehicles' tracking error on
        the way (accelerating from a hover, cutting corners) uses up. Judged at d_s only, a
        higher plan that came to 21.5 m of this one's was left alone, and the two flew 18.5 m
        apart at speedup 1; half the margin keeps the replan rule (one per higher commit).
        """
        return self.mission.scene.safe_distance_m + 0.5 * self.mission.planner.separation_margin_m

    # ------------------------------------------------------------------ planning

    def _obstacles(self, rnd: PlanningRound, from_s: float) -> list[Trajectory]:
        """Higher-priority commits of this epoch (or their latest older one) and the ghosts,
        from ``from_s`` on (the own departure) on the current plan clock."""
        return [clip_from(t, from_s) for t in self._obstacles_all(rnd)]

    def _check_from(self, depart_s: float) -> float:
        """From when separation is checked: a moving UAV is on its previous plan until
        ``depart_s``; one that hovers or sits on the ground is at the start from now on."""
        now = max(0.0, self._plan_now())
        return max(now, depart_s) if self._speed_m_s() > 1.0 else now

    def _obstacles_all(self, rnd: PlanningRound) -> list[Trajectory]:
        """Higher-priority commits, and the latest commit of every non-member: a ghost, or a
        live UAV in another epoch (a partial mesh after a freeze: it does not plan around
        this epoch's members, so they keep clear of it for all time)."""
        current = {c.uav: c for c in rnd.constraints()}
        return [commit_trajectory(c, self._commit_shift(c))
                for c in lasting_commits(rnd.members, self.me, current, self.last_commit)]

    def _hover_across_own(self, uav: str, now_s: float) -> bool:
        """Whether lower-priority ``uav`` hovers off its plan near the own remaining path.

        Prioritised planning has no rule for it (a lower UAV never makes a higher one replan),
        so this is one more replan trigger, rate-limited like the deviation replan: at most
        one per peer every ``_DEVIATION_COOLDOWN_S``.
        """
        cur, own = self.machine.current, self.own
        if cur is None or own is None or self.arrived or self.me not in cur.members \
                or uav not in cur.members[cur.members.index(self.me) + 1:] \
                or now_s - self._hover_replans_s.get(uav, -math.inf) < _DEVIATION_COOLDOWN_S:
            return False
        held = self._hovering_off_plan([uav])
        if not held:
            return False
        from_s = max(self._plan_now(), own.depart_s)
        d_m, _ = min_separation(clip_from(own, from_s), held[0])
        if d_m >= self._replan_distance_m():
            return False
        self._hover_replans_s[uav] = now_s
        return True

    def _non_member_conflicts(self, commit: PlanCommit) -> bool:
        """Whether a non-member's new commit comes within d_s of the own plan (it will not
        replan around this UAV, so this UAV must replan around it)."""
        cur, own = self.machine.current, self.own
        if cur is None or own is None or commit.uav in cur.members or self.status not in _READY:
            return False
        theirs = commit_trajectory(commit, self._commit_shift(commit))
        from_s = max(self._plan_now(), own.depart_s)
        d_m, _ = min_separation(clip_from(own, from_s), clip_from(theirs, from_s))
        return d_m < self.mission.scene.safe_distance_m

    def _commit_shift(self, c: PlanCommit) -> float:
        """Shift of a commit's times onto the current plan clock [mission s].

        Exact for epochs this agent adopted; otherwise from where the UAV's latest State put
        it on that plan (:func:`agent.protocol.horizon.align_shift`), or 0 without one.
        """
        cur = self.machine.current
        if cur is None or c.epoch == cur.epoch:
            return 0.0
        offset = self.machine.plan_offset_s(c.epoch)
        if offset is not None:
            return offset * self.clock.speedup
        peer = self.peers.get(c.uav)
        if peer is None:
            return 0.0
        seen_plan_s = (peer.received_s - self.machine.plan_starts_s[cur.epoch]) \
            * self.clock.speedup
        return align_shift(commit_trajectory(c), peer.state.position_enu, seen_plan_s)

    def _flight_shift(self, c: PlanCommit) -> float:
        """Like ``_commit_shift``, but for a peer seen moving, from where its latest State puts
        it on the commit: a vehicle that lags its schedule (late upload, slow start) flies the
        same path later than the commit says, and that is what it will fly until it reacts."""
        peer, cur = self.peers.get(c.uav), self.machine.current
        if peer is None or cur is None or not peer.state.vehicle_link_up \
                or math.hypot(*peer.state.velocity_enu[:2]) <= 1.0 \
                or self._proto_now() - peer.received_s > 1.0:
            return self._commit_shift(c)
        seen_plan_s = (peer.received_s - self.machine.plan_starts_s[cur.epoch]) \
            * self.clock.speedup
        base = self._commit_shift(c)
        return base + align_shift(commit_trajectory(c, base), peer.state.position_enu,
                                  seen_plan_s)

    def _reaction_set(self, rnd: PlanningRound, from_s: float) -> list[Trajectory]:
        """What the lower-priority members fly while they react to a plan started now, as
        obstacles from ``from_s`` up to now + the reaction horizon (module docs)."""
        a = self.mission.agent
        if a.reaction_horizon_s <= 0.0:
            return []  # turned off: prioritised planning as before
        horizon_s = horizon_mission_s(a.reaction_horizon_s, self.clock.speedup, _LEAD_S)
        now = self._proto_now()
        flights = [
            (c, self._flight_shift(c))
            for uav in rnd.members[rnd.rank + 1:]
            for c in self.commit_log.flying(uav, now, a.reaction_horizon_s)
        ]
        until_s = max(self._plan_now(), 0.0) + horizon_s
        return reaction_obstacles(flights, from_s, until_s) + self._hovering_off_plan(
            rnd.members[rnd.rank + 1:]) + self._still_at_start(rnd, from_s)

    def _still_at_start(self, rnd: PlanningRound, from_s: float) -> list[Trajectory]:
        """In a departure epoch, the lower-priority members that have not planned yet, held at
        their starts until the hold's deadline: they leave only after this UAV has committed
        (:mod:`agent.protocol.departure`), so a plan that passes a start would pass them
        hovering."""
        decision = self.decision
        if not self._departure_epoch or decision is None or decision.epoch != rnd.epoch:
            return []
        commits = rnd.commits()
        until_s = max(self._plan_now(), 0.0) + HOLD_MAX_S * self.clock.speedup
        alt = self.mission.scene.cruise_altitude_m
        return [Trajectory(uav, np.array([[*decision.positions[uav], alt]] * 2), speed_m_s=1.0,
                           depart_s=from_s, until_s=until_s)
                for uav in rnd.members[rnd.rank + 1:] if uav not in commits]

    def _hovering_off_plan(self, uavs: Sequence[str]) -> list[Trajectory]:
        """Those of ``uavs`` that hover away from their latest commit, held where they are
        (:func:`agent.protocol.horizon.hovering_off_plan`); only in flight and from fresh States."""
        now_s, plan_now = self._proto_now(), self._plan_now()
        if plan_now < 0.0:
            return []  # before the epoch's departure everybody hovers at its plan's start
        out = []
        for uav in uavs:
            peer, commit = self.peers.get(uav), self.last_commit.get(uav)
            speed_m_s = math.hypot(*peer.state.velocity_enu[:2]) if peer is not None else 0.0
            if peer is None or commit is None or now_s - peer.received_s > _HOVER_STATE_AGE_S \
                    or not peer.state.vehicle_link_up or speed_m_s > HOVER_SPEED_M_S:
                continue  # (moving: it flies; this runs for every State of a lower peer)
            expected = [float(x) for x in commit_trajectory(
                commit, self._commit_shift(commit)).position_at(plan_now)]
            held = hovering_off_plan(uav, expected, peer.state.position_enu, speed_m_s,
                                     self.mission.agent.deviation_margin_m, plan_now)
            if held is not None:
                out.append(held)
        return out

    def _gate_obstacles(self, rnd: PlanningRound, from_s: float) -> list[Trajectory]:
        """What the safety gate checks: the planner's obstacles now, and the lower-priority
        flights the own latest plan was made against."""
        out = self._obstacles(rnd, from_s)
        own = rnd.own
        if own is None:
            return out
        if self._parked is not None and self._parked[:2] == (rnd.epoch, own.revision):
            out += [clip_from(t, from_s) for t in self._parked[2]]
        if self._escape is not None and self._escape[:2] == (rnd.epoch, own.revision):
            out = escape_obstacles(out, self._escape[2], self._escape[3])
        if self._reaction is not None and self._reaction[:2] == (rnd.epoch, own.revision):
            out += [clip_from(t, from_s) for t in self._reaction[2] if t.until_s > from_s]
        return out

    async def _plan_round(self, rnd: PlanningRound, decision: RoundDecision) -> None:
        """Plan, replan on conflicting higher-priority commits, upload when the plan starts."""
        adopted_s = self._proto_now()
        uploaded_rev: int | None = None
        if self._departing():
            self.events.emit("departure_hold", epoch=rnd.epoch)
        try:
            while True:
                if await self._link_back():
                    # What was planned before the loss is not what the vehicle flew meanwhile
                    # (its last mission): plan afresh from where it really is now.
                    self._force_replan = True
                departing = self._departing()
                ready = not departing or self._settled(rnd, with_own=False)
                if (rnd.needs_plan or self._force_replan or rnd.own is None) and ready:
                    before = rnd.own.revision if rnd.own is not None else None
                    await self._plan_once(rnd, decision)
                    if rnd.own is not None and rnd.own.revision != before:
                        uploaded_rev = None  # a new plan; an infeasible replan changes nothing
                all_in = len(rnd.constraints()) == rnd.rank
                waited = self._proto_now() - adopted_s >= _COMMIT_WAIT_S
                until_start_s = -self._plan_now() / self.clock.speedup
                # After a discarded plan the own commit is older than what is known: the gate
                # refuses it again (a UAV retried one refused upload 6 times while hovering).
                due = (rnd.own is not None and uploaded_rev != rnd.own.revision
                       and not self._discarded)
                if due and (all_in or waited) and until_start_s <= 0.0:
                    assert rnd.own is not None
                    hold: Hold = "go" if self._departed else self._departure_hold(rnd, departing)
                    if hold == "late":
                        self._force_replan = True  # its schedule is behind it: from the hover
                    elif hold == "go":
                        revision = rnd.own.revision
                        if await self._upload(rnd):
                            uploaded_rev = revision
                            if not self._departed:
                                self._departed = True
                                self.events.emit(
                                    "departure_release", epoch=rnd.epoch,
                                    held_s=round(self._proto_now() - adopted_s, 3),
                                    settled=departing)
                self._round_changed.clear()
                timeout: float | None = None
                if uploaded_rev is None or rnd.own is None or uploaded_rev != rnd.own.revision:
                    # Commits wake the wait; the poll is for the plan clock's start and the
                    # commit wait. (A zero timeout past the start spun the loop for the whole
                    # commit wait, and so does a departure hold.)
                    timeout = min(_POLL_S * 4, until_start_s) if until_start_s > 0.0 \
                        else _POLL_S * 4
                if self._force_replan:
                    timeout = 0.0  # now, not at the next unrelated message
                with contextlib.suppress(TimeoutError):
                    async with asyncio.timeout(timeout):
                        await self._round_changed.wait()
        except asyncio.CancelledError:
            raise
        except Exception:
            log.exception("%s: planning round %d failed", self.me, rnd.epoch)
            self.events.emit("plan_failed", epoch=rnd.epoch)

    def _departing(self) -> bool:
        """Whether this UAV hovers in a departure epoch, not sent on its way yet, and within
        the hold's deadline (:mod:`agent.protocol.departure`)."""
        return (not self._departed and self._speed_m_s() <= HOVER_SPEED_M_S
                and self._plan_now() / self.clock.speedup < HOLD_MAX_S)

    def _settled(self, rnd: PlanningRound, with_own: bool) -> bool:
        """Whether the higher-priority prefix (and, ``with_own``, the own commit) has settled."""
        commits = rnd.commits()
        chain = [commits.get(u) for u in rnd.higher] + ([rnd.own] if with_own else [])
        return settled(chain, self.mission.scene.safe_distance_m)

    def _departure_hold(self, rnd: PlanningRound, settle: bool) -> Hold:
        """:func:`agent.protocol.departure.hold_decision` for the own commit, now (``settle``:
        within a departure's hold)."""
        own = rnd.own
        assert own is not None
        joins = not settle or self._settled(rnd, with_own=True)
        behind_s = self._plan_now() - (own.depart_s - self._spin_up_s())
        return hold_decision(settle, joins, behind_s, _HOLD_LATE_S * self.clock.speedup)

    async def _link_back(self) -> bool:
        """Wait while the vehicle link is down; True when it was down.

        Meanwhile the position is stale and an upload cannot land, so the agent neither plans
        nor uploads: its vehicle flies its last mission, which the peers keep as this UAV's
        commit (its State says ``vehicle_link_up`` false).
        """
        vehicle = self._vehicle
        if vehicle is None or vehicle.state.link_ok:
            return False
        log.warning("%s: vehicle link down: no planning until it is back", self.me)
        while not vehicle.state.link_ok:
            await asyncio.sleep(_POLL_S)
        return True

    def _departure(
        self, decision: RoundDecision
    ) -> tuple[tuple[float, float], float, tuple[float, float] | None]:
        """Where the next plan starts, when on the current epoch's plan clock, and the
        vehicle's velocity then (None from a hover: the plan's first waypoint is no turn).

        Before the epoch's plan takes effect that is the announced snapshot at t = 0; after,
        where the vehicle will be ``_REPLAN_AHEAD_S`` from now. From a hover the vehicle needs
        v/(2a) longer than the constant-speed schedule, so departure is moved by that much.
        """
        now = self._plan_now()
        vs = self._vehicle.state if self._vehicle is not None else None
        v = self._velocity_enu(vs) if vs is not None else (0.0, 0.0, 0.0)
        moving = math.hypot(v[0], v[1]) > 1.0
        if now < 0.0:
            start, depart_s = decision.positions[self.me], 0.0
            moving = moving and decision.airborne.get(self.me, False)
        else:
            ahead_s = self._replan_ahead_s()
            snap = self._snapshot(self.me, ahead_s)
            assert snap is not None
            start = (snap.position_enu[0], snap.position_enu[1])
            depart_s = now + ahead_s * self.clock.speedup
        if not moving:
            depart_s += self._spin_up_s()
        return start, depart_s + self._climb_s(), (v[0], v[1]) if moving else None

    def _spin_up_s(self) -> float:
        """How much later than from cruise speed a plan from a hover is flown: v/(2a) [s]."""
        return self.mission.scene.speed_m_s / (2 * _ACCEL_M_S2)

    def _replan_ahead_s(self) -> float:
        """How far ahead of now a replan in flight starts [s, wall] (``_REPLAN_AHEAD_S``)."""
        slowest_s = max(self._plan_walls, default=0.0)
        return min(_REPLAN_AHEAD_MAX_S, max(_REPLAN_AHEAD_S, _AHEAD_PER_PLAN * slowest_s))

    def _climb_s(self) -> float:
        """How long until the vehicle is at cruise altitude, if it is not yet [mission s]."""
        vs = self._vehicle.state if self._vehicle is not None else None
        cruise = self.mission.scene.cruise_altitude_m
        if vs is None or (vs.in_air and vs.relative_altitude_m >= cruise - _ALT_TOLERANCE_M):
            return 0.0
        climbed = vs.relative_altitude_m if vs.in_air and math.isfinite(vs.relative_altitude_m) \
            else 0.0
        return max(0.0, cruise - climbed) / _CLIMB_M_S + (0.0 if vs.in_air else _SPOOL_UP_S)

    def _speed_m_s(self) -> float:
        vs = self._vehicle.state if self._vehicle is not None else None
        if vs is None:
            return 0.0
        v = self._velocity_enu(vs)
        return math.hypot(v[0], v[1])

    def _own_telemetry_trusted(self) -> bool:
        """False while the vehicle link is down or just after a resume (stale samples)."""
        vs = self._vehicle.state if self._vehicle is not None else None
        return vs is not None and vs.link_ok and self._proto_now() >= self._settle_until_s

    async def _plan_once(self, rnd: PlanningRound, decision: RoundDecision) -> None:
        scene = self.mission.scene
        first = rnd.own is None
        if self._plan_now() >= 0.0 and not self._own_telemetry_trusted():
            # A replan from a stale position would send the vehicle back to where it was.
            self._force_replan = True
            await asyncio.sleep(_REFUSED_RETRY_S)
            return
        start, depart_s, velocity = self._departure(decision)
        self._force_replan = False
        target = decision.targets[self.me]
        channel = channel_constraint(self.mission, scene.channel(decision.allocation[self.me]),
                                     start)
        if math.dist(start, target) <= _ARRIVED_M:
            parked = np.array([[*target, scene.cruise_altitude_m]] * 2)
            self._commit(rnd, decision, Trajectory(self.me, parked, speed_m_s=scene.speed_m_s,
                                                   depart_s=depart_s), 0.0)
            if self.arrived:  # at the target of this plan too (sim waits for it after a plan)
                self.events.emit("target_reached", uav=self.me, epoch=rnd.epoch)
            return
        task = own_task(decision, self.me, start, depart_s, velocity)
        from_s = self._check_from(depart_s)
        others = self._obstacles(rnd, from_s)
        planned_against = {c.uav: c.revision for c in rnd.constraints()}
        lower = self._reaction_set(rnd, from_s)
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
        may_wait = self._departing()
        t0 = time.perf_counter()
        result = await asyncio.to_thread(
            plan_own, scene, task, channel, [*others, *lower], self.mission.planner, seed,
            may_wait=may_wait)
        if result.trajectory is None and lower:
            log.info("%s: infeasible with the lower-priority flights; planning without them",
                     self.me)
            self.events.emit("horizon_relaxed", epoch=rnd.epoch,
                             uavs=sorted({o.uav_id for o in lower}), reason="infeasible")
            lower = []
            result = await asyncio.to_thread(
                plan_own, scene, task, channel, others, self.mission.planner, seed,
                may_wait=may_wait)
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
                    [*escape_obstacles(others, escape, open_s), *lower], self.mission.planner,
                    seed, may_wait=may_wait)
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
        stale = sorted(c.uav for c in newer
                       if plan_conflicts(plan, c, scene.safe_distance_m))
        if stale:
            log.info("%s: plan crossed by newer commits of %s: planning again", self.me, stale)
            self.events.emit("plan_discarded", epoch=rnd.epoch, uavs=stale)
            self._force_replan = True
            self._discarded = True
            return
        self._commit(rnd, decision, plan, plan_time_s)
        assert rnd.own is not None
        self._reaction = (rnd.epoch, rnd.own.revision, tuple(lower))
        self._parked = (rnd.epoch, rnd.own.revision, tuple(at_slots))
        self._escape = (rnd.epoch, rnd.own.revision, tuple(escape), open_s)
        if any(self._conflicts(rnd.own, c) for c in newer):
            self._force_replan = True

    def _commit(self, rnd: PlanningRound, decision: RoundDecision, traj: Trajectory,
                plan_time_s: float) -> None:
        wps = tuple((float(p[0]), float(p[1]), float(p[2])) for p in traj.waypoints)
        commit = rnd.commit(decision.allocation[self.me], wps, traj.speed_m_s, traj.depart_s)
        self._discarded = False
        self._own = (traj, rnd.epoch)
        self.last_commit[self.me] = commit
        self._publish(keys.Topic.PLAN, commit)
        self.events.emit(
            "plan", epoch=rnd.epoch, uav=self.me, revision=commit.revision,
            channel=commit.channel, waypoints_enu=[list(w) for w in wps],
            speed_m_s=traj.speed_m_s, depart_s=traj.depart_s,
            target_enu=list(decision.targets[self.me]), plan_time_s=round(plan_time_s, 4),
        )

    def _gate(self, traj: Trajectory, cruising: bool, channel: Channel | None,
              obstacles: list[Trajectory], from_s: float, limits: UploadLimits,
              home_amsl_m: float | None) -> tuple[list[str], ApprovedMission | None]:
        """The safety gate on ``traj`` and on what the vehicle will fly of it."""
        flown = _from_just_ahead(traj, _LEAD_S) if cruising else traj
        late_s = self._plan_now() - traj.depart_s
        if cruising and late_s > _LEAD_S:
            # Planning (or a failed upload) took longer than the plan's lead: its start is
            # behind the vehicle now. Fly it from where it is due next, on its own schedule,
            # instead of turning back to the start (seen on a CPU-starved 2-core run).
            flown = clip_from(traj, traj.depart_s + late_s + _LEAD_S)
        findings: list[str] = []
        approved = None
        for candidate in (traj, flown) if flown is not traj else (traj,):
            gate = check_mission(
                self.mission.scene, candidate, channel if candidate is traj else None, obstacles,
                self.mission.origin, home_amsl_m=home_amsl_m,
                limits=limits, separation_from_s=max(from_s, candidate.depart_s)
                if candidate is not traj else from_s,
            )
            findings += [str(f) for f in gate.findings]
            if gate.passed:
                approved = gate.approved()
        return findings, approved

    async def _upload(self, rnd: PlanningRound) -> bool:
        vehicle, traj = self._vehicle, self.own
        assert vehicle is not None and traj is not None and rnd.own is not None
        if traj.length_m < 1e-6 and self.arrived:
            return True  # parked at the target: nothing to fly
        if self._duplicated(self.me) or any(self._duplicated(u) for u in rnd.members):
            self.events.emit("mission_rejected", epoch=rnd.epoch, uav=self.me,
                             reason="duplicate uav id: planned with an agent claiming it")
            await asyncio.sleep(_REFUSED_RETRY_S)
            return False
        start = (float(traj.waypoints[0, 0]), float(traj.waypoints[0, 1]))
        channel = channel_constraint(self.mission, self.mission.scene.channel(rnd.own.channel),
                                     start)
        home = vehicle.state.home
        limits = UploadLimits(max_speed_m_s=self.mission.agent.vehicle_max_speed_m_s,
                              acceptance_radius_m=self.mission.agent.acceptance_radius_m)
        from_s = self._check_from(traj.depart_s)
        obstacles = self._gate_obstacles(rnd, from_s)
        # The whole trajectory is checked; what is flown leaves out its start, where the
        # vehicle is already (in flight it may be a little past it, and turning back to it
        # would stop the vehicle in front of its followers). Separation counts from when the
        # check starts (``from_s``: the own departure, or now), and for what is flown from its
        # first item's time: until then the vehicle flies the plan's first leg, which the
        # whole trajectory's check covers (a phantom hold at the first item refused every
        # plan of a UAV following another closer than d_s plus the lead).
        vs = vehicle.state
        cruising = vs.in_air and vs.relative_altitude_m >= (
            self.mission.scene.cruise_altitude_m - _ALT_TOLERANCE_M)
        # Waypoints bunched just before the target (the snap can leave them) make the vehicle
        # pass them all at speed and stop a braking distance past its target, towards a
        # neighbour's slot: the plan is flown without them when the gate passes that too.
        p = self.mission.planner
        lean = merge_short_legs(traj, p.min_leg_m, p.min_final_leg_m)
        findings: list[str] = []
        approved = None
        for base in (lean, traj) if lean is not traj else (traj,):
            findings, approved = self._gate(base, cruising, channel, obstacles, from_s, limits,
                                            home.alt if home is not None else None)
            if approved is not None and not findings:
                break
        if findings or approved is None:
            reason = "; ".join(findings)
            log.error("%s: safety gate refused epoch %d plan: %s", self.me, rnd.epoch, reason)
            self.events.emit("mission_rejected", epoch=rnd.epoch, uav=self.me, reason=reason)
            self._force_replan = True  # plan again against what is known now, not in a spin
            await asyncio.sleep(_REFUSED_RETRY_S)
            return False
        try:
            if vs.in_air:
                report = await vehicle.replace_mission_in_flight(approved, verify_s=0.5)
            else:
                report = await vehicle.upload(approved)
                await vehicle.arm_and_start()
        except VehicleError as exc:
            log.warning("%s: upload failed: %s", self.me, exc)
            self.events.emit("mission_rejected", epoch=rnd.epoch, uav=self.me, reason=str(exc))
            # The vehicle flew its old mission meanwhile (a timed-out upload lasts seconds):
            # the plan's start is behind it now. Plan afresh from where it is, so that the
            # retry neither turns back nor cuts across to the stale plan (16.9 m seen).
            self._force_replan = True
            await asyncio.sleep(0.2)
            return False
        self.missions_uploaded += 1
        self.arrived = False
        self._set_status(Status.FLYING)
        self.events.emit("mission_accepted", epoch=rnd.epoch, uav=self.me,
                         revision=rnd.own.revision, upload_s=round(report.duration_s, 4),
                         missions_uploaded=self.missions_uploaded)
        return True

    # ------------------------------------------------------------------ lifecycle

    def _launch_due(self) -> bool:
        live = self._membership.live if self._membership is not None else frozenset()
        fleet = {u.id for u in self.mission.fleet}
        a = self.mission.agent
        if self._duplicated(self.me):
            return False  # another agent claims this UAV's id: stay on the ground
        if self.go_received or (fleet and fleet <= live):
            return True
        if self._swarm_flying():
            return True
        waited = self._proto_now() - self.started_s >= a.launch_wait_s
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
            self._set_status(Status.JOINING)
        else:
            await self._climb(vehicle)
            self._set_status(Status.HOLDING)
        self._feed_live()
        await self._fly(vehicle)

    async def _wait_launch_inputs(self, done: Callable[[], bool], timeout_s: float) -> None:
        """Until ``done()`` holds (checked at every launch input, when ``launch_wait_s`` runs
        out, and every ``_LAUNCH_POLL_S`` in case) or ``timeout_s`` has passed [s, wall]."""
        deadline_s = time.monotonic() + timeout_s
        while not done() and time.monotonic() < deadline_s:
            self._launch_inputs.clear()
            wait_s = min(_LAUNCH_POLL_S, max(0.0, deadline_s - time.monotonic()))
            until_wait_s = self.started_s + self.mission.agent.launch_wait_s - self._proto_now()
            if until_wait_s >= 0.0:
                wait_s = min(wait_s, until_wait_s + 0.01)
            with contextlib.suppress(TimeoutError):
                async with asyncio.timeout(wait_s):
                    await self._launch_inputs.wait()

    def _peer_states_known(self) -> bool:
        live = self._membership.live if self._membership is not None else frozenset()
        return all(u in self.peers for u in live if u != self.me)

    def _swarm_flying(self) -> bool:
        return any(p.state.status in _READY - {Status.JOINING} for p in self.peers.values())

    async def _climb(self, vehicle: Vehicle) -> None:
        """Take off over the own start to cruise altitude, through the safety gate."""
        scene = self.mission.scene
        pos = self._enu(vehicle.state)
        assert pos is not None
        climb = Trajectory(self.me, np.array([[pos[0], pos[1], scene.cruise_altitude_m]] * 2),
                           speed_m_s=scene.speed_m_s)
        home = vehicle.state.home
        gate = check_mission(scene, climb, None,
                             [commit_trajectory(c) for u, c in self.last_commit.items()
                              if u != self.me],
                             self.mission.origin, home_amsl_m=home.alt if home else None)
        if not gate.passed:
            reason = "; ".join(str(f) for f in gate.findings)
            self.events.emit("mission_rejected", epoch=0, uav=self.me, reason=reason)
            raise VehicleError(f"{self.me}: take-off refused by the safety gate: {reason}")
        self._set_status(Status.TAKING_OFF)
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
        self.missions_uploaded += 1
        cruise_m = scene.cruise_altitude_m - _ALT_TOLERANCE_M
        while not (vehicle.state.in_air and vehicle.state.relative_altitude_m >= cruise_m):
            await asyncio.sleep(_POLL_S)

    def _note_resume(self, period_s: float) -> None:
        """After a pause of the event loop (the process was stopped), distrust telemetry.

        A tick ``_RESUME_GAP_S`` later than its period was a pause."""
        now = self._proto_now()
        if self._last_tick_s is not None and now - self._last_tick_s > period_s + _RESUME_GAP_S:
            self._settle_until_s = now + _RESUME_SETTLE_S
            self.events.emit("resumed", gap_s=round(now - self._last_tick_s, 3))
        self._last_tick_s = now

    def _set_status(self, status: Status) -> None:
        """Change the status and tell the peers at once (it decides who plans in an epoch)."""
        if status != self.status:
            self.status = status
            self._state_busy.set()
            if self._vehicle is not None:
                self._vehicle.set_idle(status in _IDLE)  # a hovering UAV needs no 10 Hz position
            self._publish(keys.Topic.STATE, self._state_message())

    async def _fly(self, vehicle: Vehicle) -> None:
        """Watch progress: target reached, deviation from the plan, vehicle link."""
        link_up = True
        airborne = False
        cruise_m = self.mission.scene.cruise_altitude_m - _ALT_TOLERANCE_M
        trimmed_s = time.monotonic()
        while True:
            await asyncio.sleep(0.2)
            if time.monotonic() - trimmed_s >= _TRIM_PERIOD_S:
                trimmed_s = time.monotonic()
                release_free_memory()  # the planning rounds' arrays, freed but kept by malloc
            vs = vehicle.state
            if not airborne and vs.in_air and vs.relative_altitude_m >= cruise_m:
                airborne = True
                self.events.emit("airborne")
            if vs.link_ok != link_up:
                link_up = vs.link_ok
                self.events.emit("vehicle_link", up=link_up)
                self._state_busy.set()  # the peers hear of it now, not at the next idle State
            pos = self._enu(vs)
            if pos is None or self.decision is None or self.own is None:
                continue
            target = self.decision.targets.get(self.me)
            if (target is not None and not self.arrived
                    and math.dist(pos[:2], target) <= _ARRIVED_M
                    and reach_after(self.own, self._plan_now(), target)
                    <= self.mission.agent.deviation_margin_m):
                self.arrived = True
                self._set_status(Status.ARRIVED)
                self.events.emit("target_reached", uav=self.me, epoch=self.decision.epoch)
            if airborne and link_up and vs.relative_altitude_m >= cruise_m:
                self._check_deviation(pos)  # not on a stale position while the link is down

    def _check_deviation(self, pos: tuple[float, float, float]) -> None:
        if self.arrived or self.own is None or not self._own_telemetry_trusted() \
                or self._departing():
            return  # (a departure hold keeps the vehicle at its start on purpose)
        now = self._proto_now()
        if now - self._last_deviation_s < _DEVIATION_COOLDOWN_S:
            return
        # Judge the sample against where the plan was when it was taken: a link that went
        # silent (not yet noticed) freezes the position, which is not a deviation.
        vs = self._vehicle.state if self._vehicle is not None else None
        age_s = time.monotonic() - vs.position_time_s if vs is not None else 0.0
        if age_s > _POSITION_STALE_S:
            return
        t = self._plan_now() - max(0.0, age_s) * self.clock.speedup
        if t < self.own.depart_s:
            return
        expected = self.own.position_at(t)
        error_m = float(np.hypot(pos[0] - expected[0], pos[1] - expected[1]))
        if error_m > self.mission.agent.deviation_margin_m:
            self._last_deviation_s = now
            log.info("%s: %.1f m off plan: replanning", self.me, error_m)
            self.events.emit("deviation", uav=self.me, error_m=round(error_m, 2))
            self._force_replan = True
            self._round_changed.set()

    async def _publish_state(self, bus: Bus) -> None:
        period_s = 1.0 / self.mission.agent.state_rate_hz
        while True:
            self._publish(keys.Topic.STATE, self._state_message())
            if not self._state_idle():
                await asyncio.sleep(period_s)
                continue
            # idle: one State per idle period, but the full rate again as soon as not idle
            # (a new status or epoch sets the event; no wake-ups in between)
            self._state_busy.clear()
            with contextlib.suppress(TimeoutError):
                async with asyncio.timeout(_IDLE_STATE_PERIOD_S):
                    await self._state_busy.wait()

    def _state_idle(self) -> bool:
        """Waiting, holding or arrived, and no epoch adopted in the last few seconds."""
        if self.status not in _IDLE:
            return False
        cur = self.machine.current
        if cur is None:
            return True
        since_s = self._proto_now() - self.machine.plan_starts_s.get(cur.epoch, -math.inf)
        return since_s > 3 * _IDLE_STATE_PERIOD_S

    def _state_message(self) -> State:
        vs = self._vehicle.state if self._vehicle is not None else VehicleState()
        pos = self._enu(vs) or (0.0, 0.0, 0.0)
        geo = None
        if vs.position is not None:
            geo = (vs.position.lat, vs.position.lon, vs.position.alt)
        cur = self.machine.current
        self._seq += 1
        battery = vs.battery_remaining_percent
        return State(
            uav=self.me, instance=self.instance, position_enu=pos, geodetic=geo,
            velocity_enu=self._velocity_enu(vs),
            battery_fraction=0.0 if math.isnan(battery) else min(1.0, max(0.0, battery / 100)),
            status=self.status, epoch=cur.epoch if cur is not None else 0,
            digest=self.digest, vehicle_link_up=vs.link_ok, seq=self._seq,
            epoch_announcer=cur.announcer if cur is not None else "",
        )

    async def _tick(self) -> None:
        while True:
            # A pending announcement is polled when it falls due, not up to a period late (a
            # deadline already past was polled and is waiting for something else: no spin).
            period_s = _TICK_S if self.status in _READY else _IDLE_POLL_S
            due_s = self.machine.next_deadline_s() if self.status in _READY else None
            wait_s = period_s if due_s is None else due_s - self._proto_now() + 1e-3
            await asyncio.sleep(wait_s if 0.0 < wait_s < period_s else period_s)
            self._note_resume(period_s)
            # The live set is fed on every tick, not only on events: a duplicated id that
            # resolves (one of two tokens goes) changes the participants without an event.
            # (When ready, feeding it also polls the epoch timers.)
            self._feed_live()


def _from_just_ahead(traj: Trajectory, lead_s: float) -> Trajectory:
    """``traj`` from where it will be ``lead_s`` after departure: the in-flight mission.

    Its first item lies a little ahead on the first leg, so a vehicle that is at (or slightly
    past) the plan's start flies on instead of turning back. Only the first item changes; the
    schedule is the plan's. (Starting at the second waypoint instead made the check treat the
    UAV as waiting there until the plan reached it, a phantom conflict.)
    """
    first_leg_s = float(traj.times()[1] - traj.depart_s)
    if first_leg_s <= 2 * lead_s:
        return traj
    return clip_from(traj, traj.depart_s + lead_s)
