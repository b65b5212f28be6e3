"""Agreement on each planning round (epoch) and prioritised planning within it: a pure machine.

No I/O, no clock: every input carries ``now_s`` (the agent's monotonic clock [s]) and every
method returns the actions the agent must take. The agent feeds it its membership view, the
decoded messages of its peers, and calls :meth:`EpochMachine.poll` periodically (>= 10 Hz).

Protocol
========
Identity and order. A round is identified by ``(epoch, announcer)``. Announcement A *beats* B
when ``A.epoch > B.epoch``, or the epochs are equal and A's announcer is lower in the id order
(``keys.id_order_key``: natural order, ``uav2 < uav10``). Every agent adopts the best
announcement it has seen that names it as a member; nothing else.

Who announces. The agent that is lowest in *its own* live set (its liveliness view, itself
included) is the announcer. It announces when

* it has no epoch yet, or its live set differs from the current epoch's members (a join or a
  loss), or
* a live member reports (in its State) a round that beats the announcer's current one (it
  adopted an announcement the announcer never saw or could not adopt: e.g. after a partition
  heals, or a racing announcer that has since died),

after a debounce: it waits until the live set has been stable for ``debounce_s``, but never more
than ``max_delay_s`` after the first change, so close changes are folded into one epoch and a
single change costs exactly ``debounce_s``. The very first epoch (none announced or reported
anywhere yet: the fleet's departure) also waits for the peers that are live but not ready yet
(``notify_live``'s ``pending``: still climbing to cruise altitude), up to ``first_wait_s`` after
this agent got ready, so that it holds the whole fleet that launched together; a peer slower
than that joins in the next epoch. The new epoch number is one more than any epoch
number it has seen (in announcements or states), so it beats everything in flight. The
announcement carries the members (in priority order), the announcer's snapshot of where each
member will be when the plan takes effect, the seed (``round_seed(base_seed, epoch)``), and
``start_in_s``: the plan's clock starts that long after the announcement arrives, so agents
whose system clocks disagree still start together (to within the network latency).

Every member then runs the allocation itself from the announcement's inputs and publishes its
digest; :meth:`EpochMachine.agreement` compares them. A mismatch is reported, not voted on: it
means the agents are not running the same code or inputs.

Faults.

* Announcer dies mid-round: its token goes, every live set changes, and the next lowest id
  becomes announcer and announces after the debounce with an epoch greater than any it has
  seen. If some agents had adopted the dead announcer's epoch E and the new announcer had not
  seen it, its own E loses the tie to the lower (dead) id; the survivors' States then report a
  round beating the new announcer's, which announces E + 1. Either way all converge.
* Two announcements race: the better one (higher epoch, then lower announcer) wins everywhere;
  the worse one is dropped as stale.
* A late message from an older epoch (announcement, digest, commit) is dropped and counted
  (``stale_epoch``). Messages for a newer epoch than the current one (they can overtake the
  announcement, since Zenoh orders only per sender) are buffered until it is adopted.
* An epoch number more than ``max_epoch_jump`` above anything seen is dropped
  (``future_epoch``): a buggy or hostile peer cannot push the swarm to the end of the range.
* A member left out of an announcement does not adopt it (``not_member``); the announcer sees
  its token and announces again with it.
* A member that lags (its State still reports an older round after ``lag_grace_s``) gets the
  current announcement again from the announcer (``Republish``, at most every
  ``republish_s``), with ``start_in_s`` adjusted (negative once the plan has started) so that
  its plan clock still starts at the same instant as everyone else's.
* A frozen-then-resumed agent notices the gap between two calls (> ``resume_gap_s``) and
  stays quiet for ``rejoin_quiet_s``: it does not announce, only listens, so it adopts the
  newer epoch the others moved on to (or is included in the next one) instead of fighting.

Convergence: once every live set is equal and stable, exactly one agent (the lowest) announces;
each of its announcements beats everything it has seen; every member adopts the best one it
receives, and any member on a round the announcer does not know is reported by its State and
answered with a still higher epoch. So after finitely many announcements all members hold the
same round. (A partial partition, where two agents cannot see each other's tokens but share a
third, makes both announce alternately, one per debounce; it ends when the views agree.)

Prioritised planning within a round: :mod:`agent.protocol.prioritised`; the actions the
machine returns: :mod:`agent.protocol.actions`.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field, replace

from agent.protocol.actions import (
    AnnounceDue,
    DigestMismatch,
    Drop,
    Replan,
    Republish,
)
from agent.protocol.prioritised import PlanningRound, always_conflicts
from agent.swarm.keys import id_order_key
from agent.swarm.messages import (
    AllocationDigest,
    EpochAnnounce,
    PlanCommit,
    RejectReason,
    State,
)

__all__ = [
    "Action",
    "Adopt",
    "Agreement",
    "AnnounceDue",
    "DigestMismatch",
    "Drop",
    "EpochMachine",
    "EpochParams",
    "PlanningRound",
    "Replan",
    "Republish",
    "RoundId",
    "beats",
    "round_seed",
]

_EPS_S = 1e-9
"""Timer comparisons tolerate float rounding of the caller's clock arithmetic."""

RoundId = tuple[int, str]
"""(epoch, announcer)."""


def beats(a: RoundId, b: RoundId | None) -> bool:
    """True if round ``a`` wins over ``b``: higher epoch, then lower announcer id."""
    if b is None:
        return True
    if a[0] != b[0]:
        return a[0] > b[0]
    return id_order_key(a[1]) < id_order_key(b[1])


def round_seed(base_seed: int, epoch: int) -> int:
    """The seed of an epoch's allocation, stable across processes and machines."""
    digest = hashlib.sha256(f"swarmplan-epoch:{base_seed}:{epoch}".encode()).digest()
    return int.from_bytes(digest[:8], "big") >> 1


def _order(ids: Iterable[str]) -> tuple[str, ...]:
    return tuple(sorted(set(ids), key=id_order_key))


@dataclass(frozen=True)
class EpochParams:
    """Timing and limits of the agreement protocol."""

    debounce_s: float = 0.15
    """Quiet time after the last membership change before announcing [s]."""
    max_delay_s: float = 0.4
    """Longest wait after the first change of a burst [s]."""
    start_in_s: float = 0.5
    """The new plan takes effect this long after the announcement arrives [s]."""
    lag_grace_s: float = 0.5
    """How long a member may still report an older round before it is sent the current one [s]."""
    republish_s: float = 1.0
    """Least interval between two republications of the current announcement [s]."""
    resume_gap_s: float = 1.0
    """A gap between two calls longer than this means this agent was frozen [s]."""
    rejoin_quiet_s: float = 1.0
    """After such a gap, listen this long before announcing [s]."""
    first_wait_s: float = 10.0
    """Longest wait of the first epoch for live peers not ready yet, counted from this agent's
    first ``notify_live`` [s]."""
    max_epoch_jump: int = 1000
    base_seed: int = 0
    max_buffered_epochs: int = 4
    max_buffered_per_epoch: int = 64
    """Senders kept per buffered epoch (so a flood of made-up ids cannot grow memory)."""
    """Newer-than-current epochs whose digests and commits are kept until adopted."""


@dataclass(frozen=True)
class Adopt:
    """A new round is current: run the allocation, publish the digest, plan (``round``)."""

    announce: EpochAnnounce
    plan_start_s: float
    """Where the plan clock's zero lies on this agent's monotonic clock [s]."""
    round: PlanningRound


Action = AnnounceDue | Adopt | Republish | Replan | Drop | DigestMismatch


@dataclass(frozen=True)
class Agreement:
    """Digest agreement of the current epoch."""

    epoch: int
    agreed: tuple[str, ...]
    """Members whose digest equals ours."""
    missing: tuple[str, ...]
    mismatched: tuple[str, ...]

    @property
    def complete(self) -> bool:
        return not self.missing and not self.mismatched


# ----------------------------------------------------------------------------- agreement


@dataclass
class _Buffer:
    """Digests and commits of one not-yet-adopted epoch."""

    digests: dict[str, AllocationDigest] = field(default_factory=dict)
    commits: dict[str, PlanCommit] = field(default_factory=dict)


class EpochMachine:
    """One agent's view of the epoch protocol (see the module docs)."""

    def __init__(
        self,
        me: str,
        params: EpochParams | None = None,
        conflicts: Callable[[PlanCommit, PlanCommit], bool] = always_conflicts,
    ) -> None:
        self.me = me
        self.params = params or EpochParams()
        self._conflicts = conflicts
        self.live: tuple[str, ...] = (me,)
        self.current: EpochAnnounce | None = None
        self.round: PlanningRound | None = None
        self.highest_seen = 0
        """Highest epoch number seen in any accepted announcement or state."""
        self.plan_starts_s: dict[int, float] = {}
        """Plan-clock zero of recently adopted epochs, on this agent's monotonic clock [s]."""
        self._own_digest: str | None = None
        self._digests: dict[str, AllocationDigest] = {}
        self._buffers: dict[int, _Buffer] = {}
        self._change_first_s: float | None = None
        self._change_last_s: float | None = None
        self._conflict: RoundId | None = None
        self._lagging: set[str] = set()
        self._adopted_s = 0.0
        self._republished_s = -1e9
        self._last_call_s: float | None = None
        self._quiet_until_s = -1e9
        self._pending: frozenset[str] = frozenset()
        """Live peers not ready yet (``notify_live``): the first epoch waits for them."""
        self._ready_s: float | None = None
        """When this agent first took part (its first ``notify_live``) [s]."""

    # ------------------------------------------------------------------ queries

    @property
    def current_id(self) -> RoundId | None:
        cur = self.current
        return None if cur is None else (cur.epoch, cur.announcer)

    @property
    def own_digest(self) -> str:
        """This agent's digest for the current epoch ("" if none yet), for its State."""
        return self._own_digest or ""

    @property
    def is_announcer(self) -> bool:
        """This agent is the lowest in its live set."""
        return self.live[0] == self.me

    def plan_offset_s(self, old_epoch: int) -> float | None:
        """Add to a time on ``old_epoch``'s plan clock to get the current epoch's [s].

        For ghosts: a lost peer's last commit keeps flying on its epoch's clock.
        """
        if self.current is None or old_epoch not in self.plan_starts_s:
            return None
        return self.plan_starts_s[old_epoch] - self.plan_starts_s[self.current.epoch]

    def next_deadline_s(self) -> float | None:
        """When a pending announcement falls due (None: none pending), so the caller can poll
        exactly then instead of up to a poll period late."""
        first, last = self._change_first_s, self._change_last_s
        if not self.is_announcer or not self._announce_needed() or first is None or last is None:
            return None
        p = self.params
        due_s = max(self._quiet_until_s, min(last + p.debounce_s, first + p.max_delay_s))
        if self._awaiting_fleet(due_s):
            assert self._ready_s is not None
            return self._ready_s + p.first_wait_s
        return due_s

    def agreement(self) -> Agreement | None:
        """Digest agreement of the current epoch (None before adoption or own digest)."""
        if self.current is None or self._own_digest is None:
            return None
        agreed: list[str] = []
        missing: list[str] = []
        mismatched: list[str] = []
        for m in self.current.members:
            if m == self.me:
                agreed.append(m)
            elif m not in self._digests:
                missing.append(m)
            elif self._digests[m].digest == self._own_digest:
                agreed.append(m)
            else:
                mismatched.append(m)
        return Agreement(self.current.epoch, tuple(agreed), tuple(missing), tuple(mismatched))

    # ------------------------------------------------------------------ inputs

    def _tick(self, now_s: float) -> None:
        last = self._last_call_s
        if last is not None and now_s - last > self.params.resume_gap_s:
            self._quiet_until_s = now_s + self.params.rejoin_quiet_s
        self._last_call_s = now_s if last is None else max(last, now_s)

    def _note_change(self, now_s: float) -> None:
        if self._change_first_s is None:
            self._change_first_s = now_s
        self._change_last_s = now_s

    def _too_far(self, epoch: int) -> bool:
        return self.highest_seen > 0 and epoch > self.highest_seen + self.params.max_epoch_jump

    def notify_live(
        self, live: Iterable[str], now_s: float, pending: Iterable[str] = ()
    ) -> list[Action]:
        """The agent's current live set (its own id is always included), and the live peers
        that are not ready to take part yet (on their way up), which the first epoch waits for.
        """
        self._tick(now_s)
        if self._ready_s is None:
            self._ready_s = now_s
        self._pending = frozenset(pending) - {self.me}
        ordered = _order([*live, self.me])
        if ordered != self.live:
            self.live = ordered
            self._lagging &= set(ordered)
            self._note_change(now_s)
        return self.poll(now_s)

    def notify_announce(self, msg: EpochAnnounce, now_s: float) -> list[Action]:
        """A decoded announcement (including this agent's own, fed back after publishing)."""
        self._tick(now_s)
        rid: RoundId = (msg.epoch, msg.announcer)
        if rid == self.current_id:
            return []  # a republication or Zenoh's local delivery of our own
        if self._too_far(msg.epoch):
            return [Drop(RejectReason.FUTURE_EPOCH, f"epoch {msg.epoch} from {msg.announcer}")]
        if not beats(rid, self.current_id):
            return [Drop(RejectReason.STALE_EPOCH, f"epoch {msg.epoch} from {msg.announcer}")]
        self.highest_seen = max(self.highest_seen, msg.epoch)
        if self.me not in msg.members:
            return [Drop(RejectReason.NOT_MEMBER, f"not in epoch {msg.epoch} of {msg.announcer}")]
        return self._adopt(msg, now_s)

    def _adopt(self, msg: EpochAnnounce, now_s: float) -> list[Action]:
        self.current = msg
        self.round = PlanningRound(msg, self.me, self._conflicts)
        self._own_digest = None
        self._digests = {}
        self._adopted_s = now_s
        self._lagging.clear()
        self._change_first_s = self._change_last_s = None
        if self._conflict is not None and not beats(self._conflict, (msg.epoch, msg.announcer)):
            self._conflict = None
        self.plan_starts_s[msg.epoch] = now_s + msg.start_in_s
        for old in sorted(self.plan_starts_s)[:-16]:
            del self.plan_starts_s[old]
        actions: list[Action] = [Adopt(msg, now_s + msg.start_in_s, self.round)]
        buffered = self._buffers.pop(msg.epoch, None)
        for e in [e for e in self._buffers if e < msg.epoch]:
            del self._buffers[e]
        if buffered is not None:
            self._digests = {u: d for u, d in buffered.digests.items() if u in msg.members}
            for c in buffered.commits.values():
                actions += self.round.on_commit(c)
        return actions

    def set_own_digest(self, digest: str) -> list[Action]:
        """The digest this agent computed for the current epoch; mismatches so far."""
        self._own_digest = digest
        if self.current is None:
            return []
        return [
            DigestMismatch(self.current.epoch, u, d.digest, digest)
            for u, d in sorted(self._digests.items())
            if d.digest != digest
        ]

    def _route(self, epoch: int, what: str) -> _Buffer | Drop | None:
        """None: current epoch; a buffer for a newer one; or why the message is dropped."""
        cur = self.current
        if self._too_far(epoch):
            return Drop(RejectReason.FUTURE_EPOCH, f"{what} for epoch {epoch}")
        if cur is not None and epoch < cur.epoch:
            return Drop(RejectReason.STALE_EPOCH, f"{what} for epoch {epoch} < {cur.epoch}")
        if cur is not None and epoch == cur.epoch:
            return None
        if epoch not in self._buffers and len(self._buffers) >= self.params.max_buffered_epochs:
            oldest = min(self._buffers)
            if epoch < oldest:
                return Drop(RejectReason.STALE_EPOCH, f"{what} for epoch {epoch}: buffer full")
            del self._buffers[oldest]
        return self._buffers.setdefault(epoch, _Buffer())

    def _buffer_full(self, per_sender: Mapping[str, object]) -> bool:
        return len(per_sender) >= self.params.max_buffered_per_epoch

    def notify_digest(self, msg: AllocationDigest, now_s: float) -> list[Action]:
        """A peer's allocation digest."""
        self._tick(now_s)
        route = self._route(msg.epoch, f"digest of {msg.uav}")
        if isinstance(route, Drop):
            return [route]
        if isinstance(route, _Buffer):
            if msg.uav not in route.digests and self._buffer_full(route.digests):
                return [Drop(RejectReason.TOO_MANY, f"digest of {msg.uav}: buffer full")]
            route.digests[msg.uav] = msg
            return []
        return self._record_digest(msg)

    def _record_digest(self, msg: AllocationDigest) -> list[Action]:
        assert self.current is not None
        if msg.uav not in self.current.members:
            return [Drop(RejectReason.NOT_MEMBER, f"digest of {msg.uav}")]
        known = self._digests.get(msg.uav)
        self._digests[msg.uav] = msg
        if (
            self._own_digest is not None
            and msg.digest != self._own_digest
            and (known is None or known.digest != msg.digest)
        ):
            return [DigestMismatch(msg.epoch, msg.uav, msg.digest, self._own_digest)]
        return []

    def notify_commit(self, msg: PlanCommit, now_s: float) -> list[Action]:
        """A peer's committed trajectory."""
        self._tick(now_s)
        route = self._route(msg.epoch, f"commit of {msg.uav}")
        if isinstance(route, Drop):
            return [route]
        if isinstance(route, _Buffer):
            known = route.commits.get(msg.uav)
            if known is None and self._buffer_full(route.commits):
                return [Drop(RejectReason.TOO_MANY, f"commit of {msg.uav}: buffer full")]
            if known is None or msg.revision > known.revision:
                route.commits[msg.uav] = msg
            return []
        assert self.round is not None
        return list[Action](self.round.on_commit(msg))

    def notify_state(self, msg: State, now_s: float) -> list[Action]:
        """A peer's State: which round it is on (drives re-announcement and republication)."""
        self._tick(now_s)
        if self._too_far(msg.epoch):
            return [Drop(RejectReason.FUTURE_EPOCH, f"state of {msg.uav}: epoch {msg.epoch}")]
        self.highest_seen = max(self.highest_seen, msg.epoch)
        cur = self.current
        if cur is None or msg.uav == self.me or msg.uav not in cur.members:
            return self.poll(now_s)
        theirs: RoundId = (msg.epoch, msg.epoch_announcer)
        actions: list[Action] = []
        if theirs == (cur.epoch, cur.announcer):
            self._lagging.discard(msg.uav)
            if msg.digest:  # States repeat the digest: late adopters still learn everyone's
                actions = self._record_digest(AllocationDigest(msg.epoch, msg.uav, msg.digest))
        elif msg.epoch > 0 and msg.epoch_announcer and beats(theirs, (cur.epoch, cur.announcer)):
            if self._conflict is None or beats(theirs, self._conflict):
                self._conflict = theirs
                self._note_change(now_s)
        elif now_s - self._adopted_s > self.params.lag_grace_s:
            self._lagging.add(msg.uav)
        return actions + self.poll(now_s)

    # ------------------------------------------------------------------ timers

    def _announce_needed(self) -> bool:
        cur = self.current
        return cur is None or cur.members != self.live or self._conflict is not None

    def _awaiting_fleet(self, now_s: float) -> bool:
        """Whether the first epoch still waits for live peers not ready yet (module docs)."""
        return (self.current is None and self.highest_seen == 0
                and bool(self._pending - set(self.live)) and self._ready_s is not None
                and now_s < self._ready_s + self.params.first_wait_s - _EPS_S)

    def poll(self, now_s: float) -> list[Action]:
        """Timers: an announcement due, a republication due. Call periodically."""
        self._tick(now_s)
        if not self._announce_needed():
            self._change_first_s = self._change_last_s = None
        if not self.is_announcer:
            self._change_first_s = self._change_last_s = None
            return []
        if now_s < self._quiet_until_s or self._awaiting_fleet(now_s):
            return []
        if self._announce_needed():
            if self._change_first_s is None:
                self._note_change(now_s)
            assert self._change_first_s is not None and self._change_last_s is not None
            p = self.params
            if (
                now_s - self._change_last_s >= p.debounce_s - _EPS_S
                or now_s - self._change_first_s >= p.max_delay_s - _EPS_S
            ):
                epoch = max(self.highest_seen, self.current.epoch if self.current else 0) + 1
                return [
                    AnnounceDue(
                        epoch, self.live, round_seed(p.base_seed, epoch), p.start_in_s, self.me
                    )
                ]
            return []
        if (
            self.current is not None
            and self._lagging
            and now_s - self._republished_s >= self.params.republish_s - _EPS_S
        ):
            self._republished_s = now_s
            self._lagging.clear()
            # The plan clock started at the same instant for everyone: tell the laggard how long
            # ago (negative start_in_s), not the original delay.
            start_in_s = self.plan_starts_s[self.current.epoch] - now_s
            return [Republish(replace(self.current, start_in_s=start_in_s))]
        return []
