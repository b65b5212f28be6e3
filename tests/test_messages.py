"""The wire messages: round trips, and the strict decoder's rejections (never an exception)."""

from __future__ import annotations

import json
import os
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agent.swarm import keys
from agent.swarm.decode import Decoder, decode
from agent.swarm.keys import Topic
from agent.swarm.messages import (
    AllocationDigest,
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
    encode,
    trajectory_of,
    waypoints_of,
)

MISSION = "paper-4uav"

ids = st.from_regex(r"[a-z][a-z0-9]{0,7}", fullmatch=True)
coord = st.floats(-5000, 5000, allow_nan=False)
vec3 = st.tuples(coord, coord, st.floats(0, 500))
speed3 = st.tuples(*(st.floats(-30, 30),) * 3)


@st.composite
def states(draw: st.DrawFn) -> State:
    return State(
        uav=draw(ids),
        instance=draw(st.from_regex(r"[0-9a-f]{16}", fullmatch=True)),
        position_enu=draw(vec3),
        geodetic=draw(
            st.none() | st.tuples(st.floats(-90, 90), st.floats(-180, 180), st.floats(-500, 9000))
        ),
        velocity_enu=draw(speed3),
        battery_fraction=draw(st.floats(0, 1)),
        status=draw(st.sampled_from(Status)),
        epoch=draw(st.integers(0, 10**6)),
        digest=draw(st.from_regex(r"[0-9a-f]{0,64}", fullmatch=True)),
        vehicle_link_up=draw(st.booleans()),
        seq=draw(st.integers(0, 10**9)),
    )


@st.composite
def announcements(draw: st.DrawFn) -> EpochAnnounce:
    members = sorted(draw(st.sets(ids, min_size=1, max_size=6)), key=keys.id_order_key)
    snaps = tuple(MemberSnapshot(m, draw(vec3), draw(speed3), draw(st.booleans())) for m in members)
    return EpochAnnounce(
        epoch=draw(st.integers(1, 10**6)),
        announcer=draw(st.sampled_from(members)),
        members=tuple(members),
        snapshot=snaps,
        seed=draw(st.integers(0, 2**63 - 1)),
        start_in_s=draw(st.floats(0, 60)),
    )


@st.composite
def commits(draw: st.DrawFn) -> PlanCommit:
    return PlanCommit(
        epoch=draw(st.integers(1, 10**6)),
        uav=draw(ids),
        revision=draw(st.integers(0, 100)),
        priority=draw(st.integers(0, 63)),
        channel=draw(st.sampled_from(["top", "bottom", "left gate"])),
        waypoints_enu=tuple(draw(st.lists(vec3, min_size=2, max_size=64))),
        speed_m_s=draw(st.floats(0.1, 40)),
        depart_s=draw(st.floats(-100, 100)),
    )


digests = st.builds(
    AllocationDigest,
    epoch=st.integers(1, 10**6),
    uav=ids,
    digest=st.from_regex(r"[0-9a-f]{64}", fullmatch=True),
    allocation=st.lists(st.tuples(ids, st.sampled_from(["top", "bottom"])), max_size=8).map(tuple),
)

messages = st.one_of(states(), announcements(), commits(), digests)


def key_of(msg: Message) -> str:
    if isinstance(msg, Go):
        return keys.go(MISSION)
    if isinstance(msg, EpochAnnounce):
        return keys.uav_key(MISSION, Topic.EPOCH, msg.announcer)
    topic = {State: Topic.STATE, AllocationDigest: Topic.ALLOC, PlanCommit: Topic.PLAN}
    return keys.uav_key(MISSION, topic[type(msg)], msg.uav)


@settings(max_examples=80, deadline=None)
@given(messages)
def test_every_valid_message_survives_the_round_trip(msg: Message) -> None:
    assert decode(MISSION, key_of(msg), encode(msg)) == msg


def test_go_round_trip_and_other_mission_rejected() -> None:
    go = Go(MISSION)
    assert decode(MISSION, keys.go(MISSION), encode(go)) == go
    other = encode(Go("other"))
    assert decode(MISSION, keys.go(MISSION), other) == Rejected(
        RejectReason.SENDER_MISMATCH, "go for another mission"
    )


def _state(**overrides: Any) -> dict[str, Any]:
    msg = State(
        "uav1", "ab12", (1.0, 2.0, 30.0), None, (0.0, 0.0, 0.0), 0.9, Status.FLYING, 3, "ab", True
    )
    obj: dict[str, Any] = json.loads(encode(msg))
    obj.update(overrides)
    return obj


STATE_KEY = keys.uav_key(MISSION, Topic.STATE, "uav1")


@pytest.mark.parametrize(
    ("payload", "reason"),
    [
        (b"\xff\xfe", RejectReason.NOT_JSON),
        (b"[" * 10_000 + b"]" * 10_000, RejectReason.NOT_JSON),
        (b"[1, 2]", RejectReason.NOT_JSON),
        (json.dumps(_state(v=2)).encode(), RejectReason.BAD_VERSION),
        (json.dumps(_state(v=True)).encode(), RejectReason.BAD_VERSION),
        (json.dumps(_state(type="bogus")).encode(), RejectReason.UNKNOWN_TYPE),
        (json.dumps(_state(uav="uav2")).encode(), RejectReason.SENDER_MISMATCH),
        (json.dumps(_state(extra=1)).encode(), RejectReason.BAD_FIELD),
        (json.dumps(_state(epoch=True)).encode(), RejectReason.BAD_FIELD),
        (json.dumps(_state(epoch=-1)).encode(), RejectReason.OUT_OF_RANGE),
        (json.dumps(_state(status="dancing")).encode(), RejectReason.BAD_FIELD),
        (json.dumps(_state(battery_fraction=1.5)).encode(), RejectReason.OUT_OF_RANGE),
        (json.dumps(_state(position_enu=[1, 2])).encode(), RejectReason.BAD_FIELD),
        (json.dumps(_state(position_enu=[1e9, 2, 3])).encode(), RejectReason.OUT_OF_RANGE),
        (json.dumps(_state(velocity_enu=[0, 300, 0])).encode(), RejectReason.OUT_OF_RANGE),
        (json.dumps(_state(uav="a/b")).encode(), RejectReason.OUT_OF_RANGE),
        (json.dumps(_state(uav="*")).encode(), RejectReason.OUT_OF_RANGE),
        (json.dumps(_state(epoch="3")).encode(), RejectReason.BAD_FIELD),
        (b'{"v":1,"type":"state","epoch":' + b"9" * 5000 + b"}", RejectReason.NOT_JSON),
        (json.dumps(_state()).replace("0.9", "NaN").encode(), RejectReason.OUT_OF_RANGE),
        (b" " * 40_000, RejectReason.OVERSIZE),
    ],
)
def test_bad_state_payloads_are_rejected_with_their_reason(
    payload: bytes, reason: RejectReason
) -> None:
    result = decode(MISSION, STATE_KEY, payload)
    assert isinstance(result, Rejected)
    assert result.reason is reason, result.detail


def test_message_on_the_wrong_key_is_rejected() -> None:
    payload = encode(State(**{**_state_fields(), "uav": "uav1"}))
    for key, reason in [
        (keys.uav_key(MISSION, Topic.PLAN, "uav1"), RejectReason.BAD_KEY),
        (keys.uav_key("other", Topic.STATE, "uav1"), RejectReason.BAD_KEY),
        (keys.alive(MISSION, "uav1", "ab12"), RejectReason.BAD_KEY),
        ("swarmplan/paper-4uav/state/uav1/x", RejectReason.BAD_KEY),
        (keys.uav_key(MISSION, Topic.STATE, "uav2"), RejectReason.SENDER_MISMATCH),
    ]:
        result = decode(MISSION, key, payload)
        assert isinstance(result, Rejected) and result.reason is reason, key


def _state_fields() -> dict[str, Any]:
    obj = _state()
    del obj["v"], obj["type"]
    obj["position_enu"] = tuple(obj["position_enu"])
    obj["velocity_enu"] = tuple(obj["velocity_enu"])
    obj["status"] = Status(obj["status"])
    return obj


def test_impossible_trajectories_and_inconsistent_announcements_rejected() -> None:
    commit = PlanCommit(1, "uav1", 0, 0, "top", ((0, 0, 30), (100, 0, 30)), 10.0, 0.0)
    plan_key = keys.uav_key(MISSION, Topic.PLAN, "uav1")
    fast = json.loads(encode(commit)) | {"speed_m_s": 400.0}
    one_wp = json.loads(encode(commit)) | {"waypoints_enu": [[0, 0, 30]]}
    many = json.loads(encode(commit)) | {"waypoints_enu": [[0, 0, 30]] * 65}
    for obj, reason in [
        (fast, RejectReason.IMPOSSIBLE_TRAJECTORY),
        (one_wp, RejectReason.BAD_FIELD),
        (many, RejectReason.TOO_MANY),
    ]:
        result = decode(MISSION, plan_key, json.dumps(obj).encode())
        assert isinstance(result, Rejected) and result.reason is reason

    snap = MemberSnapshot("uav1", (0.0, 0.0, 0.0))
    ann = EpochAnnounce(2, "uav1", ("uav1",), (snap,), 7, 0.5)
    epoch_key = keys.uav_key(MISSION, Topic.EPOCH, "uav1")
    base = json.loads(encode(ann))
    two = [
        {"uav": u, "position_enu": [0, 0, 0], "velocity_enu": [0, 0, 0], "airborne": False}
        for u in ("uav10", "uav2")
    ]
    for obj in [
        base | {"members": ["uav10", "uav2"], "snapshot": two},  # not in priority order
        base | {"members": ["uav1", "uav1"], "snapshot": [base["snapshot"][0]] * 2},
        base | {"members": ["uav2"], "snapshot": []},  # announcer not a member, snapshot short
        base | {"epoch": 0},
    ]:
        result = decode(MISSION, epoch_key, json.dumps(obj).encode())
        assert isinstance(result, Rejected) and result.reason is RejectReason.OUT_OF_RANGE


def test_decoder_counts_each_rejection_by_reason() -> None:
    decoder = Decoder(MISSION, Limits(max_bytes=2000))
    good = encode(State(**_state_fields()))
    assert decoder.decode(STATE_KEY, good) is not None
    assert decoder.decode(STATE_KEY, b"{") is None
    assert decoder.decode(STATE_KEY, b" " * 2001) is None
    assert decoder.decode(keys.uav_key(MISSION, Topic.STATE, "uav9"), good) is None
    assert decoder.drops.as_dict() == {"not_json": 1, "oversize": 1, "sender_mismatch": 1}
    assert decoder.drops.total == 3


json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=20),
    lambda children: (
        st.lists(children, max_size=5) | st.dictionaries(st.text(max_size=10), children, max_size=5)
    ),
    max_leaves=30,
)


@settings(max_examples=int(os.environ.get("SWARMPLAN_FUZZ_EXAMPLES", "150")), deadline=None)
@given(
    msg=messages,
    path_choice=st.integers(0, 1000),
    replacement=json_values,
    raw=st.binary(max_size=200),
)
def test_fuzzed_payloads_never_raise(
    msg: Message, path_choice: int, replacement: object, raw: bytes
) -> None:
    """Mutate one field of a valid message (or send noise): a message or a Rejected, nothing else.

    The 10,000-input fuzz of issue 7 is this test with ``SWARMPLAN_FUZZ_EXAMPLES=10000``.
    """
    key = key_of(msg)
    obj = json.loads(encode(msg))
    names = sorted(obj)
    obj[names[path_choice % len(names)]] = replacement
    for payload in (json.dumps(obj).encode(), raw):
        result = decode(MISSION, key, payload)
        assert isinstance(result, Rejected | State | EpochAnnounce | AllocationDigest | PlanCommit)


@settings(max_examples=40, deadline=None)
@given(commits())
def test_commit_and_planner_trajectory_convert_both_ways(commit: PlanCommit) -> None:
    traj = trajectory_of(commit)
    assert (traj.uav_id, traj.speed_m_s, traj.depart_s) == (
        commit.uav,
        commit.speed_m_s,
        commit.depart_s,
    )
    assert waypoints_of(traj) == commit.waypoints_enu
