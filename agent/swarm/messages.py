"""The swarm's wire messages: frozen dataclasses and their JSON encoding.

Every message is a JSON object ``{"v": SCHEMA_VERSION, "type": "<kind>", ...fields}``; the
strict decoder is :mod:`agent.swarm.decode`.

Times: ``EpochAnnounce.start_in_s`` is relative to the announcement's arrival, and trajectory
``depart_s`` values are seconds on the epoch's plan clock, whose zero is the instant the plan
takes effect. Nothing on the wire is an absolute wall-clock time, so agents whose system clocks
disagree still fly in step (errors are only the network latency).
"""

from __future__ import annotations

import json
from collections import Counter
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, Final

import numpy as np

from planners.scene import Geofence, Timing, Trajectory

__all__ = [
    "IDLE",
    "MAX_MESSAGE_BYTES",
    "READY",
    "SCHEMA_VERSION",
    "AllocationDigest",
    "Decoded",
    "DropCounter",
    "EpochAnnounce",
    "Go",
    "Limits",
    "MemberSnapshot",
    "Message",
    "PlanCommit",
    "RejectReason",
    "Rejected",
    "State",
    "Status",
    "encode",
    "timing_fields",
    "timing_of",
    "trajectory_of",
    "waypoints_of",
]

SCHEMA_VERSION: Final = 1
MAX_MESSAGE_BYTES: Final = 32 * 1024
"""Default size limit of one payload [bytes]; checked before parsing."""

Vec3 = tuple[float, float, float]



class Status(StrEnum):
    """What the agent and its vehicle are doing, as reported in State."""

    STARTING = "starting"
    WAITING = "waiting"
    """Connected and healthy, waiting for the fleet or the go."""
    TAKING_OFF = "taking_off"
    JOINING = "joining"
    """Launched into a swarm that is already flying: planned for from the ground."""
    FLYING = "flying"
    HOLDING = "holding"
    ARRIVED = "arrived"
    LANDED = "landed"
    FAILED = "failed"
    STOPPING = "stopping"


READY: Final =  frozenset({Status.JOINING, Status.HOLDING, Status.FLYING, Status.ARRIVED})
"""Statuses of agents that take part in planning rounds."""
IDLE: Final =  frozenset({Status.WAITING, Status.HOLDING, Status.ARRIVED})
"""Statuses in which nothing moves but the State's sequence number."""


class RejectReason(StrEnum):
    """Why a message was dropped; the DropCounter's keys."""

    OVERSIZE = "oversize"
    NOT_JSON = "not_json"
    BAD_VERSION = "bad_version"
    UNKNOWN_TYPE = "unknown_type"
    BAD_KEY = "bad_key"
    """The key is not a key of this mission, or the wrong topic for this message type."""
    SENDER_MISMATCH = "sender_mismatch"
    BAD_FIELD = "bad_field"
    """A missing, unknown or wrongly typed field."""
    OUT_OF_RANGE = "out_of_range"
    TOO_MANY = "too_many"
    IMPOSSIBLE_TRAJECTORY = "impossible_trajectory"
    STALE_EPOCH = "stale_epoch"
    FUTURE_EPOCH = "future_epoch"
    NOT_MEMBER = "not_member"
    QUEUE_FULL = "queue_full"


@dataclass(frozen=True)
class Limits:
    """Bounds of the decoder's sanity checks; defaults fit a small multirotor swarm."""

    max_bytes: int = MAX_MESSAGE_BYTES
    max_members: int = 64
    max_waypoints: int = 64
    max_track: int = 1024
    """Most vertices of a PlanCommit's predicted track (tens per minute of flight)."""
    max_coordinate_m: float = 100_000.0
    """Largest |east|, |north| from the mission origin [m]."""
    max_altitude_m: float = 10_000.0
    """Largest |up| [m]."""
    max_speed_m_s: float = 40.0
    """Fastest physically possible ground speed (trajectory, velocity) [m/s]."""
    plan_max_speed_m_s: float | None = None
    """The mission's vehicle top speed [m/s]: a PlanCommit faster than this cannot be flown
    (None: only ``max_speed_m_s``). States keep the looser bound: gusts and overshoot."""
    geofence: Geofence | None = None
    """The mission's geofence: a PlanCommit with a waypoint outside it by more than
    ``geofence_margin_m`` (horizontally or in altitude) is impossible for a swarm member."""
    geofence_margin_m: float = 50.0
    """Slack for a plan starting where a UAV drifted to, near the fence [m]."""
    max_epoch: int = 2**40
    """Largest epoch number; epochs from the past or far above the receiver's are judged in
    ``agent.protocol.epoch`` (``stale_epoch``, ``future_epoch``), which knows the receiver's
    state."""
    max_start_in_s: float = 60.0
    max_depart_s: float = 3600.0
    max_revision: int = 1_000_000


@dataclass(frozen=True)
class State:
    """A UAV's periodic state report."""

    uav: str
    instance: str
    """Random id of the agent process, so that duplicate UAV ids are detected."""
    position_enu: Vec3
    """Local ENU position (east, north, up) [m]."""
    geodetic: Vec3 | None
    """(lat [deg], lon [deg], alt AMSL [m]), when the vehicle reports it."""
    velocity_enu: Vec3
    """[m/s]."""
    battery_fraction: float
    """Remaining battery, 0..1."""
    status: Status
    epoch: int
    """The epoch the agent has adopted (0: none yet)."""
    digest: str
    """Its allocation digest for that epoch (hex, "" if none)."""
    vehicle_link_up: bool
    """False while the agent has lost its autopilot link; its position is then stale."""
    seq: int = 0
    """Sender's counter, increasing per report."""
    epoch_announcer: str = ""
    """Who announced ``epoch`` ("" if none): (epoch, announcer) identifies a round."""


@dataclass(frozen=True)
class MemberSnapshot:
    """A member's state as the announcer fixed it for an epoch's allocation and planning."""

    uav: str
    position_enu: Vec3
    """Where the UAV will be when the plan takes effect [m]."""
    velocity_enu: Vec3 = (0.0, 0.0, 0.0)
    airborne: bool = False
    channel: str = ""
    """The channel the member is flying now ("" if none): a moving UAV keeps it."""


@dataclass(frozen=True)
class EpochAnnounce:
    """The announcer's call for a planning round: who takes part and from which inputs."""

    epoch: int
    announcer: str
    members: tuple[str, ...]
    """Live members in priority order (``keys.id_order_key``)."""
    snapshot: tuple[MemberSnapshot, ...]
    """One per member, same order."""
    seed: int
    start_in_s: float
    """The plan takes effect this long after the announcement arrives [s]; negative in a
    republication to a late member: the plan started that long ago."""


@dataclass(frozen=True)
class AllocationDigest:
    """A member's result of the epoch's allocation, so that agreement can be checked."""

    epoch: int
    uav: str
    digest: str
    """Hex hash of the allocation and all its inputs."""
    allocation: tuple[tuple[str, str], ...] = ()
    """(uav, channel name) pairs, for reports."""


@dataclass(frozen=True)
class PlanCommit:
    """A member's committed trajectory for an epoch (prioritised planning)."""

    epoch: int
    uav: str
    revision: int
    """Increases each time the UAV replans within the epoch."""
    priority: int
    """Rank in the epoch's member order (0 is the highest priority)."""
    channel: str
    waypoints_enu: tuple[Vec3, ...]
    """[m]; first is where the UAV is when the plan takes effect."""
    speed_m_s: float
    depart_s: float
    """On the epoch's plan clock [s]."""
    waypoint_s: tuple[float, ...] = ()
    """When the vehicle reaches each waypoint, after ``depart_s`` [s], as the committing agent
    predicts its autopilot flies it (``planners.timing``); empty: constant ``speed_m_s``."""
    track_enu_t: tuple[tuple[float, float, float, float], ...] = ()
    """The predicted flight as (east, north, up [m], t after ``depart_s`` [s]) vertices, linear
    in between: where the vehicle is when. Peers judge separation on it."""
    in_flight: bool = False
    """Planned from where the UAV flies (moving at ``depart_s``), not from a hover: before its
    departure the UAV flew its previous plan, not this commit's first waypoint."""


def timing_of(commit: PlanCommit) -> Timing | None:
    """The commit's predicted flight (None: it flies at constant speed)."""
    if not commit.track_enu_t:
        return None
    track = np.array(commit.track_enu_t, dtype=np.float64)
    return Timing(np.array(commit.waypoint_s), track[:, 3], track[:, :3])


def timing_fields(timing: Timing | None) -> dict[str, Any]:
    """The wire fields of a trajectory's predicted flight (none without one)."""
    if timing is None:
        return {}
    track = tuple((float(e), float(n), float(u), float(t))
                  for (e, n, u), t in zip(timing.track, timing.track_s, strict=True))
    return {"waypoint_s": tuple(float(t) for t in timing.waypoint_s), "track_enu_t": track,
            "in_flight": timing.start_velocity is not None}


def trajectory_of(commit: PlanCommit, shift_s: float = 0.0) -> Trajectory:
    """The planners' Trajectory of a commit (times on the commit's epoch plan clock, moved by
    ``shift_s`` [s])."""
    return Trajectory(commit.uav, np.asarray(commit.waypoints_enu, dtype=np.float64),
                      commit.speed_m_s, commit.depart_s + shift_s, timing=timing_of(commit))


def waypoints_of(trajectory: Trajectory) -> tuple[Vec3, ...]:
    """A Trajectory's waypoints as wire tuples."""
    return tuple((float(e), float(n), float(u)) for e, n, u in trajectory.waypoints)


@dataclass(frozen=True)
class Go:
    """The operator's go for a waiting swarm."""

    mission: str
    issued_by: str = "operator"


Message = State | EpochAnnounce | AllocationDigest | PlanCommit | Go

TYPE_OF: Final[dict[type[Any], str]] = {
    State: "state",
    EpochAnnounce: "epoch",
    AllocationDigest: "alloc",
    PlanCommit: "plan",
    Go: "go",
}


@dataclass(frozen=True)
class Rejected:
    """Why a payload was not accepted."""

    reason: RejectReason
    detail: str


Decoded = Message | Rejected


@dataclass
class DropCounter:
    """Counts dropped messages per reason (thread-unsafe; use from the event loop)."""

    counts: Counter[str] = field(default_factory=Counter)

    def add(self, reason: str, n: int = 1) -> None:
        self.counts[str(reason)] += n

    def __getitem__(self, reason: str) -> int:
        return self.counts[str(reason)]

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def as_dict(self) -> dict[str, int]:
        return dict(self.counts)


# ----------------------------------------------------------------------------- encoding


def _vec(v: Vec3) -> list[float]:
    return [float(v[0]), float(v[1]), float(v[2])]


def _to_json_obj(msg: Message) -> dict[str, Any]:
    body: dict[str, Any]
    if isinstance(msg, State):
        body = {
            "uav": msg.uav,
            "instance": msg.instance,
            "position_enu": _vec(msg.position_enu),
            "geodetic": None if msg.geodetic is None else _vec(msg.geodetic),
            "velocity_enu": _vec(msg.velocity_enu),
            "battery_fraction": msg.battery_fraction,
            "status": msg.status.value,
            "epoch": msg.epoch,
            "digest": msg.digest,
            "vehicle_link_up": msg.vehicle_link_up,
            "seq": msg.seq,
            "epoch_announcer": msg.epoch_announcer,
        }
    elif isinstance(msg, EpochAnnounce):
        body = {
            "epoch": msg.epoch,
            "announcer": msg.announcer,
            "members": list(msg.members),
            "snapshot": [
                {
                    "uav": s.uav,
                    "position_enu": _vec(s.position_enu),
                    "velocity_enu": _vec(s.velocity_enu),
                    "airborne": s.airborne,
                    "channel": s.channel,
                }
                for s in msg.snapshot
            ],
            "seed": msg.seed,
            "start_in_s": msg.start_in_s,
        }
    elif isinstance(msg, AllocationDigest):
        body = {
            "epoch": msg.epoch,
            "uav": msg.uav,
            "digest": msg.digest,
            "allocation": [[u, c] for u, c in msg.allocation],
        }
    elif isinstance(msg, PlanCommit):
        body = {
            "epoch": msg.epoch,
            "uav": msg.uav,
            "revision": msg.revision,
            "priority": msg.priority,
            "channel": msg.channel,
            "waypoints_enu": [_vec(w) for w in msg.waypoints_enu],
            "speed_m_s": msg.speed_m_s,
            "depart_s": msg.depart_s,
        }
        if msg.track_enu_t:
            body["waypoint_s"] = list(msg.waypoint_s)
            body["track_enu_t"] = [list(v) for v in msg.track_enu_t]
        if msg.in_flight:
            body["in_flight"] = True
    else:
        body = {"mission": msg.mission, "issued_by": msg.issued_by}
    return {"v": SCHEMA_VERSION, "type": TYPE_OF[type(msg)], **body}


def encode(msg: Message) -> bytes:
    """Compact JSON bytes of ``msg``; ValueError if it holds a NaN or infinity."""
    return json.dumps(_to_json_obj(msg), separators=(",", ":"), allow_nan=False).encode()
