"""The strict decoder of the swarm's wire messages (:mod:`agent.swarm.messages`).

The decoder is the swarm's first line of defence against a faulty or hostile peer: it checks the
size before parsing, the schema version, every field's type and range (finite floats, sane
magnitudes, count limits, physically possible trajectory speeds), rejects unknown fields, and
checks that the sender named in the payload is the UAV its key belongs to. It never raises on bad
input: it returns a :class:`~agent.swarm.messages.Rejected` with a typed reason, and
:class:`Decoder` counts each reason in a :class:`~agent.swarm.messages.DropCounter`.

Epoch-relative checks (an epoch from the past or too far in the future) need the receiver's
state and live in ``agent.protocol.epoch``; this module only bounds the epoch number.
"""

from __future__ import annotations

import itertools
import json
import math
import re
from dataclasses import fields
from typing import Any

import numpy as np

from agent.swarm import keys
from agent.swarm.keys import Topic
from agent.swarm.messages import (
    SCHEMA_VERSION,
    TYPE_OF,
    AllocationDigest,
    Decoded,
    DropCounter,
    EpochAnnounce,
    Go,
    Limits,
    MemberSnapshot,
    Message,
    PlanCommit,
    Rejected,
    RejectReason,
    State,
    Status,
    Vec3,
)
from planners.geometry import polygon_outside_distance
from planners.scene import Geofence

__all__ = ["Decoder", "decode"]

_HEX_RE = re.compile(r"[0-9a-f]{0,64}")
_OPTIONAL_ID_RE = re.compile(f"(?:{keys.ID_PATTERN.pattern})?")
_NAME_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.\- ]{0,63}")
_OPTIONAL_NAME_RE = re.compile(f"(?:{_NAME_RE.pattern})?")


class _Invalid(Exception):
    def __init__(self, reason: RejectReason, detail: str) -> None:
        super().__init__(detail)
        self.reason = reason
        self.detail = detail


def _reject_constant(name: str) -> float:
    raise _Invalid(RejectReason.OUT_OF_RANGE, f"non-finite number {name}")


class _Fields:
    """Typed, range-checked access to one JSON object; every field must be read exactly once."""

    def __init__(self, obj: object, path: str, allowed: frozenset[str]) -> None:
        if not isinstance(obj, dict):
            raise _Invalid(RejectReason.BAD_FIELD, f"{path}: expected an object")
        unknown = set(obj) - allowed
        if unknown:
            raise _Invalid(RejectReason.BAD_FIELD, f"{path}: unknown field(s) {sorted(unknown)}")
        self._obj: dict[str, object] = obj
        self._path = path

    def _get(self, name: str) -> object:
        if name not in self._obj:
            raise _Invalid(RejectReason.BAD_FIELD, f"{self._path}.{name}: missing")
        return self._obj[name]

    def has(self, name: str) -> bool:
        return name in self._obj

    def int_(self, name: str, lo: int, hi: int) -> int:
        v = self._get(name)
        if isinstance(v, bool) or not isinstance(v, int):
            raise _Invalid(RejectReason.BAD_FIELD, f"{self._path}.{name}: expected an integer")
        if not lo <= v <= hi:
            raise _Invalid(
                RejectReason.OUT_OF_RANGE, f"{self._path}.{name}={v} not in [{lo}, {hi}]"
            )
        return v

    def float_(self, name: str, lo: float, hi: float) -> float:
        return _as_float(self._get(name), f"{self._path}.{name}", lo, hi)

    def bool_(self, name: str) -> bool:
        v = self._get(name)
        if not isinstance(v, bool):
            raise _Invalid(RejectReason.BAD_FIELD, f"{self._path}.{name}: expected true/false")
        return v

    def str_(self, name: str, pattern: re.Pattern[str]) -> str:
        v = self._get(name)
        if not isinstance(v, str):
            raise _Invalid(RejectReason.BAD_FIELD, f"{self._path}.{name}: expected a string")
        if pattern.fullmatch(v) is None:
            raise _Invalid(RejectReason.OUT_OF_RANGE, f"{self._path}.{name}: invalid value")
        return v

    def id_(self, name: str) -> str:
        return self.str_(name, keys.ID_PATTERN)

    def list_(self, name: str, max_len: int, min_len: int = 0) -> list[object]:
        v = self._get(name)
        if not isinstance(v, list):
            raise _Invalid(RejectReason.BAD_FIELD, f"{self._path}.{name}: expected a list")
        if len(v) > max_len:
            raise _Invalid(RejectReason.TOO_MANY, f"{self._path}.{name}: {len(v)} > {max_len}")
        if len(v) < min_len:
            raise _Invalid(RejectReason.BAD_FIELD, f"{self._path}.{name}: fewer than {min_len}")
        return v

    def vec3_(self, name: str, horizontal_m: float, vertical_m: float) -> Vec3:
        return _as_vec3(self._get(name), f"{self._path}.{name}", horizontal_m, vertical_m)


def _as_float(v: object, path: str, lo: float, hi: float) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise _Invalid(RejectReason.BAD_FIELD, f"{path}: expected a number")
    f = float(v)
    if not math.isfinite(f) or not lo <= f <= hi:
        raise _Invalid(RejectReason.OUT_OF_RANGE, f"{path}={v!r} not in [{lo}, {hi}]")
    return f


def _as_vec3(v: object, path: str, horizontal_m: float, vertical_m: float) -> Vec3:
    if not isinstance(v, list) or len(v) != 3:
        raise _Invalid(RejectReason.BAD_FIELD, f"{path}: expected [e, n, u]")
    e = _as_float(v[0], f"{path}[0]", -horizontal_m, horizontal_m)
    n = _as_float(v[1], f"{path}[1]", -horizontal_m, horizontal_m)
    u = _as_float(v[2], f"{path}[2]", -vertical_m, vertical_m)
    return (e, n, u)


def _wire_fields(cls: type[Any], envelope: bool = True) -> frozenset[str]:
    names = {f.name for f in fields(cls)}
    return frozenset(names | {"v", "type"} if envelope else names)


_STATE_FIELDS = _wire_fields(State)
_EPOCH_FIELDS = _wire_fields(EpochAnnounce)
_SNAPSHOT_FIELDS = _wire_fields(MemberSnapshot, envelope=False)
_ALLOC_FIELDS = _wire_fields(AllocationDigest)
_PLAN_FIELDS = _wire_fields(PlanCommit)
_GO_FIELDS = _wire_fields(Go)


def _decode_state(f: _Fields, lim: Limits) -> State:
    geodetic: Vec3 | None = None
    raw_geo = f._get("geodetic")
    if raw_geo is not None:
        if not isinstance(raw_geo, list) or len(raw_geo) != 3:
            raise _Invalid(RejectReason.BAD_FIELD, "state.geodetic: expected [lat, lon, alt]")
        geodetic = (
            _as_float(raw_geo[0], "state.geodetic[0]", -90.0, 90.0),
            _as_float(raw_geo[1], "state.geodetic[1]", -180.0, 180.0),
            _as_float(raw_geo[2], "state.geodetic[2]", -1000.0, 20_000.0),
        )
    status_raw = f._get("status")
    try:
        status = Status(status_raw if isinstance(status_raw, str) else "")
    except ValueError:
        raise _Invalid(RejectReason.BAD_FIELD, "state.status: unknown value") from None
    return State(
        uav=f.id_("uav"),
        instance=f.id_("instance"),
        position_enu=f.vec3_("position_enu", lim.max_coordinate_m, lim.max_altitude_m),
        geodetic=geodetic,
        velocity_enu=f.vec3_("velocity_enu", lim.max_speed_m_s, lim.max_speed_m_s),
        battery_fraction=f.float_("battery_fraction", 0.0, 1.0),
        status=status,
        epoch=f.int_("epoch", 0, lim.max_epoch),
        digest=f.str_("digest", _HEX_RE),
        vehicle_link_up=f.bool_("vehicle_link_up"),
        seq=f.int_("seq", 0, 2**62),
        epoch_announcer=f.str_("epoch_announcer", _OPTIONAL_ID_RE),
    )


def _decode_epoch(f: _Fields, lim: Limits) -> EpochAnnounce:
    members_raw = f.list_("members", lim.max_members, min_len=1)
    members: list[str] = []
    for i, m in enumerate(members_raw):
        if not isinstance(m, str) or keys.ID_PATTERN.fullmatch(m) is None:
            raise _Invalid(RejectReason.BAD_FIELD, f"epoch.members[{i}]: expected a UAV id")
        members.append(m)
    if len(set(members)) != len(members):
        raise _Invalid(RejectReason.OUT_OF_RANGE, "epoch.members: duplicate id")
    if members != sorted(members, key=keys.id_order_key):
        raise _Invalid(RejectReason.OUT_OF_RANGE, "epoch.members: not in priority order")
    snaps: list[MemberSnapshot] = []
    for i, raw in enumerate(f.list_("snapshot", lim.max_members)):
        s = _Fields(raw, f"epoch.snapshot[{i}]", _SNAPSHOT_FIELDS)
        snaps.append(
            MemberSnapshot(
                uav=s.id_("uav"),
                position_enu=s.vec3_("position_enu", lim.max_coordinate_m, lim.max_altitude_m),
                velocity_enu=s.vec3_("velocity_enu", lim.max_speed_m_s, lim.max_speed_m_s),
                airborne=s.bool_("airborne"),
                channel=s.str_("channel", _OPTIONAL_NAME_RE) if s.has("channel") else "",
            )
        )
    if [s.uav for s in snaps] != members:
        raise _Invalid(RejectReason.OUT_OF_RANGE, "epoch.snapshot: must match members, in order")
    announcer = f.id_("announcer")
    if announcer not in members:
        raise _Invalid(RejectReason.OUT_OF_RANGE, "epoch.announcer: not a member")
    return EpochAnnounce(
        epoch=f.int_("epoch", 1, lim.max_epoch),
        announcer=announcer,
        members=tuple(members),
        snapshot=tuple(snaps),
        seed=f.int_("seed", 0, 2**63 - 1),
        start_in_s=f.float_("start_in_s", -lim.max_depart_s, lim.max_start_in_s),
    )


def _decode_alloc(f: _Fields, lim: Limits) -> AllocationDigest:
    pairs: list[tuple[str, str]] = []
    for i, p in enumerate(f.list_("allocation", lim.max_members)):
        if (
            not isinstance(p, list)
            or len(p) != 2
            or not all(isinstance(x, str) for x in p)
            or keys.ID_PATTERN.fullmatch(p[0]) is None
            or _NAME_RE.fullmatch(p[1]) is None
        ):
            raise _Invalid(RejectReason.BAD_FIELD, f"alloc.allocation[{i}]: not [uav, channel]")
        pairs.append((p[0], p[1]))
    return AllocationDigest(
        epoch=f.int_("epoch", 1, lim.max_epoch),
        uav=f.id_("uav"),
        digest=f.str_("digest", _HEX_RE),
        allocation=tuple(pairs),
    )


def _decode_plan(f: _Fields, lim: Limits) -> PlanCommit:
    raw_wps = f.list_("waypoints_enu", lim.max_waypoints, min_len=2)
    wps = tuple(
        _as_vec3(w, f"plan.waypoints_enu[{i}]", lim.max_coordinate_m, lim.max_altitude_m)
        for i, w in enumerate(raw_wps)
    )
    speed = f.float_("speed_m_s", 0.0, math.inf)
    top_m_s = min(lim.max_speed_m_s, lim.plan_max_speed_m_s or math.inf)
    if not 0.0 < speed <= top_m_s:
        raise _Invalid(
            RejectReason.IMPOSSIBLE_TRAJECTORY,
            f"plan.speed_m_s={speed} not in (0, {top_m_s}]",
        )
    if lim.geofence is not None:
        _check_inside(wps, lim.geofence, lim.geofence_margin_m)
    waypoint_s, track = _decode_timing(f, lim, len(wps), top_m_s)
    return PlanCommit(
        epoch=f.int_("epoch", 1, lim.max_epoch),
        uav=f.id_("uav"),
        revision=f.int_("revision", 0, lim.max_revision),
        priority=f.int_("priority", 0, lim.max_members - 1),
        channel=f.str_("channel", _NAME_RE),
        waypoints_enu=wps,
        speed_m_s=speed,
        depart_s=f.float_("depart_s", -lim.max_depart_s, lim.max_depart_s),
        waypoint_s=waypoint_s,
        track_enu_t=track,
        in_flight=f.bool_("in_flight") if f.has("in_flight") else False,
    )


_TRACK_SPEED_SLACK = 1.5
"""A predicted track may pass the plan's speed by this factor (the vertices are where the
prediction puts the vehicle, rounded; none of a vehicle's flights is faster)."""


def _decode_timing(f: _Fields, lim: Limits, k: int, top_m_s: float
                   ) -> tuple[tuple[float, ...], tuple[tuple[float, float, float, float], ...]]:
    """A commit's predicted flight: one time per waypoint, a track whose times increase from
    0 and that no vehicle flies faster than the plan's top speed allows; both or neither."""
    if not (f.has("waypoint_s") or f.has("track_enu_t")):
        return (), ()
    times = tuple(_as_float(t, f"plan.waypoint_s[{i}]", 0.0, lim.max_depart_s)
                  for i, t in enumerate(f.list_("waypoint_s", lim.max_waypoints, min_len=k)))
    if len(times) != k or any(b < a for a, b in itertools.pairwise(times)):
        raise _Invalid(RejectReason.IMPOSSIBLE_TRAJECTORY,
                       "plan.waypoint_s: needs one non-decreasing time per waypoint")
    track: list[tuple[float, float, float, float]] = []
    for i, v in enumerate(f.list_("track_enu_t", lim.max_track, min_len=2)):
        if not isinstance(v, list) or len(v) != 4:
            raise _Invalid(RejectReason.BAD_FIELD, f"plan.track_enu_t[{i}]: expected [e, n, u, t]")
        e, n, u = _as_vec3(v[:3], f"plan.track_enu_t[{i}]", lim.max_coordinate_m,
                           lim.max_altitude_m)
        track.append((e, n, u, _as_float(v[3], f"plan.track_enu_t[{i}][3]", 0.0,
                                         lim.max_depart_s)))
    arr = np.array(track)
    dt = np.diff(arr[:, 3])
    step = np.linalg.norm(np.diff(arr[:, :3], axis=0), axis=1)
    if arr[0, 3] != 0.0 or np.any(dt < 0.0) or np.any(
            step > _TRACK_SPEED_SLACK * top_m_s * dt + 0.05):
        raise _Invalid(RejectReason.IMPOSSIBLE_TRAJECTORY,
                       "plan.track_enu_t: times must increase from 0 at a flyable speed")
    return times, tuple(track)


def _check_inside(wps: tuple[Vec3, ...], fence: Geofence, margin_m: float) -> None:
    """IMPOSSIBLE_TRAJECTORY when a waypoint lies outside ``fence`` by more than ``margin_m``."""
    pts = np.array(wps)
    if len(fence.polygon) >= 3:
        outside_m = float(polygon_outside_distance(pts[:, :2], np.array(fence.polygon)).max())
        if outside_m > margin_m:
            raise _Invalid(RejectReason.IMPOSSIBLE_TRAJECTORY,
                           f"plan.waypoints_enu: {outside_m:.0f} m outside the geofence")
    low, high = float(pts[:, 2].min()), float(pts[:, 2].max())
    if low < fence.min_altitude_m - margin_m or high > fence.max_altitude_m + margin_m:
        raise _Invalid(RejectReason.IMPOSSIBLE_TRAJECTORY,
                       f"plan.waypoints_enu: altitude {low:.0f}..{high:.0f} m outside the "
                       f"geofence's {fence.min_altitude_m:.0f}..{fence.max_altitude_m:.0f} m")


def _sender(msg: Message) -> str | None:
    if isinstance(msg, EpochAnnounce):
        return msg.announcer
    if isinstance(msg, Go):
        return None
    return msg.uav


def _parse(mission: str, key: str, payload: bytes, lim: Limits) -> Message:
    if len(payload) > lim.max_bytes:
        raise _Invalid(RejectReason.OVERSIZE, f"{len(payload)} bytes > {lim.max_bytes}")
    parsed_key = keys.parse(mission, key)
    if parsed_key is None or parsed_key.topic is Topic.ALIVE:
        raise _Invalid(RejectReason.BAD_KEY, f"not a message key of mission {mission!r}")
    try:
        obj = json.loads(payload, parse_constant=_reject_constant)
    except (ValueError, RecursionError) as exc:  # UnicodeDecodeError is a ValueError
        raise _Invalid(RejectReason.NOT_JSON, type(exc).__name__) from None
    if not isinstance(obj, dict):
        raise _Invalid(RejectReason.NOT_JSON, "not a JSON object")
    version = obj.get("v")
    if isinstance(version, bool) or version != SCHEMA_VERSION:
        raise _Invalid(RejectReason.BAD_VERSION, f"schema version {version!r} != {SCHEMA_VERSION}")
    kind = obj.get("type")
    msg: Message
    if kind == "state":
        msg = _decode_state(_Fields(obj, "state", _STATE_FIELDS), lim)
    elif kind == "epoch":
        msg = _decode_epoch(_Fields(obj, "epoch", _EPOCH_FIELDS), lim)
    elif kind == "alloc":
        msg = _decode_alloc(_Fields(obj, "alloc", _ALLOC_FIELDS), lim)
    elif kind == "plan":
        msg = _decode_plan(_Fields(obj, "plan", _PLAN_FIELDS), lim)
    elif kind == "go":
        f = _Fields(obj, "go", _GO_FIELDS)
        msg = Go(mission=f.id_("mission"), issued_by=f.str_("issued_by", _NAME_RE))
    else:
        raise _Invalid(RejectReason.UNKNOWN_TYPE, f"type {kind!r}")
    expected_topic = None if isinstance(msg, Go) else Topic(TYPE_OF[type(msg)])
    if parsed_key.topic is not expected_topic:
        raise _Invalid(RejectReason.BAD_KEY, f"{TYPE_OF[type(msg)]} message on key {key!r}")
    if isinstance(msg, Go) and msg.mission != mission:
        raise _Invalid(RejectReason.SENDER_MISMATCH, "go for another mission")
    sender = _sender(msg)
    if sender is not None and sender != parsed_key.uav:
        raise _Invalid(
            RejectReason.SENDER_MISMATCH, f"payload sender {sender!r} on key of {parsed_key.uav!r}"
        )
    return msg


def decode(mission: str, key: str, payload: bytes, limits: Limits | None = None) -> Decoded:
    """Decode and validate one payload received on ``key``; never raises on bad input."""
    try:
        return _parse(mission, key, payload, limits or Limits())
    except _Invalid as exc:
        return Rejected(exc.reason, exc.detail)


class Decoder:
    """A mission's decoder that counts every rejection."""

    def __init__(self, mission: str, limits: Limits | None = None) -> None:
        self.mission = keys.validate_id(mission, "mission")
        self.limits = limits or Limits()
        self.drops = DropCounter()
        self.last_rejection: Rejected | None = None

    def decode(self, key: str, payload: bytes) -> Message | None:
        """The message, or None when rejected (counted in ``drops``)."""
        result = decode(self.mission, key, payload, self.limits)
        if isinstance(result, Rejected):
            self.drops.add(result.reason)
            self.last_rejection = result
            return None
        return result
