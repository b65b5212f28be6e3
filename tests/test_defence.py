"""Defence in depth against a certified peer that lies under its own id: what never reaches the
planner. The decoder judges what a message can say (mission limits: the vehicles' top speed, the
geofence, the size); the epoch machine what it may say now (no epoch from the past or the far
future); membership who may speak at all (no duplicated UAV id)."""

from __future__ import annotations

from pathlib import Path

import pytest

from agent.mission.config import load_mission
from agent.protocol.epoch import Adopt, Drop, EpochMachine
from agent.swarm import keys
from agent.swarm.bus import LivelinessChange
from agent.swarm.decode import Decoder
from agent.swarm.keys import Topic
from agent.swarm.membership import LiveSet
from agent.swarm.messages import (
    MAX_MESSAGE_BYTES,
    EpochAnnounce,
    Limits,
    MemberSnapshot,
    PlanCommit,
    RejectReason,
    encode,
)

ROOT = Path(__file__).resolve().parents[1]
MISSION = load_mission(ROOT / "mission_configs" / "paper-2uav.yaml")
KEY = keys.uav_key(MISSION.name, Topic.PLAN, "uav2")


def mission_decoder() -> Decoder:
    """The decoder as the agent runtime builds it for its mission."""
    return Decoder(MISSION.name, Limits(plan_max_speed_m_s=MISSION.agent.vehicle_max_speed_m_s,
                                        geofence=MISSION.scene.geofence))


def commit(**overrides: object) -> PlanCommit:
    fields: dict[str, object] = dict(
        epoch=3, uav="uav2", revision=0, priority=1, channel="bottom",
        waypoints_enu=((0.0, -20.0, 30.0), (700.0, -300.0, 30.0), (1400.0, -20.0, 30.0)),
        speed_m_s=10.0, depart_s=0.0)
    fields.update(overrides)
    return PlanCommit(**fields)  # type: ignore[arg-type]


@pytest.mark.parametrize(("overrides", "detail"), [
    ({"speed_m_s": 12.5}, "speed_m_s"),  # above the vehicles' 12 m/s, below the decoder's 40
    ({"waypoints_enu": ((0.0, -20.0, 30.0), (700.0, -900.0, 30.0))}, "outside the geofence"),
    ({"waypoints_enu": ((0.0, -20.0, 30.0), (3000.0, 0.0, 30.0))}, "outside the geofence"),
    ({"waypoints_enu": ((0.0, -20.0, 30.0), (100.0, 0.0, 400.0))}, "altitude"),
])
def test_physically_impossible_commits_are_dropped_and_counted(
        overrides: dict[str, object], detail: str) -> None:
    decoder = mission_decoder()
    assert decoder.decode(KEY, encode(commit())) == commit()  # the honest one passes
    assert decoder.decode(KEY, encode(commit(**overrides))) is None
    assert decoder.drops[RejectReason.IMPOSSIBLE_TRAJECTORY] == 1
    assert decoder.last_rejection is not None and detail in decoder.last_rejection.detail
    # Without the mission's limits the same commit would be accepted: the check is the mission's.
    assert Decoder(MISSION.name).decode(KEY, encode(commit(**overrides))) is not None


def test_a_commit_just_outside_the_fence_within_the_margin_passes() -> None:
    near = commit(waypoints_enu=((-160.0, 0.0, 30.0), (100.0, 0.0, 30.0)))  # 10 m out
    assert mission_decoder().decode(KEY, encode(near)) == near


def test_oversized_payloads_are_dropped_before_parsing() -> None:
    decoder = mission_decoder()
    assert decoder.decode(KEY, b" " * (MAX_MESSAGE_BYTES + 1)) is None
    assert decoder.drops[RejectReason.OVERSIZE] == 1


def announce(epoch: int, announcer: str = "uav1") -> EpochAnnounce:
    members = ("uav1", "uav2")
    return EpochAnnounce(epoch, announcer, members,
                         tuple(MemberSnapshot(u, (0.0, 0.0, 30.0)) for u in members), 7, 0.5)


def test_epochs_from_the_past_or_far_future_never_reach_the_planner() -> None:
    machine = EpochMachine("uav2")
    machine.notify_live(["uav1"], 0.0)
    assert isinstance(machine.notify_announce(announce(5), 0.1)[0], Adopt)
    for epoch, reason in ((4, RejectReason.STALE_EPOCH),
                          (5 + machine.params.max_epoch_jump + 1, RejectReason.FUTURE_EPOCH)):
        actions = machine.notify_announce(announce(epoch), 0.2)
        assert actions == [Drop(reason, f"epoch {epoch} from uav1")]
        assert machine.current_id == (5, "uav1")
    late = commit(epoch=4, uav="uav1", priority=0)
    assert machine.notify_commit(late, 0.3)[0] == Drop(RejectReason.STALE_EPOCH,
                                                       "commit of uav1 for epoch 4 < 5")
    assert machine.round is not None and machine.round.commits() == {}


def test_two_agents_claiming_one_id_are_reported_until_one_leaves() -> None:
    live = LiveSet(MISSION.name)
    a, b = keys.alive(MISSION.name, "uav1", "a"), keys.alive(MISSION.name, "uav1", "b")
    assert [e.kind for e in live.apply(LivelinessChange(a, True), 0.0)] == ["join"]
    assert [e.kind for e in live.apply(LivelinessChange(b, True), 0.1)] == ["duplicate"]
    assert live.duplicates == {"uav1"} and live.live == {"uav1"}
    assert live.apply(LivelinessChange(a, False), 0.2) == []
    assert live.duplicates == frozenset() and live.live == {"uav1"}
