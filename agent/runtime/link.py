"""The swarm link: bus, membership, decoder and epoch machine wired once, for one agent.

Everything a UAV hears from its peers and says to them passes here, and nowhere else:

* in: every sample passes the strict decoder, then the epoch machine; what either rejects is
  dropped, counted (``drops``) and logged as a ``dropped`` event, and never reaches the
  planner. Peers' States are kept with their time of arrival (``peers``), their commits as
  the latest per UAV (``last_commit``, any epoch), the ghosts of lost peers (``ghosts``) and
  the recent commits per epoch (``commit_log``: what a lower-priority member may still fly);
* out: the own State (full rate while busy, one per ``IDLE_STATE_PERIOD_S`` while idle, at
  once on a status or epoch change and on every join), the epoch announcements when this
  agent is the announcer, its digest and its commits;
* health: a transport that Zenoh left half-open is noticed and the session reopened
  (:meth:`SwarmLink._heal`).

What the agent must act on arrives through a :class:`LinkListener` (synchronously, on the
loop): an adopted epoch, a replan trigger, a peer's State or commit, a launch input.
:class:`QueueListener` turns those calls into an event stream for tools and tests.

CPU: States are the only frequent traffic (95 a second at 20 UAVs in flight); they are drained
from a Zenoh ring in batches instead of one loop wake-up per sample. Membership events drain it
first, so a State is never handled after the loss or join that followed it, and for
``ANSWER_S`` after one the ring is drained at the fast rate: peers answer a new token with
their State at once, and the launch waits for those answers.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import time
from collections.abc import Callable, Sequence
from typing import Any

from agent.protocol.epoch import (
    Action,
    Adopt,
    AnnounceDue,
    DigestMismatch,
    Drop,
    EpochMachine,
    EpochParams,
    Replan,
    Republish,
)
from agent.protocol.horizon import CommitLog
from agent.runtime.events import EventLog
from agent.runtime.listener import LinkListener, QueueListener
from agent.runtime.peers import AIRBORNE_UP_M, OwnReport, Peer, dead_reckoning
from agent.swarm import keys
from agent.swarm.bus import Bus, Mailbox, new_instance_id
from agent.swarm.decode import Decoder
from agent.swarm.membership import Membership, MembershipEvent
from agent.swarm.messages import (
    IDLE,
    READY,
    AllocationDigest,
    DropCounter,
    EpochAnnounce,
    Go,
    Limits,
    MemberSnapshot,
    Message,
    PlanCommit,
    RejectReason,
    State,
    Status,
    Vec3,
    encode,
)

__all__ = ["IDLE_STATE_PERIOD_S", "TICK_S", "SwarmLink"]

log = logging.getLogger("agent.runtime.link")

_AT_ONCE = (keys.Topic.EPOCH, keys.Topic.ALLOC, keys.Topic.PLAN)
"""Topics handled as they arrive; States are drained in batches (``_receive_states``)."""
TICK_S = 0.1
"""Epoch timers are polled this often (the machine asks >= 10 Hz; pending announcements are
polled exactly when due, see ``_tick``), and States drained while busy [s, wall]."""
_IDLE_POLL_S = 1.0
"""Tick period while not taking part in rounds (waiting, taking off) [s, wall]."""
IDLE_STATE_PERIOD_S = 2.0
"""State period while idle (waiting, holding, arrived): nothing in it moves but the sequence
number; a change of status, epoch or vehicle link goes out at once, and liveliness does not
depend on it. Every State costs each of 19 peers a Zenoh delivery and a decode
(``python -m bench.idle``, see the README). With 5 s two 20-UAV runs at x1 fell apart
(vehicle links and Zenoh peers lost, load 66-96); the cause is not proven (the announcer
extrapolated idle States up to 5 s old, fixed in ``_snapshot``), so 2 s again [s, wall]."""
_IDLE_DRAIN_S = 0.5
"""States are drained this often while idle: the peers' idle States change nothing but their
sequence numbers, and joins and losses drain at once [s, wall]."""
ANSWER_S = 2.0
"""How long after a join or loss States are drained at the fast rate [s, wall]."""
_STATE_RING = 1024
"""States kept between two drains (the oldest go first): 0.5 s of 100 peers at 20 Hz."""
_MAX_INSTANCES = 8
"""Agent instances remembered per UAV id (duplicate detection)."""
_RESUME_GAP_S = 1.0
"""A tick this much later than its period means the process was stopped [s, wall]."""


class SwarmLink:
    """One agent's side of the swarm protocol over an open :class:`~agent.swarm.bus.Bus`.

    ``run()`` until cancelled. ``status`` says whether this agent takes part in rounds (the
    statuses in :data:`READY`) and how often it publishes its State.
    """

    def __init__(
        self,
        bus: Bus,
        mission: str,
        uav: str,
        *,
        listener: LinkListener,
        own: Callable[[], OwnReport],
        status: Callable[[], Status],
        params: EpochParams | None = None,
        conflicts: Callable[[PlanCommit, PlanCommit], bool] | None = None,
        limits: Limits | None = None,
        commit_check: Callable[[PlanCommit], str | None] | None = None,
        clock: Callable[[], float] = time.monotonic,
        speedup: float = 1.0,
        events: EventLog | None = None,
        state_rate_hz: float = 2.0,
        lease_s: float = 1.0,
        instance: str | None = None,
        on_resume: Callable[[float], None] | None = None,
    ) -> None:
        self.bus = bus
        self.mission = keys.validate_id(mission, "mission")
        self.me = keys.validate_id(uav, "uav id")
        self.instance = instance or new_instance_id()
        self.listener = listener
        self._own = own
        self._status = status
        self._commit_check = commit_check
        self.clock = clock
        self._speedup = speedup
        self.events = events
        self.state_period_s = 1.0 / state_rate_hz
        self.lease_s = lease_s
        self.decoder = Decoder(mission, limits)
        self.drops: DropCounter = self.decoder.drops
        self.machine = (EpochMachine(uav, params) if conflicts is None
                        else EpochMachine(uav, params, conflicts=conflicts))
        self.membership = Membership(bus, mission, uav, self.instance, clock=clock)
        self.membership.listen(self._on_membership)
        self.peers: dict[str, Peer] = {}
        self.last_commit: dict[str, PlanCommit] = {}
        """Latest commit per UAV (the own included), any epoch."""
        self.ghosts: dict[str, PlanCommit] = {}
        """Lost members' last commits: obstacles until they are members again."""
        self.lost_peers: dict[str, Peer] = {}
        """Lost peers' last States: where their vehicles were on their commits when last
        heard of (``Traffic.ghost_shift`` and ``Traffic.lost_hovering``), until they are members
        again."""
        self.commit_log = CommitLog()
        """Recent commits per peer and epoch: what lower-priority members may be flying."""
        self.joined_s: dict[str, float] = {}
        """When each peer's token last appeared [s, protocol clock]."""
        self.excluded_s: float | None = None
        """When an announcement without this UAV arrived, since the last epoch adopted."""
        self.go_received = False
        self._instances: dict[str, set[str]] = {}
        """Agent instances seen per UAV id in States (a second one: a duplicate id)."""
        self._seq = 0
        self._states: Mailbox | None = None
        self._answers_until_s = 0.0
        """Until then States are drained at the fast rate (answers to a token) [s, monotonic]."""
        self._drain_wake = asyncio.Event()
        """Ends the drain loop's wait (a membership event: answers are coming)."""
        self._state_busy = asyncio.Event()
        """Set when this agent may stop being idle (a status, an epoch): State at full rate."""
        self._last_tick_s: float | None = None
        self._on_resume = on_resume
        """Called with the gap [s] when the loop was paused (the process was stopped)."""

    @classmethod
    def standalone(cls, bus: Bus, mission: str, uav: str, position_enu: Vec3 = (0.0, 0.0, 0.0),
                   **options: Any) -> tuple[SwarmLink, QueueListener]:
        """A link whose UAV hovers at ``position_enu`` and takes part in rounds at once, with
        a :class:`QueueListener`: the protocol without a vehicle, for tools and tests."""
        listener = QueueListener()
        report = OwnReport(position_enu, airborne=position_enu[2] > AIRBORNE_UP_M)
        link = cls(bus, mission, uav, listener=listener, own=lambda: report,
                   status=lambda: Status.HOLDING, **options)
        return link, listener

    # ------------------------------------------------------------------ views

    @property
    def ready(self) -> bool:
        """Whether this agent takes part in planning rounds now."""
        return self._status() in READY

    @property
    def duplicate_ids(self) -> frozenset[str]:
        """UAV ids claimed by more than one agent process, by tokens or by States."""
        by_state = {u for u, inst in self._instances.items() if len(inst) > 1}
        return frozenset(by_state) | self.membership.duplicates

    def duplicated(self, uav: str) -> bool:
        """Two agents claim ``uav`` (two liveliness tokens): nobody plans with it, and if it
        is this UAV's id, this agent neither announces, adopts, launches nor uploads."""
        return uav in self.membership.duplicates

    def participants(self) -> set[str]:
        """Live peers that take part in rounds: the members of the next epoch besides this."""
        live, dup = self.membership.live, self.membership.duplicates
        return {u for u in live
                if u != self.me and u not in dup and u in self.peers
                and self.peers[u].state.status in READY}

    def snapshot(self, uav: str, ahead_s: float) -> MemberSnapshot | None:
        """Where ``uav`` will be ``ahead_s`` protocol seconds from now, from its latest State
        (the own from the vehicle)."""
        flying = self.last_commit.get(uav)
        channel = flying.channel if flying is not None else ""
        if uav == self.me:
            own = self._own()
            if own.position_enu is None:
                return None
            # a silent link freezes the last sample: dead-reckon over its age as for a peer
            pos, vel = own.position_enu, own.velocity_enu
            dt = (ahead_s + own.position_age_s) * self._speedup
            return MemberSnapshot(self.me, (pos[0] + vel[0] * dt, pos[1] + vel[1] * dt, pos[2]),
                                  vel, own.airborne, channel)
        peer = self.peers.get(uav)
        if peer is None:
            return None
        return dead_reckoning(peer, self.clock(), ahead_s, self._speedup, channel)

    # ------------------------------------------------------------------ out

    def publish(self, topic: keys.Topic,
                msg: State | EpochAnnounce | AllocationDigest | PlanCommit) -> None:
        self.bus.publish(keys.uav_key(self.mission, topic, self.me), encode(msg))

    def publish_state_now(self) -> None:
        """The own State at once, and the full rate from now (a status or epoch changed)."""
        self._state_busy.set()
        self.publish(keys.Topic.STATE, self._next_state())

    def publish_digest(self, epoch: int, digest: str, allocation: dict[str, str]) -> None:
        """The own allocation digest for ``epoch``, to the peers and to the own machine."""
        self.publish(keys.Topic.ALLOC, AllocationDigest(
            epoch, self.me, digest, tuple(sorted(allocation.items()))))
        self._act(self.machine.set_own_digest(digest))

    def publish_commit(self, commit: PlanCommit) -> None:
        """The own commit (made with the round's ``commit(...)``)."""
        self.last_commit[self.me] = commit
        self.publish(keys.Topic.PLAN, commit)

    def pending(self, participants: set[str]) -> set[str]:
        """Live UAVs that do not take part yet (waiting, taking off, or no State heard): the
        fleet's first epoch waits for them (``EpochParams.first_wait_s``)."""
        return {u for u in self.membership.live
                if u != self.me and not self.duplicated(u)} - participants

    def feed_live(self) -> None:
        """The live set to the machine (only while taking part in rounds), and the live peers
        not ready yet."""
        if self.ready:
            participants = self.participants()
            self._act(self.machine.notify_live(participants, self.clock(),
                                               pending=self.pending(participants)))

    def emit(self, kind: str, **fields: object) -> None:
        if self.events is not None:
            self.events.emit(kind, **fields)

    # ------------------------------------------------------------------ in

    def _on_membership(self, event: MembershipEvent) -> None:
        self._drain_states()  # what the peer said before it came or went comes first
        self._answers_until_s = time.monotonic() + ANSWER_S
        self._drain_wake.set()  # the fast rate from now, not after the idle period under way
        kind = {"join": "member_joined", "loss": "member_lost", "duplicate": "duplicate_id"}
        self.emit(kind[event.kind], uav=event.uav)
        self.listener.on_membership(event)
        if event.kind == "duplicate":
            log.error("%s: two agents claim UAV id %s: it takes no part in planning until one "
                      "leaves", self.me, event.uav)
        if event.kind == "join":
            self.joined_s[event.uav] = self.clock()
        if event.kind == "loss" and event.uav in self.last_commit:
            self.ghosts[event.uav] = self.last_commit[event.uav]
        if event.kind == "loss" and event.uav in self.peers:
            self.lost_peers[event.uav] = self.peers[event.uav]
        # A join keeps the ghost: the UAV flies that plan until it is a member (see the
        # agent's adoption).
        if event.kind == "loss":
            self.peers.pop(event.uav, None)
        if event.kind == "join" and event.uav != self.me and self._status() is not Status.STARTING:
            # The joiner decides from the peers' States whether the swarm is flying (it joins
            # from the ground) or not (it waits for the launch): tell it now, not in a period.
            self.publish(keys.Topic.STATE, self._next_state())
        self.listener.on_launch_input()
        self.feed_live()

    async def _receive(self) -> None:
        """Announcements, digests, commits and the go, each handled as it arrives."""
        m = self.mission
        sub = self.bus.subscribe(*(keys.topic_all(m, t) for t in _AT_ONCE), keys.go(m),
                                 remote_only=True)
        try:
            async for key, payload in sub:
                self.accept(key, payload)
        finally:
            sub.close()

    async def _receive_states(self) -> None:
        """Peers' States, drained from a Zenoh ring every ``TICK_S`` (``_IDLE_DRAIN_S`` while
        idle) instead of one Python callback and loop wake-up per sample."""
        self._states = self.bus.mailbox(keys.topic_all(self.mission, keys.Topic.STATE),
                                        capacity=_STATE_RING, remote_only=True)
        try:
            while True:
                self._drain_states()
                slow = self.state_idle() and time.monotonic() >= self._answers_until_s
                self._drain_wake.clear()
                with contextlib.suppress(TimeoutError):
                    async with asyncio.timeout(_IDLE_DRAIN_S if slow else TICK_S):
                        await self._drain_wake.wait()
        finally:
            self._states.close()
            self._states = None

    def _drain_states(self) -> None:
        if self._states is not None:
            for key, payload in self._states.drain():
                self.accept(key, payload)

    def accept(self, key: str, payload: bytes) -> None:
        """One sample from the bus: decoded strictly, or dropped and counted."""
        msg = self.decoder.decode(key, payload)
        if msg is None:
            rejected = self.decoder.last_rejection
            self.emit("dropped", reason="invalid",
                       why=str(rejected.reason) if rejected is not None else "", key=key[-64:])
            return
        self._on_message(msg)

    def _on_message(self, msg: Message) -> None:
        now = self.clock()
        if isinstance(msg, Go):
            if not self.go_received:
                self.go_received = True
                self.emit("go_received")
                self.listener.on_go(msg)
                self.listener.on_launch_input()
            return
        if isinstance(msg, State):
            self._on_state(msg, now)
            return
        if isinstance(msg, PlanCommit):
            self._on_commit(msg, now)
            return
        if not self.ready:
            return
        sender = msg.announcer if isinstance(msg, EpochAnnounce) else msg.uav
        if self.duplicated(sender) or self.duplicated(self.me):
            self.emit("dropped", reason="duplicate_id", uav=sender)
            return
        if sender == self.me:
            self._sent_as_me(msg)  # the own messages are not delivered back (remote_only)
            return
        if isinstance(msg, EpochAnnounce):
            actions = self.machine.notify_announce(msg, now)
            left_out = any(isinstance(a, Drop) and a.reason is RejectReason.NOT_MEMBER
                           for a in actions)
            if left_out and self.excluded_s is None and msg.announcer in self.membership.live \
                    and not self.duplicated(msg.announcer):
                self.excluded_s = now  # a newer epoch without this UAV (see heal)
            self._act(actions)
        elif isinstance(msg, AllocationDigest):
            self._act(self.machine.notify_digest(msg, now))

    def _sent_as_me(self, msg: Message) -> None:
        """Another process speaks under this UAV's id: dropped and counted, never acted on."""
        self.drops.add(RejectReason.SENDER_MISMATCH)
        self.emit("dropped", reason=str(RejectReason.SENDER_MISMATCH), uav=self.me,
                  type=type(msg).__name__)

    def _on_state(self, msg: State, now: float) -> None:
        seen = self._instances.setdefault(msg.uav, {self.instance} if msg.uav == self.me
                                          else set())
        if msg.instance not in seen and len(seen) < _MAX_INSTANCES:
            seen.add(msg.instance)
            if len(seen) > 1 and msg.uav != self.me:
                self.emit("duplicate_id", uav=msg.uav, instances=sorted(seen))
        if msg.uav == self.me:
            if msg.instance != self.instance:
                self.emit("duplicate_id", uav=msg.uav)
            return  # another process claims our id: it never overwrites the own state
        if self.duplicated(msg.uav):
            return  # whose State is it? Neither is planned with (nor raises epochs)
        if msg.uav not in self.peers and not self._room_for(msg.uav):
            self.drops.add(RejectReason.TOO_MANY)  # made-up ids must not grow memory
            return
        was_ready = msg.uav in self.participants()
        before = self.peers.get(msg.uav)
        if before is not None and before.state.vehicle_link_up != msg.vehicle_link_up:
            self.emit("peer_vehicle_link", uav=msg.uav, up=msg.vehicle_link_up)
        if before is None or before.state.status != msg.status:
            self.listener.on_launch_input()  # a new peer, or one that took off (swarm flying)
        self.peers[msg.uav] = Peer(msg, now)
        if self.ready:
            self._act(self.machine.notify_state(msg, now))
            if was_ready != (msg.uav in self.participants()):
                self.feed_live()
            self.listener.on_peer_state(msg, now)

    def _room_for(self, uav: str) -> bool:
        """A State of a UAV not yet known is kept if it is live, or while there is room."""
        return uav in self.membership.live or len(self.peers) < self.decoder.limits.max_members

    def _on_commit(self, msg: PlanCommit, now: float) -> None:
        if msg.uav == self.me:
            self._sent_as_me(msg)
            return
        known = self.last_commit.get(msg.uav)
        newer = known is None or (msg.epoch, msg.revision) > (known.epoch, known.revision)
        if self.duplicated(msg.uav):  # an obstacle (as a non-member), never a member's
            if newer:
                self.last_commit[msg.uav] = msg
            self.emit("dropped", reason="duplicate_id", uav=msg.uav)
            return
        problem = None if self._commit_check is None else self._commit_check(msg)
        if problem is not None:
            self.drops.add(RejectReason.IMPOSSIBLE_TRAJECTORY)
            self.emit("dropped", reason=str(RejectReason.IMPOSSIBLE_TRAJECTORY), uav=msg.uav)
            log.warning("%s: dropped commit of %s: %s", self.me, msg.uav, problem)
            return
        actions = self.machine.notify_commit(msg, now) if self.ready else []
        accepted = newer and not any(isinstance(a, Drop) for a in actions)
        if accepted:
            # a late or replayed (stale-epoch) commit must not become the peer's obstacle
            self.last_commit[msg.uav] = msg
            self.commit_log.record(msg, now)
        self.listener.on_peer_commit(msg, accepted)
        if self.ready:
            self._act(actions)
            self.listener.on_round_changed(None)

    # ------------------------------------------------------------------ protocol actions

    def _act(self, actions: Sequence[Action]) -> None:
        for action in actions:
            if isinstance(action, AnnounceDue):
                if not self.duplicated(self.me):
                    self._announce(action)
            elif isinstance(action, Adopt):
                self.excluded_s = None
                self._state_busy.set()  # peers see the new digest at the full rate
                for uav in action.announce.members:
                    self.ghosts.pop(uav, None)  # a member again: its commits count from now on
                    self.lost_peers.pop(uav, None)
                log.info("%s: epoch %d by %s, members %s", self.me, action.announce.epoch,
                         action.announce.announcer, action.announce.members)
                self.listener.on_adopt(action)
            elif isinstance(action, Republish):
                self.publish(keys.Topic.EPOCH, action.announce)
            elif isinstance(action, Replan):
                self.listener.on_round_changed(action)
            elif isinstance(action, DigestMismatch):
                log.error("%s: epoch %d digest of %s differs", self.me, action.epoch, action.uav)
                self.emit("digest_mismatch", epoch=action.epoch, uav=action.uav)
            elif isinstance(action, Drop):
                self.drops.add(action.reason)
                self.emit("dropped", reason=str(action.reason))

    def _announce(self, due: AnnounceDue) -> None:
        snaps: dict[str, MemberSnapshot] = {}
        for uav in due.members:
            snap = self.snapshot(uav, due.start_in_s)
            if snap is None:
                return  # a member's state is missing: the machine asks again at the next poll
            snaps[uav] = snap
        announce = due.build(snaps)
        self.publish(keys.Topic.EPOCH, announce)
        self._act(self.machine.notify_announce(announce, self.clock()))

    # ------------------------------------------------------------------ State out

    def _next_state(self) -> State:
        """The own State: the vehicle's report in the protocol's envelope."""
        self._seq += 1
        own = self._own()
        cur = self.machine.current
        return State(
            uav=self.me, instance=self.instance, position_enu=own.position_enu or (0.0, 0.0, 0.0),
            geodetic=own.geodetic, velocity_enu=own.velocity_enu,
            battery_fraction=own.battery_fraction, status=self._status(),
            epoch=cur.epoch if cur is not None else 0, digest=self.machine.own_digest,
            vehicle_link_up=own.vehicle_link_up, seq=self._seq,
            epoch_announcer=cur.announcer if cur is not None else "",
        )

    def state_idle(self) -> bool:
        """Waiting, holding or arrived, and no epoch adopted in the last few seconds."""
        if self._status() not in IDLE:
            return False
        cur = self.machine.current
        if cur is None:
            return True
        since_s = self.clock() - self.machine.plan_starts_s.get(cur.epoch, -math.inf)
        return since_s > 3 * IDLE_STATE_PERIOD_S

    async def _publish_states(self) -> None:
        while True:
            self.publish(keys.Topic.STATE, self._next_state())
            if not self.state_idle():
                await asyncio.sleep(self.state_period_s)
                continue
            # idle: one State per idle period, but the full rate again as soon as not idle
            # (a new status or epoch sets the event; no wake-ups in between)
            self._state_busy.clear()
            with contextlib.suppress(TimeoutError):
                async with asyncio.timeout(IDLE_STATE_PERIOD_S):
                    await self._state_busy.wait()

    # ------------------------------------------------------------------ timers

    async def _tick(self) -> None:
        while True:
            # A pending announcement is polled when it falls due, not up to a period late (a
            # deadline already past was polled and is waiting for something else: no spin).
            period_s = TICK_S if self.ready else _IDLE_POLL_S
            due_s = self.machine.next_deadline_s() if self.ready else None
            wait_s = period_s if due_s is None else due_s - self.clock() + 1e-3
            await asyncio.sleep(wait_s if 0.0 < wait_s < period_s else period_s)
            now = self.clock()
            gap_s = now - self._last_tick_s if self._last_tick_s is not None else 0.0
            if gap_s > period_s + _RESUME_GAP_S and self._on_resume is not None:
                self._on_resume(gap_s)
            self._last_tick_s = now
            # The live set is fed on every tick, not only on events: a duplicated id that
            # resolves (one of two tokens goes) changes the participants without an event.
            # (When ready, feeding it also polls the epoch timers.)
            self.feed_live()

    # ------------------------------------------------------------------ lifecycle

    async def run(self) -> None:
        """Until cancelled: subscribe first (the peers answer the token with their State at
        once, and Zenoh only sends to subscribers it knows), then the token, then the rest."""
        async with asyncio.TaskGroup() as tg:
            tg.create_task(self._receive(), name="receive")
            tg.create_task(self._receive_states(), name="states")
            await asyncio.sleep(0)  # both subscriptions are declared before the token
            tg.create_task(self.membership.run(), name="membership")
            tg.create_task(self._publish_states(), name="state")
            tg.create_task(self._tick(), name="tick")
