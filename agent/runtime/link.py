"""The swarm link: the bus, membership, decoder and epoch machine wired together for one agent.

The agent (planning, vehicle) sees only this component's API:

* ``update_own(...)``: its latest own state; published as State every ``state_period_s``.
* ``events()``: what it must act on: :class:`~agent.protocol.epoch.Adopt` (run the allocation,
  ``publish_digest``, plan), :class:`~agent.protocol.epoch.Replan`, membership events, digest
  mismatches, duplicate ids, and the operator's :class:`~agent.swarm.messages.Go`.
* ``publish_digest(...)``, ``publish_commit(...)`` (after ``round.commit(...)``).
* ``commit_check``: the mission's own plausibility check of a peer's commit (e.g. inside the
  geofence); a commit it objects to is dropped (``impossible_trajectory``).
* ``states`` (latest State per UAV), ``last_commits`` (latest commit per UAV, any epoch: the
  ghosts of lost peers), ``drops`` (every rejected message, per reason).

Everything received passes the strict decoder, then the epoch machine; anything either rejects
is counted and never reaches the planner.

CPU: States are the only frequent traffic (every member, every ``state_period_s``); they are
drained from a Zenoh ring in batches at the poll period instead of waking the loop per sample.
Announcements, digests and commits are delivered at once. The own State is also sent at once on
every membership change, so that the announcer's snapshot is fresh and a joiner is known.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from collections.abc import AsyncIterator, Callable, Mapping
from dataclasses import dataclass, replace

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
from agent.swarm import keys
from agent.swarm.bus import Bus, new_instance_id
from agent.swarm.keys import Topic
from agent.swarm.membership import Membership, MembershipEvent
from agent.swarm.messages import (
    AllocationDigest,
    Decoder,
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

__all__ = ["Coordinator", "DuplicateId", "Event", "SnapshotFn", "dead_reckoning", "give_go"]

log = logging.getLogger("agent.runtime.link")

_AIRBORNE = frozenset({Status.TAKING_OFF, Status.FLYING, Status.HOLDING, Status.ARRIVED})

_MAX_INSTANCES = 8
"""Agent instances remembered per UAV id (duplicate detection)."""


@dataclass(frozen=True)
class DuplicateId:
    """Two agent processes publish under one UAV id; plans computed with it are suspect."""

    uav: str
    instances: tuple[str, ...]


Event = Adopt | Replan | DigestMismatch | MembershipEvent | DuplicateId | Go

SnapshotFn = Callable[
    [tuple[str, ...], Mapping[str, State], float], Mapping[str, MemberSnapshot] | None
]
"""(members, latest states, start_in_s) -> a snapshot per member, or None to wait."""


def dead_reckoning(
    members: tuple[str, ...], states: Mapping[str, State], start_in_s: float
) -> Mapping[str, MemberSnapshot] | None:
    """Each member where its velocity takes it by the plan start; None until all have reported."""
    if any(m not in states for m in members):
        return None
    out: dict[str, MemberSnapshot] = {}
    for m in members:
        s = states[m]
        p, v = s.position_enu, s.velocity_enu
        pos: Vec3 = (p[0] + v[0] * start_in_s, p[1] + v[1] * start_in_s, p[2] + v[2] * start_in_s)
        out[m] = MemberSnapshot(m, pos, v, s.status in _AIRBORNE)
    return out


class Coordinator:
    """One agent's side of the swarm protocol over an open :class:`~agent.swarm.bus.Bus`."""

    def __init__(
        self,
        bus: Bus,
        mission: str,
        uav: str,
        params: EpochParams | None = None,
        *,
        instance: str | None = None,
        state_period_s: float = 0.5,
        poll_period_s: float = 0.1,
        snapshot: SnapshotFn = dead_reckoning,
        conflicts: Callable[[PlanCommit, PlanCommit], bool] | None = None,
        limits: Limits | None = None,
        commit_check: Callable[[PlanCommit], str | None] | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.bus = bus
        self.mission = keys.validate_id(mission, "mission")
        self.uav = keys.validate_id(uav, "uav id")
        self.instance = instance or new_instance_id()
        self.machine = (
            EpochMachine(uav, params)
            if conflicts is None
            else EpochMachine(uav, params, conflicts=conflicts)
        )
        self.membership = Membership(bus, mission, uav, self.instance, clock)
        self.decoder = Decoder(mission, limits)
        self.drops: DropCounter = self.decoder.drops
        self.states: dict[str, State] = {}
        self.last_commits: dict[str, PlanCommit] = {}
        self._state_period_s = state_period_s
        self._poll_period_s = poll_period_s
        self._snapshot = snapshot
        self._commit_check = commit_check
        self._clock = clock
        self._events: asyncio.Queue[Event] = asyncio.Queue()
        self._own = State(
            uav, self.instance, (0.0, 0.0, 0.0), None, (0.0, 0.0, 0.0), 1.0, Status.STARTING, 0,
            "", False,
        )  # fmt: skip
        self._seq = 0
        self._instances: dict[str, set[str]] = {}
        self._wake = asyncio.Event()
        self._state_due = False
        self.go_received = False
        """The operator's go has arrived (reported once as an event)."""
        self.membership.listen(self._on_membership)

    # ------------------------------------------------------------------ agent-facing

    def update_own(
        self,
        position_enu: Vec3,
        velocity_enu: Vec3,
        *,
        geodetic: Vec3 | None = None,
        battery_fraction: float = 1.0,
        status: Status = Status.WAITING,
        vehicle_link_up: bool = True,
    ) -> None:
        """Record the own latest state (published with the next State)."""
        self._own = replace(
            self._own,
            position_enu=position_enu,
            velocity_enu=velocity_enu,
            geodetic=geodetic,
            battery_fraction=battery_fraction,
            status=status,
            vehicle_link_up=vehicle_link_up,
        )
        self.states[self.uav] = self._own

    @property
    def duplicate_ids(self) -> frozenset[str]:
        """UAV ids claimed by more than one agent process (by tokens or by States)."""
        by_state = {u for u, inst in self._instances.items() if len(inst) > 1}
        return frozenset(by_state) | self.membership.duplicates

    async def events(self) -> AsyncIterator[Event]:
        """Everything the agent must act on, in order."""
        while True:
            yield await self._events.get()

    def publish_digest(self, digest: str, allocation: Mapping[str, str]) -> None:
        """Publish the own allocation digest for the current epoch."""
        cur = self.machine.current
        if cur is None:
            raise RuntimeError("no epoch adopted yet")
        self._act(self.machine.set_own_digest(digest))
        msg = AllocationDigest(cur.epoch, self.uav, digest, tuple(sorted(allocation.items())))
        self.bus.publish(keys.uav_key(self.mission, Topic.ALLOC, self.uav), encode(msg))

    def publish_commit(self, commit: PlanCommit) -> None:
        """Publish a commit made with ``round.commit(...)``."""
        self.last_commits[self.uav] = commit
        self.bus.publish(keys.uav_key(self.mission, Topic.PLAN, self.uav), encode(commit))

    # ------------------------------------------------------------------ machinery

    def _on_membership(self, event: MembershipEvent) -> None:
        self._events.put_nowait(event)
        self._act(self.machine.notify_live(self.membership.live, self._clock()))
        # Tell everyone at once where we are: the announcer's snapshot for the new epoch is
        # built from these States, so they should be fresh (and a joiner's first one arrive).
        self._state_due = True
        self._wake.set()

    def _act(self, actions: list[Action]) -> None:
        for a in actions:
            if isinstance(a, Drop):
                self.drops.add(a.reason)
                log.debug("%s: dropped (%s) %s", self.uav, a.reason, a.detail)
            elif isinstance(a, AnnounceDue):
                self._announce(a)
            elif isinstance(a, Republish):
                self._publish_announce(a.announce)
            else:
                if isinstance(a, Adopt):
                    log.info(
                        "%s: epoch %d by %s, members %s",
                        self.uav, a.announce.epoch, a.announce.announcer, a.announce.members,
                    )  # fmt: skip
                self._events.put_nowait(a)

    def _announce(self, due: AnnounceDue) -> None:
        snaps = self._snapshot(due.members, self.states, due.start_in_s)
        if snaps is None:
            return  # not every member has reported yet: the machine asks again next poll
        msg = due.build(snaps)
        self._publish_announce(msg)
        self._act(self.machine.notify_announce(msg, self._clock()))

    def _publish_announce(self, msg: EpochAnnounce) -> None:
        self.bus.publish(keys.uav_key(self.mission, Topic.EPOCH, self.uav), encode(msg))

    def _receive(self, msg: Message, now_s: float) -> None:
        if isinstance(msg, EpochAnnounce):
            self._act(self.machine.notify_announce(msg, now_s))
        elif isinstance(msg, State):
            if msg.uav not in self.states and not self._room_for(msg.uav):
                self.drops.add(RejectReason.TOO_MANY)  # made-up ids must not grow memory
                return
            seen = self._instances.setdefault(
                msg.uav, {self.instance} if msg.uav == self.uav else set()
            )
            if msg.instance not in seen and len(seen) < _MAX_INSTANCES:
                seen.add(msg.instance)
                if len(seen) > 1:
                    self._events.put_nowait(DuplicateId(msg.uav, tuple(sorted(seen))))
            if msg.uav == self.uav:
                return  # another process claims our id: never let it overwrite our own state
            self.states[msg.uav] = msg
            self._act(self.machine.notify_state(msg, now_s))
        elif isinstance(msg, AllocationDigest):
            self._act(self.machine.notify_digest(msg, now_s))
        elif isinstance(msg, PlanCommit):
            if msg.uav == self.uav:
                self.drops.add(RejectReason.SENDER_MISMATCH)  # another process as us
                return
            problem = None if self._commit_check is None else self._commit_check(msg)
            if problem is not None:
                self.drops.add(RejectReason.IMPOSSIBLE_TRAJECTORY)
                log.warning("%s: dropped commit of %s: %s", self.uav, msg.uav, problem)
                return
            actions = self.machine.notify_commit(msg, now_s)
            if not any(isinstance(a, Drop) for a in actions):
                self.last_commits[msg.uav] = msg
            self._act(actions)
        elif not self.go_received:  # Go: reported once
            self.go_received = True
            self._events.put_nowait(msg)

    def _room_for(self, uav: str) -> bool:
        """A State of a UAV not yet known is kept if it is live, or while there is room."""
        return uav in self.membership.live or len(self.states) < self.decoder.limits.max_members

    def _decode_and_receive(self, key: str, payload: bytes) -> None:
        msg = self.decoder.decode(key, payload)
        if msg is not None:
            self._receive(msg, self._clock())

    async def _receive_loop(self) -> None:
        """The protocol's latency-critical topics, delivered as they arrive."""
        m = self.mission
        sub = self.bus.subscribe(
            keys.topic_all(m, Topic.EPOCH),
            keys.topic_all(m, Topic.ALLOC),
            keys.topic_all(m, Topic.PLAN),
            keys.go(m),
            remote_only=True,
        )
        try:
            async for key, payload in sub:
                self._decode_and_receive(key, payload)
        finally:
            sub.close()

    async def _tick_loop(self) -> None:
        """States (drained in batches: cheap), timers, and the own State."""
        states = self.bus.mailbox(keys.topic_all(self.mission, Topic.STATE), remote_only=True)
        next_state_s = 0.0
        try:
            while True:
                for key, payload in states.drain():
                    self._decode_and_receive(key, payload)
                now_s = self._clock()
                self._act(self.machine.poll(now_s))
                if now_s >= next_state_s or self._state_due:
                    self._state_due = False
                    next_state_s = now_s + self._state_period_s
                    self._publish_state()
                wake_s = min(now_s + self._poll_period_s, next_state_s)
                deadline_s = self.machine.next_deadline_s()
                if deadline_s is not None:
                    wake_s = min(wake_s, deadline_s)
                self._wake.clear()
                with contextlib.suppress(TimeoutError):
                    async with asyncio.timeout(max(0.0, wake_s - self._clock())):
                        await self._wake.wait()
        finally:
            states.close()

    def _publish_state(self) -> None:
        self._seq += 1
        epoch, announcer = self.machine.current_id or (0, "")
        self._own = replace(
            self._own,
            epoch=epoch,
            epoch_announcer=announcer,
            digest=self.machine.own_digest,
            seq=self._seq,
        )
        self.states[self.uav] = self._own
        self.bus.publish(keys.uav_key(self.mission, Topic.STATE, self.uav), encode(self._own))

    async def run(self) -> None:
        """Until cancelled: subscribe, then declare presence, then keep the protocol going."""
        async with asyncio.TaskGroup() as tg:
            tg.create_task(self._receive_loop())
            await asyncio.sleep(0)  # the subscription is declared before the token
            tg.create_task(self.membership.run())
            tg.create_task(self._tick_loop())


async def give_go(
    bus: Bus, mission: str, *, timeout_s: float = 10.0, repeat: int = 5, period_s: float = 0.2
) -> list[str]:
    """The operator's go (``swarmplan go``): wait for the swarm's agents, then publish Go.

    A put before the route to a peer exists is lost, so this waits until at least one agent's
    token is visible and then repeats the put (agents report the first Go only). Returns the
    agents' token keys seen; TimeoutError if none appears within ``timeout_s``.
    """
    async with asyncio.timeout(timeout_s):
        while not (alive := await bus.alive_keys(keys.alive_all(mission), timeout_s=0.5)):
            await asyncio.sleep(period_s)
    payload = encode(Go(mission))
    for _ in range(repeat):
        bus.publish(keys.go(mission), payload)
        await asyncio.sleep(period_s)
    return sorted(alive)
