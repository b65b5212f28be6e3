"""What an observer of the swarm's bus has heard: one record per UAV and per round (pure).

The observer sees only the bus: liveliness tokens, States, epoch announcements, allocation
digests, plan commits, the go, and what its own decoder dropped. :class:`WatchModel` folds those,
each with its arrival time, into small frozen records; :mod:`agent.watch.picture` turns them
into the page's JSON at any instant. No I/O and no clock here: every input carries ``now_s``
(the observer's wall clock [s]), so tests replay a flight exactly.

Plan clocks. A commit's times are on its epoch's plan clock, whose zero is ``start_in_s`` after
the announcement arrived, counted in mission seconds (``speedup`` times faster in ``sim``),
exactly as each agent keeps it (``agent.runtime.clock.PlanClocks``). The observer hears the
announcement too, so it keeps the same zero per epoch, to within the network latency. When it
missed the announcement (started late), the zero is estimated from a flying UAV's State:
where along its plan it is, and when (``Round.estimated``).
"""

from __future__ import annotations

import bisect
import dataclasses
import math
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Final, Literal

import numpy as np

from agent.protocol.round import commit_trajectory
from agent.swarm import keys
from agent.swarm.bus import LivelinessChange
from agent.swarm.membership import LiveSet
from agent.swarm.messages import (
    AllocationDigest,
    EpochAnnounce,
    Go,
    Message,
    PlanCommit,
    State,
    Status,
    Vec3,
)
from planners.scene import Trajectory

__all__ = [
    "MAX_EVENTS",
    "EventKind",
    "PlanPath",
    "Round",
    "SwarmEvent",
    "UavRecord",
    "WatchModel",
    "nearest_plan_time",
]

MAX_EVENTS: Final = 200
"""Swarm events kept (the oldest go first)."""
MAX_ROUNDS: Final = 32
"""Epochs remembered (plan clock zeros and digests); a commit of an older one is not drawn
on a clock."""
HEADING_MIN_SPEED_M_S: Final = 0.5
"""Slower than this, the velocity says nothing about the heading: the last one is kept [m/s]."""

_UNDER_WAY: Final = frozenset({Status.FLYING, Status.HOLDING, Status.ARRIVED})
"""Statuses in which a UAV is on (or at the end of) its committed plan."""
GO_REPEAT_S: Final = 10.0
"""Gos from one issuer closer together than this are one go (``swarmplan go`` repeats) [s]."""

EventKind = Literal["go", "join", "loss", "duplicate", "epoch", "digest_mismatch", "plan",
                    "replan", "dropped"]


@dataclass(frozen=True)
class SwarmEvent:
    """Something the observer saw happen on the bus."""

    seq: int
    """Increasing per event: the page appends the ones it has not shown."""
    at_s: float
    """When it was seen [observer's wall clock, s]."""
    kind: EventKind
    uav: str = ""
    epoch: int | None = None
    text: str = ""
    """One line for the operator."""


@dataclass(frozen=True)
class PlanPath:
    """A commit as the page shows it, made once when it arrives: every frame then only looks
    up a position (the planners' ``Trajectory.position_at`` recomputes its leg times per call,
    which made a 20-UAV frame cost milliseconds)."""

    times_s: tuple[float, ...]
    """When the plan reaches each waypoint, on its epoch's plan clock [s]
    (``Trajectory.times``)."""
    points: tuple[Vec3, ...]
    entry: dict[str, Any] = field(compare=False)
    """The ``plan`` entry of ``/api/state`` but its clock (``plan_t_s``)."""

    @classmethod
    def of(cls, commit: PlanCommit, traj: Trajectory) -> PlanPath:
        points = tuple((float(e), float(n), float(u)) for e, n, u in traj.waypoints)
        entry = {"epoch": commit.epoch, "revision": commit.revision,
                 "priority": commit.priority, "channel": commit.channel,
                 "speed_m_s": commit.speed_m_s, "depart_s": round(commit.depart_s, 3),
                 "waypoints_enu": [[round(c, 2) for c in w] for w in commit.waypoints_enu]}
        return cls(tuple(float(x) for x in traj.times()), points, entry)

    def position_at(self, t_s: float) -> Vec3:
        """Where the plan is at ``t_s``: its start before departure, its end after arrival."""
        ts, pts = self.times_s, self.points
        if t_s <= ts[0]:
            return pts[0]
        i = bisect.bisect_right(ts, t_s)
        if i >= len(ts):
            return pts[-1]
        f = (t_s - ts[i - 1]) / (ts[i] - ts[i - 1]) if ts[i] > ts[i - 1] else 1.0
        a, b = pts[i - 1], pts[i]
        return (a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]), a[2] + f * (b[2] - a[2]))


@dataclass(frozen=True)
class UavRecord:
    """One UAV as heard on the bus."""

    uav: str
    state: State | None = None
    """Its latest State (highest ``seq`` of its latest agent instance)."""
    state_at_s: float = -math.inf
    """When that State arrived [wall s]."""
    heading_deg: float | None = None
    """Compass heading of its velocity (0 north, 90 east) when it last moved [deg]."""
    commit: PlanCommit | None = None
    """Its latest commit (highest epoch, then revision)."""
    trajectory: Trajectory | None = field(default=None, compare=False)
    """``commit`` as the planners' trajectory, on its epoch's plan clock."""
    path: PlanPath | None = None
    commit_at_s: float = -math.inf
    deviation_m: float | None = None
    """How far (horizontally, as the agent judges its own) ``state`` was from where its plan
    put it when the State arrived [m]; None while it is not under way on a plan."""
    live: bool = False
    """It has a liveliness token now."""
    lost_at_s: float | None = None
    """When its last token went [wall s]; None while live or never seen."""


@dataclass(frozen=True)
class Round:
    """The announcement that won one epoch number (``EpochMachine``'s order)."""

    epoch: int
    announcer: str
    members: tuple[str, ...]
    heard_at_s: float
    """When it first arrived [wall s]."""
    plan_start_s: float
    """When its plan clock reads 0 [wall s]."""
    estimated: bool = False
    """``plan_start_s`` was estimated from a State (the announcement was missed)."""


def nearest_plan_time(traj: Trajectory, position: tuple[float, float, float]) -> float:
    """The plan time [s] of the point of ``traj``'s polyline nearest ``position`` (3-D)."""
    w = traj.waypoints
    times = traj.times()
    p = np.asarray(position, dtype=np.float64)
    a, b = w[:-1], w[1:]
    ab = b - a
    seg2 = np.einsum("ij,ij->i", ab, ab)
    u = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.where(seg2 > 0, seg2, 1.0), 0.0, 1.0)
    foot = a + u[:, None] * ab
    i = int(np.argmin(np.linalg.norm(foot - p, axis=1)))
    return float(times[i] + u[i] * (times[i + 1] - times[i]))


def _heading_deg(velocity: tuple[float, float, float]) -> float | None:
    east, north = velocity[0], velocity[1]
    if math.hypot(east, north) < HEADING_MIN_SPEED_M_S:
        return None
    return math.degrees(math.atan2(east, north)) % 360.0


class WatchModel:
    """The observer's picture of one mission's swarm, fed by the bus (see module docstring)."""

    def __init__(self, mission: str, speedup: float = 1.0, max_events: int = MAX_EVENTS) -> None:
        self.mission = keys.validate_id(mission, "mission")
        if not speedup > 0:
            raise ValueError(f"speedup must be > 0, got {speedup}")
        self.speedup = speedup
        self.uavs: dict[str, UavRecord] = {}
        self.rounds: dict[int, Round] = {}
        self.digests: dict[int, dict[str, str]] = {}
        """Per epoch, each member's allocation digest (from its AllocationDigest)."""
        self.allocation: dict[int, dict[str, str]] = {}
        """Per epoch, uav -> channel, as the digests' senders computed it."""
        self.events: deque[SwarmEvent] = deque(maxlen=max_events)
        self.drops: dict[str, int] = {}
        """Messages dropped by the observer's decoder and bus, per reason (cumulative)."""
        self.messages = 0
        """Messages accepted."""
        self._live = LiveSet(self.mission)
        self._seq = 0
        self._mismatched: set[int] = set()
        self._go_at_s: dict[str, float] = {}

    # ----------------------------------------------------------------- queries

    @property
    def current(self) -> Round | None:
        """The newest epoch heard (the swarm's, once everyone adopted it)."""
        return self.rounds[max(self.rounds)] if self.rounds else None

    def plan_time(self, epoch: int, at_s: float) -> float | None:
        """``epoch``'s plan clock at wall instant ``at_s`` [mission s]; None when unknown."""
        rnd = self.rounds.get(epoch)
        if rnd is None:
            return None
        return (at_s - rnd.plan_start_s) * self.speedup

    def record(self, uav: str) -> UavRecord:
        return self.uavs.get(uav) or UavRecord(uav)

    # ----------------------------------------------------------------- inputs

    def _event(self, now_s: float, kind: EventKind, uav: str = "", epoch: int | None = None,
               text: str = "") -> None:
        self._seq += 1
        self.events.append(SwarmEvent(self._seq, now_s, kind, uav, epoch, text))

    def _put(self, rec: UavRecord) -> None:
        self.uavs[rec.uav] = rec

    def token(self, change: LivelinessChange, now_s: float) -> None:
        """A liveliness token came or went."""
        for ev in self._live.apply(change, now_s):
            rec = self.record(ev.uav)
            if ev.kind == "join":
                self._put(dataclasses.replace(rec, live=True, lost_at_s=None))
                self._event(now_s, "join", ev.uav, text=f"{ev.uav} joined")
            elif ev.kind == "loss":
                self._put(dataclasses.replace(rec, live=False, lost_at_s=now_s))
                self._event(now_s, "loss", ev.uav, text=f"{ev.uav} lost (its token went)")
            else:
                self._event(now_s, "duplicate", ev.uav,
                            text=f"{ev.uav} is claimed by two agent processes")

    def message(self, msg: Message, now_s: float) -> None:
        """A decoded message arrived."""
        self.messages += 1
        if isinstance(msg, State):
            self._state(msg, now_s)
        elif isinstance(msg, EpochAnnounce):
            self._announce(msg, now_s)
        elif isinstance(msg, AllocationDigest):
            self._digest(msg, now_s)
        elif isinstance(msg, PlanCommit):
            self._commit(msg, now_s)
        elif isinstance(msg, Go):
            # ``swarmplan go`` repeats its put for a while: one event per go, not per put
            if now_s - self._go_at_s.get(msg.issued_by, -math.inf) > GO_REPEAT_S:
                self._event(now_s, "go", text=f"go for {msg.mission} by {msg.issued_by}")
            self._go_at_s[msg.issued_by] = now_s

    def dropped(self, counts: Mapping[str, int], now_s: float) -> None:
        """The decoder's and bus's cumulative drop counts now; new drops become one event."""
        new = {r: n - self.drops.get(r, 0) for r, n in counts.items() if n > self.drops.get(r, 0)}
        if not new:
            return
        self.drops = {**self.drops, **{r: int(n) for r, n in counts.items()}}
        what = ", ".join(f"{n} {r}" for r, n in sorted(new.items()))
        self._event(now_s, "dropped", text=f"dropped {sum(new.values())} message(s): {what}")

    # ----------------------------------------------------------------- per message

    def _state(self, msg: State, now_s: float) -> None:
        rec = self.record(msg.uav)
        old = rec.state
        if old is not None and old.instance == msg.instance and msg.seq <= old.seq:
            return  # reordered or repeated
        heading = _heading_deg(msg.velocity_enu)
        rec = dataclasses.replace(
            rec, state=msg, state_at_s=now_s,
            heading_deg=heading if heading is not None else rec.heading_deg,
            deviation_m=self._deviation(rec, msg, now_s))
        self._put(rec)
        if (msg.status is Status.FLYING and rec.commit is not None and rec.trajectory is not None
                and rec.commit.epoch not in self.rounds):
            self._estimate_start(rec.commit.epoch, rec.trajectory, msg, now_s)

    def _deviation(self, rec: UavRecord, msg: State, now_s: float) -> float | None:
        if rec.commit is None or rec.path is None or msg.status not in _UNDER_WAY:
            return None
        at_t = self.plan_time(rec.commit.epoch, now_s)
        if at_t is None or (at_t < rec.path.times_s[0] and msg.status is Status.FLYING):
            return None  # flying its previous plan until this one departs
        where = rec.path.position_at(at_t)
        return math.hypot(msg.position_enu[0] - where[0], msg.position_enu[1] - where[1])

    def _estimate_start(self, epoch: int, traj: Trajectory, msg: State, now_s: float) -> None:
        """The plan clock's zero of an epoch whose announcement was missed, from a flying UAV's
        position along its plan of that epoch."""
        t_plan = nearest_plan_time(traj, msg.position_enu)
        if t_plan <= traj.depart_s:
            return  # not under way on it: says nothing about the clock
        start_s = now_s - t_plan / self.speedup
        self.rounds[epoch] = Round(epoch, "", (), now_s, start_s, estimated=True)
        self._trim()

    def _announce(self, msg: EpochAnnounce, now_s: float) -> None:
        old = self.rounds.get(msg.epoch)
        if old is not None and not old.estimated and keys.id_order_key(old.announcer) <= \
                keys.id_order_key(msg.announcer):
            return  # a republication, or a losing racer
        self.rounds[msg.epoch] = Round(msg.epoch, msg.announcer, msg.members, now_s,
                                       now_s + msg.start_in_s)
        self._trim()
        gone = ""
        prev = [r for e, r in self.rounds.items() if e < msg.epoch and r.members]
        if prev:
            last = set(max(prev, key=lambda r: r.epoch).members)
            joined, left = set(msg.members) - last, last - set(msg.members)
            gone = "".join([f", +{','.join(sorted(joined, key=keys.id_order_key))}" if joined
                            else "", f", -{','.join(sorted(left, key=keys.id_order_key))}"
                            if left else ""])
        self._event(now_s, "epoch", msg.announcer, msg.epoch,
                    text=f"epoch {msg.epoch} announced by {msg.announcer}: "
                         f"{len(msg.members)} members{gone}")

    def _trim(self) -> None:
        for old in sorted(self.rounds)[:-MAX_ROUNDS]:
            del self.rounds[old]
        for table in (self.digests, self.allocation):
            for old in sorted(table)[:-MAX_ROUNDS]:
                del table[old]

    def _digest(self, msg: AllocationDigest, now_s: float) -> None:
        table = self.digests.setdefault(msg.epoch, {})
        table[msg.uav] = msg.digest
        if msg.allocation:
            self.allocation.setdefault(msg.epoch, {}).update(dict(msg.allocation))
        self._trim()
        if len(set(table.values())) > 1 and msg.epoch not in self._mismatched:
            self._mismatched.add(msg.epoch)
            self._event(now_s, "digest_mismatch", msg.uav, msg.epoch,
                        text=f"epoch {msg.epoch}: allocation digests disagree "
                             f"({len(set(table.values()))} different)")

    def _commit(self, msg: PlanCommit, now_s: float) -> None:
        rec = self.record(msg.uav)
        old = rec.commit
        if old is not None and (msg.epoch, msg.revision) <= (old.epoch, old.revision):
            return  # stale or repeated
        try:
            traj = commit_trajectory(msg)
        except ValueError:
            return  # a shape the planners refuse (the decoder passed it): nothing to draw
        self._put(dataclasses.replace(rec, commit=msg, trajectory=traj,
                                      path=PlanPath.of(msg, traj), commit_at_s=now_s))
        if old is None or old.epoch != msg.epoch:
            self._event(now_s, "plan", msg.uav, msg.epoch,
                        text=f"{msg.uav} committed its epoch {msg.epoch} plan ({msg.channel})")
        else:
            self._event(now_s, "replan", msg.uav, msg.epoch,
                        text=f"{msg.uav} replanned: epoch {msg.epoch} revision "
                             f"{msg.revision} ({msg.channel})")
