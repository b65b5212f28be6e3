"""The live view's model and snapshot (agent.watch.model, agent.watch.picture): a flight
replayed as messages with arrival times, no bus, no clock."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any, cast

import numpy as np
import pytest

from agent.mission.config import load_mission
from agent.swarm import keys
from agent.swarm.bus import Bus, LivelinessChange
from agent.swarm.keys import Topic
from agent.swarm.messages import (
    AllocationDigest,
    EpochAnnounce,
    Go,
    MemberSnapshot,
    PlanCommit,
    State,
    Status,
    encode,
)
from agent.watch.model import WatchModel, nearest_plan_time
from agent.watch.observer import Observer
from agent.watch.picture import STATES, Clock, closest_pair, picture
from agent.watch.scene import scene_json
from planners.scene import Trajectory

ROOT = Path(__file__).resolve().parents[1]
M = "paper-4uav"
T0 = 1000.0
"""Wall instant of the first message [s]."""


def state(uav: str, pos: tuple[float, float, float], seq: int, status: Status = Status.FLYING,
          vel: tuple[float, float, float] = (10.0, 0.0, 0.0), epoch: int = 1,
          instance: str = "i1") -> State:
    return State(uav, instance, pos, None, vel, 0.9, status, epoch, "ab" * 4, True, seq, "uav1")


def commit(uav: str, epoch: int = 1, revision: int = 0, y: float = 0.0,
           depart_s: float = 0.0) -> PlanCommit:
    return PlanCommit(epoch, uav, revision, 0, "top", ((0.0, y, 30.0), (1000.0, y, 30.0)),
                      10.0, depart_s)


def token(uav: str, alive: bool = True, instance: str = "i1") -> LivelinessChange:
    return LivelinessChange(keys.alive(M, uav, instance), alive)


def announce(epoch: int, members: tuple[str, ...], announcer: str = "uav1",
             start_in_s: float = 0.5) -> EpochAnnounce:
    snap = tuple(MemberSnapshot(u, (0.0, 0.0, 30.0), airborne=True) for u in members)
    return EpochAnnounce(epoch, announcer, members, snap, 7, start_in_s)


def by_id(snap: dict[str, Any]) -> dict[str, dict[str, Any]]:
    return {u["id"]: u for u in snap["uavs"]}


def flying_pair(speedup: float = 1.0) -> WatchModel:
    """uav1 and uav2 on parallel plans 40 m apart, epoch 1 starting at T0 + 0.5."""
    m = WatchModel(M, speedup=speedup)
    m.token(token("uav1"), T0)
    m.token(token("uav2"), T0)
    m.message(announce(1, ("uav1", "uav2")), T0)
    m.message(commit("uav1", y=0.0), T0 + 0.1)
    m.message(commit("uav2", y=40.0), T0 + 0.1)
    return m


def test_a_lost_uavs_ghost_flies_on_along_its_plan_on_the_epochs_clock() -> None:
    m = flying_pair(speedup=5.0)
    m.message(state("uav2", (50.0, 40.0, 30.0), 1), T0 + 1.5)  # 1 s wall = 5 s plan: 50 m
    m.token(token("uav2", alive=False), T0 + 2.0)
    snap = picture(m, T0 + 4.5, Clock(T0, 5.0), 20.0)  # 4 s wall after the start: 20 s plan
    u2 = by_id(snap)["uav2"]
    assert u2["state"] == "lost" and not u2["live"]
    assert u2["ghost_enu"] == pytest.approx([200.0, 40.0, 30.0])
    assert u2["position_enu"] == [50.0, 40.0, 30.0]  # what it last said, kept
    assert u2["plan"]["plan_t_s"] == pytest.approx(20.0)
    assert snap["lost"] == ["uav2"]
    assert [e["kind"] for e in snap["events"]] == ["join", "join", "epoch", "plan", "plan",
                                                   "loss"]


def test_a_lost_uav_without_a_plan_clock_is_a_ghost_where_it_was() -> None:
    m = WatchModel(M)
    m.token(token("uav3"), T0)
    m.message(state("uav3", (5.0, 6.0, 30.0), 1, Status.HOLDING, vel=(0.0, 0.0, 0.0)), T0)
    m.token(token("uav3", alive=False), T0 + 1)
    assert by_id(picture(m, T0 + 9, Clock(), 20.0))["uav3"]["ghost_enu"] == [5.0, 6.0, 30.0]


def test_position_state_age_deviation_and_heading_of_a_live_uav() -> None:
    m = flying_pair()
    m.message(state("uav1", (40.0, 3.0, 30.0), 1, vel=(0.0, 10.0, 0.0)), T0 + 5.0)
    u1 = by_id(picture(m, T0 + 5.25, Clock(), 20.0))["uav1"]
    # at T0 + 5.0 the plan (10 m/s from T0 + 0.5) is at e = 45: 5 m behind, 3 m off
    assert u1["deviation_m"] == pytest.approx((5.0**2 + 3.0**2) ** 0.5, abs=0.01)
    assert u1["planned_enu"] == pytest.approx([47.5, 0.0, 30.0])
    assert u1["age_s"] == pytest.approx(0.25)
    assert u1["heading_deg"] == pytest.approx(0.0)  # north
    assert (u1["state"], u1["status"], u1["epoch"], u1["channel"]) == ("flying", "flying", 1,
                                                                        "top")
    # an older State (reordered) changes nothing; a slow one keeps the last heading
    m.message(state("uav1", (0.0, 0.0, 30.0), 0), T0 + 5.1)
    m.message(state("uav1", (41.0, 3.0, 30.0), 2, vel=(0.1, 0.0, 0.0)), T0 + 5.2)
    u1 = by_id(picture(m, T0 + 5.25, Clock(), 20.0))["uav1"]
    assert u1["position_enu"][0] == 41.0 and u1["heading_deg"] == pytest.approx(0.0)


@pytest.mark.parametrize(("status", "shown"), [
    (Status.STARTING, "waiting"), (Status.WAITING, "waiting"), (Status.TAKING_OFF, "climbing"),
    (Status.JOINING, "climbing"), (Status.FLYING, "flying"), (Status.HOLDING, "holding"),
    (Status.ARRIVED, "arrived"), (Status.STOPPING, "lost"),
])
def test_every_status_is_one_of_the_pages_states(status: Status, shown: str) -> None:
    m = WatchModel(M)
    m.token(token("uav1"), T0)
    m.message(state("uav1", (0.0, 0.0, 0.0), 1, status), T0)
    assert by_id(picture(m, T0, Clock(), 20.0))["uav1"]["state"] == shown
    assert shown in STATES


def test_the_winning_announcement_sets_the_plan_clock_and_republications_do_not() -> None:
    m = WatchModel(M)
    m.message(announce(3, ("uav2", "uav3"), announcer="uav2", start_in_s=1.0), T0)
    m.message(announce(3, ("uav2", "uav3"), announcer="uav2", start_in_s=-4.0), T0 + 5.0)
    assert m.plan_time(3, T0 + 1.0) == 0.0
    m.message(announce(3, ("uav1", "uav2", "uav3"), announcer="uav1", start_in_s=0.5), T0 + 2)
    assert m.current is not None and m.current.announcer == "uav1"  # lower id wins a tie
    assert m.plan_time(3, T0 + 2.5) == 0.0
    m.message(announce(3, ("uav2", "uav3"), announcer="uav2", start_in_s=0.5), T0 + 3)
    assert m.current.announcer == "uav1"
    assert m.plan_time(9, T0) is None
    m.message(announce(4, ("uav1", "uav2", "uav4")), T0 + 4)
    texts = [e.text for e in m.events]
    assert texts == ["epoch 3 announced by uav2: 2 members", "epoch 3 announced by uav1: 3 members",
                     "epoch 4 announced by uav1: 3 members, +uav4, -uav3"]


def test_a_missed_announcements_clock_is_estimated_from_a_flying_uav() -> None:
    m = WatchModel(M, speedup=2.0)
    m.message(commit("uav1", epoch=4), T0)
    m.message(state("uav1", (100.0, 0.0, 30.0), 1, epoch=4), T0 + 3.0)  # 10 s into its plan
    assert m.rounds[4].estimated
    assert m.plan_time(4, T0 + 3.0) == pytest.approx(10.0)
    m.message(announce(4, ("uav1",)), T0 + 4.0)  # the real one replaces the estimate
    assert not m.rounds[4].estimated


def test_nearest_plan_time_projects_onto_the_polyline() -> None:
    traj = Trajectory("u", np.array([[0, 0, 0], [100, 0, 0], [100, 100, 0]], dtype=np.float64),
                      10.0, depart_s=5.0)
    assert nearest_plan_time(traj, (50.0, 3.0, 0.0)) == pytest.approx(10.0)
    assert nearest_plan_time(traj, (104.0, 50.0, 0.0)) == pytest.approx(20.0)
    assert nearest_plan_time(traj, (-50.0, 0.0, 0.0)) == pytest.approx(5.0)


def test_digest_agreement_per_epoch_and_a_mismatch_event() -> None:
    m = flying_pair()
    m.message(AllocationDigest(1, "uav1", "aa" * 32, (("uav1", "top"), ("uav2", "top"))), T0)
    snap = picture(m, T0, Clock(), 20.0)
    assert snap["rounds"][0]["agreement"] == "pending"
    m.message(AllocationDigest(1, "uav2", "aa" * 32), T0)
    assert picture(m, T0, Clock(), 20.0)["rounds"][0]["agreement"] == "agreed"
    m.message(announce(2, ("uav1", "uav2")), T0 + 1)
    m.message(AllocationDigest(2, "uav1", "aa" * 32), T0 + 1)
    m.message(AllocationDigest(2, "uav2", "bb" * 32), T0 + 1)
    snap = picture(m, T0 + 1, Clock(), 20.0)
    assert [(r["epoch"], r["agreement"]) for r in snap["rounds"]] == [(1, "agreed"),
                                                                       (2, "mismatch")]
    assert snap["rounds"][0]["digests"] == [{"digest": "aa" * 6, "uavs": ["uav1", "uav2"]}]
    assert snap["rounds"][1]["digests"] == [{"digest": "aa" * 6, "uavs": ["uav1"]},
                                            {"digest": "bb" * 6, "uavs": ["uav2"]}]
    assert snap["events"][-1]["kind"] == "digest_mismatch"
    assert snap["epoch"] == 2 and snap["announcer"] == "uav1"


def test_replans_and_stale_commits() -> None:
    m = flying_pair()
    m.message(commit("uav1", revision=1, y=5.0), T0 + 1)
    m.message(commit("uav1", revision=0, y=9.0), T0 + 2)  # late: ignored
    m.message(commit("uav1", epoch=2), T0 + 3)
    kinds = [(e.kind, e.uav, e.epoch) for e in m.events][-2:]
    assert kinds == [("replan", "uav1", 1), ("plan", "uav1", 2)]
    assert m.uavs["uav1"].commit == commit("uav1", epoch=2)


def test_the_closest_pair_counts_ghosts_and_is_judged_against_d_s() -> None:
    m = flying_pair()
    m.message(state("uav1", (45.0, 0.0, 30.0), 1), T0 + 5.0)
    m.message(state("uav2", (45.0, 40.0, 30.0), 1), T0 + 5.0)
    snap = picture(m, T0 + 5.0, Clock(), 50.0)
    assert snap["closest"] == {"uavs": ["uav1", "uav2"], "distance_m": 40.0,
                               "safe_distance_m": 50.0, "ok": False, "ghost": False}
    m.token(token("uav2", alive=False), T0 + 5.0)
    m.message(state("uav1", (95.0, 0.0, 30.0), 2), T0 + 10.0)
    c = picture(m, T0 + 10.0, Clock(), 20.0)["closest"]
    assert c["ghost"] and c["ok"] and c["distance_m"] == pytest.approx(40.0)
    assert closest_pair([], 20.0) is None


def test_drops_become_one_event_per_batch_and_repeated_gos_one_event() -> None:
    mission = load_mission(ROOT / "mission_configs" / "paper-4uav.yaml")
    m = WatchModel(M)
    obs = Observer(cast(Bus, None), mission, m, clock=lambda: T0)
    key = keys.uav_key(M, Topic.STATE, "uav1")
    obs.accept(key, b"not json")
    obs.accept(key, encode(state("uav2", (0.0, 0.0, 0.0), 1)))  # sender is not the key's UAV
    obs.accept(key, encode(state("uav1", (0.0, 0.0, 0.0), 1)))
    for _ in range(5):
        obs.accept(keys.go(M), encode(Go(M)))
    m.dropped(dict(obs.decoder.drops.counts), T0)
    m.dropped(dict(obs.decoder.drops.counts), T0 + 1)  # nothing new: no event
    snap = picture(m, T0, Clock(), 20.0)
    assert snap["drops"] == {"not_json": 1, "sender_mismatch": 1} and snap["drops_total"] == 2
    assert [e["kind"] for e in snap["events"]] == ["go", "dropped"]
    assert snap["messages"] == 6
    assert list(by_id(snap)) == ["uav1"]


def test_the_scene_has_the_missions_geometry_in_enu() -> None:
    mission = load_mission(ROOT / "mission_configs" / "paper-4uav.yaml")
    scene = scene_json(mission)
    assert scene["mission"] == "paper-4uav"
    assert scene["threats"] == [{"name": "radar", "center_enu": [700.0, 0.0], "radius_m": 200.0}]
    assert [c["name"] for c in scene["channels"]] == ["top", "bottom"]
    assert scene["channels"][0]["gate_enu"] == [[700.0, 200.0], [700.0, 500.0]]
    assert len(scene["geofence"]["polygon_enu"]) == 4
    assert len(scene["target_slots_enu"]) >= 4 and len(scene["fleet"]) == 4
    assert scene["start_area"] == {"center_enu": [0.0, 0.0], "radius_m": 60.0}


def test_the_frame_cache_never_shows_a_stale_entry() -> None:
    m = flying_pair()
    cache: dict[str, Any] = {}
    steps: list[Callable[[], None]] = [
        lambda: m.message(state("uav1", (40.0, 3.0, 30.0), 1), T0 + 5.0),
        lambda: m.message(AllocationDigest(1, "uav2", "aa" * 32, (("uav2", "bottom"),)), T0 + 5),
        lambda: m.message(state("uav2", (41.0, 40.0, 30.0), 1, Status.HOLDING), T0 + 5.5),
        lambda: m.message(commit("uav1", revision=1, y=2.0), T0 + 6.0),
        lambda: m.token(token("uav2", alive=False), T0 + 6.5),
        lambda: None,
    ]
    for i, step in enumerate(steps):
        step()
        now = T0 + 7.0 + i
        assert picture(m, now, Clock(), 20.0, cache=cache) == picture(m, now, Clock(), 20.0)
    assert by_id(picture(m, T0 + 20, Clock(), 20.0, cache=cache))["uav2"]["state"] == "lost"
