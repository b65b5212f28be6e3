"""Ground-truth analysis and the report of ``sim``, on synthetic data with known answers."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pymap3d
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agent.sim.report import (
    FaultRecord,
    UavFate,
    build_report,
    digests_by_epoch,
    read_events,
    replan_latencies,
)
from agent.sim.track import (
    TRACK_HEADER,
    ThreatCircle,
    TrackRow,
    UavTrack,
    merge_tracks,
    pair_min_distance,
    read_track_rows,
    separation,
    threat_hits,
    tracks_enu,
    write_track_csv,
)

ORIGIN = (47.397742, 8.545594, 488.0)


def line_track(uav: str, t: np.ndarray, p0: tuple[float, float, float],
               v: tuple[float, float, float]) -> UavTrack:  # fmt: skip
    """Straight, constant-velocity motion sampled at ``t``."""
    enu = np.asarray(p0)[None, :] + t[:, None] * np.asarray(v)[None, :]
    return UavTrack(uav, t.astype(float), enu)


def geo_rows(track: UavTrack) -> list[TrackRow]:
    lat, lon, alt = pymap3d.enu2geodetic(track.enu[:, 0], track.enu[:, 1], track.enu[:, 2], *ORIGIN)
    return [TrackRow(float(t), track.uav, f"{a:.9f}", f"{b:.9f}", f"{c:.3f}")
            for t, a, b, c in zip(track.t_s, lat, lon, alt, strict=True)]  # fmt: skip


def test_crossing_tracks_closest_approach_between_samples() -> None:
    # a: x = -100 + 10 t; b: y = -80 + 10 t. |rel|^2 = (10t-100)^2 + (10t-80)^2, least at t = 9
    a = line_track("a", np.arange(0.0, 21.0, 2.0), (-100.0, 0.0, 30.0), (10.0, 0.0, 0.0))
    b = line_track("b", np.arange(1.0, 20.0, 2.0), (0.0, -80.0, 30.0), (0.0, 10.0, 0.0))
    d, t = pair_min_distance(a, b) or (math.nan, math.nan)
    assert d == pytest.approx(10.0 * math.sqrt(2.0), abs=1e-9)
    assert t == pytest.approx(9.0, abs=1e-9)


@settings(max_examples=40)
@given(
    offset=st.floats(-50.0, 50.0), dt=st.floats(0.05, 3.0), speed=st.floats(1.0, 20.0),
    gap=st.floats(0.0, 40.0),
)  # fmt: skip
def test_parallel_tracks_keep_their_gap(offset: float, dt: float, speed: float, gap: float) -> None:
    t = np.arange(0.0, 30.0, dt)
    a = line_track("a", t, (0.0, 0.0, 30.0), (speed, 0.0, 0.0))
    b = line_track("b", t + dt / 3, (offset, gap, 30.0), (speed, 0.0, 0.0))
    d, _ = pair_min_distance(a, b) or (math.nan, math.nan)
    assert d == pytest.approx(math.hypot(offset, gap), abs=1e-6)


def test_tracks_that_never_coexist_have_no_separation() -> None:
    a = line_track("a", np.arange(0.0, 5.0, 0.2), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0))
    b = line_track("b", np.arange(6.0, 9.0, 0.2), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0))
    assert pair_min_distance(a, b) is None
    sep = separation({"a": a, "b": b})
    assert sep.closest is None and sep.per_uav_m == {"a": math.inf, "b": math.inf}


def test_separation_overall_and_per_uav() -> None:
    t = np.arange(0.0, 10.0, 0.2)
    tr = {
        "uav1": line_track("uav1", t, (0.0, 0.0, 30.0), (5.0, 0.0, 0.0)),
        "uav2": line_track("uav2", t, (0.0, 25.0, 30.0), (5.0, 0.0, 0.0)),
        "uav3": line_track("uav3", t, (0.0, 100.0, 30.0), (5.0, 0.0, 0.0)),
    }
    sep = separation(tr)
    assert sep.closest is not None
    assert sep.closest.uavs == ("uav1", "uav2")
    assert sep.closest.distance_m == pytest.approx(25.0)
    assert sep.per_uav_m["uav3"] == pytest.approx(75.0)


def test_geodetic_round_trip_keeps_distances() -> None:
    t = np.arange(0.0, 20.0, 0.2)
    a = line_track("uav1", t, (0.0, 0.0, 30.0), (10.0, 0.0, 0.0))
    b = line_track("uav2", t, (50.0, 25.0, 30.0), (10.0, 0.0, 0.0))
    tr = tracks_enu(merge_tracks([geo_rows(a), geo_rows(b)]), ORIGIN)
    assert np.allclose(tr["uav1"].enu, a.enu, atol=0.01)
    sep = separation(tr)
    assert sep.closest is not None
    assert sep.closest.distance_m == pytest.approx(math.hypot(50.0, 25.0), abs=0.01)


def test_threat_samples_are_counted() -> None:
    threat = ThreatCircle("radar", (100.0, 0.0), 20.0)
    t = np.arange(0.0, 21.0, 1.0)  # x = 10 t: inside for 80 < x < 120, i.e. t = 9, 10, 11
    through = line_track("uav1", t, (0.0, 0.0, 30.0), (10.0, 0.0, 0.0))
    beside = line_track("uav2", t, (0.0, 20.0, 30.0), (10.0, 0.0, 0.0))  # touches, never inside
    hits = threat_hits({"uav1": through, "uav2": beside}, [threat])
    assert set(hits) == {"uav1"}
    assert hits["uav1"].samples == 3
    assert hits["uav1"].first_t_s == 9.0 and hits["uav1"].threat == "radar"


def test_merged_track_is_sorted_and_round_trips(tmp_path: Path) -> None:
    t = np.arange(0.0, 3.0, 0.2)
    a = geo_rows(line_track("uav1", t, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0)))
    b = geo_rows(line_track("uav2", t + 0.1, (0.0, 30.0, 0.0), (1.0, 0.0, 0.0)))
    out = tmp_path / "track.csv"
    write_track_csv(out, merge_tracks([b, a]))
    with out.open() as fh:
        rows = list(csv.reader(fh))
    assert tuple(rows[0]) == TRACK_HEADER
    times = [float(r[0]) for r in rows[1:]]
    assert times == sorted(times) and len(times) == len(a) + len(b)
    back = read_track_rows(out, "ignored")
    assert {r.uav for r in back} == {"uav1", "uav2"}
    assert back[0].lat == a[0].lat  # written as read: no precision lost


def test_a_torn_last_line_is_skipped(tmp_path: Path) -> None:
    p = tmp_path / "v.csv"
    p.write_text("t_s,uav,lat,lon,alt_m\n0.0,uav1,47.1,8.5,488.0\n0.2,uav1,47.1,8.5")
    assert [r.t_s for r in read_track_rows(p, "uav1")] == [0.0]
    e = tmp_path / "e.jsonl"
    e.write_text('{"t_s": 1.0, "kind": "go", "observer": "uav1"}\n{"t_s": 2.0, "ki')
    assert [ev["kind"] for ev in read_events(e)] == ["go"]


def ev(t_s: float, kind: str, observer: str, **kw: Any) -> dict[str, Any]:
    return {"t_s": t_s, "kind": kind, "observer": observer, **kw}


def loss_events() -> list[dict[str, Any]]:
    """uav2 killed at t=10: uav1 and uav3 detect, agree on epoch 3, plan and upload."""
    return [
        ev(1.0, "epoch", "uav1", epoch=1, members=["uav1", "uav2", "uav3"]),
        ev(1.0, "epoch", "uav3", epoch=1, members=["uav1", "uav2", "uav3"]),
        ev(1.1, "allocation", "uav1", epoch=1, digest="aa", channel="top"),
        ev(1.1, "allocation", "uav3", epoch=1, digest="aa", channel="bottom"),
        ev(1.5, "mission_accepted", "uav1", epoch=1, uav="uav1", upload_s=0.01),
        ev(10.02, "member_lost", "uav1", uav="uav2"),
        ev(10.05, "member_lost", "uav3", uav="uav2"),
        ev(10.06, "epoch", "uav3", epoch=2, members=["uav1", "uav2", "uav3"]),  # raced, stale
        ev(10.10, "epoch", "uav1", epoch=3, members=["uav1", "uav3"]),
        ev(10.12, "epoch", "uav3", epoch=3, members=["uav1", "uav3"]),
        ev(10.15, "allocation", "uav1", epoch=3, digest="bb", channel="top"),
        ev(10.16, "allocation", "uav3", epoch=3, digest="bb", channel="top"),
        ev(10.30, "plan", "uav1", epoch=3, uav="uav1", channel="top"),
        ev(10.31, "plan", "uav1", epoch=3, uav="uav3", channel="top"),  # a peer's, not its own
        ev(10.40, "plan", "uav3", epoch=3, uav="uav3", channel="top"),
        ev(10.35, "mission_accepted", "uav1", epoch=3, uav="uav1", upload_s=0.02),
        ev(10.50, "mission_accepted", "uav3", epoch=3, uav="uav3", upload_s=0.02),
    ]


def test_latency_split_per_survivor() -> None:
    fault = FaultRecord("kill-agent", "uav2", 10.0, ("uav1", "uav3"))
    got = {r.survivor: r.as_dict(speedup=2.0) for r in replan_latencies(fault, loss_events())}
    one, three = got["uav1"], got["uav3"]
    assert one["epoch"] == 3 and three["epoch"] == 3  # not the stale epoch 2 that kept uav2
    assert one["detection_s"] == pytest.approx(0.02)
    assert one["epoch_s"] == pytest.approx(0.08)
    assert one["allocation_s"] == pytest.approx(0.05)
    assert one["planning_s"] == pytest.approx(0.15)
    assert one["upload_s"] == pytest.approx(0.05)
    assert one["total_s"] == pytest.approx(0.35) and one["total_wall_s"] == pytest.approx(0.175)
    assert one["planning_wall_s"] == pytest.approx(0.075)
    assert three["planning_s"] == pytest.approx(0.24)  # its own plan at 10.40, not uav1's 10.31
    assert three["total_s"] == pytest.approx(0.50)


def test_latency_of_a_join_and_of_a_missing_step() -> None:
    events = [
        ev(5.2, "member_joined", "uav1", uav="uav5"),
        ev(5.3, "epoch", "uav1", epoch=4, members=["uav1", "uav5"]),
        ev(5.3, "epoch", "uav5", epoch=4, members=["uav1", "uav5"]),
        ev(5.4, "allocation", "uav5", epoch=4, digest="cc"),
    ]
    fault = FaultRecord("join", "uav5", 5.0, ("uav1", "uav5"))
    got = {r.survivor: r for r in replan_latencies(fault, events)}
    assert got["uav1"].detected_t_s == 5.2 and got["uav1"].epoch == 4
    assert got["uav5"].detected_t_s is None and got["uav5"].epoch_t_s == 5.3
    assert got["uav5"].accepted_t_s is None
    assert got["uav5"].as_dict(1.0)["total_s"] is None


def test_digests_by_epoch_shows_disagreement() -> None:
    events = [*loss_events(), ev(10.2, "allocation", "uav2", epoch=3, digest="zz")]
    d = digests_by_epoch(events)
    assert d[1] == {"uav1": "aa", "uav3": "aa"}
    assert set(d[3].values()) == {"bb", "zz"}


def flown(uav: str, north_m: float, to_east_m: float) -> UavTrack:
    t = np.arange(0.0, 20.0, 0.2)
    return line_track(uav, t, (0.0, north_m, 30.0), (to_east_m / 19.8, 0.0, 0.0))


def arrival_events(uav: str, target: list[float], reached: bool) -> list[dict[str, Any]]:
    out = [
        ev(0.5, "epoch", uav, epoch=1, members=["uav1", "uav2"]),
        ev(0.6, "allocation", uav, epoch=1, digest="aa", channel="top"),
        ev(0.7, "plan", uav, epoch=1, uav=uav, channel="top",
           waypoints_enu=[[0.0, target[1], 30.0], [*target, 30.0]], target_enu=target),
        ev(0.8, "mission_accepted", uav, epoch=1, uav=uav, upload_s=0.01),
    ]  # fmt: skip
    if reached:
        out.append(ev(19.9, "target_reached", uav, uav=uav))
    return out


def test_report_verdict_follows_events_and_ground_truth() -> None:
    tracks = {"uav1": flown("uav1", 30.0, 500.0), "uav2": flown("uav2", -30.0, 500.0)}
    common: dict[str, Any] = dict(
        mission="m", safe_distance_m=20.0, speedup=1.0, faults=(), tracks=tracks,
        threats=(), ended="all_reached", wall_s=20.0,
    )  # fmt: skip
    ok_events = arrival_events("uav1", [500.0, 30.0], True) + arrival_events(
        "uav2", [500.0, -30.0], True
    )
    fates = {u: UavFate("running", "running") for u in tracks}
    rep = build_report(events=ok_events, fates=fates, **common)
    assert rep["summary"]["ok"], rep["summary"]["problems"]
    u1 = rep["uavs"]["uav1"]
    assert u1["reached_target"] and u1["missions_uploaded"] == 1 and u1["final_epoch"] == 1
    assert u1["min_separation_m"] == pytest.approx(60.0) and not u1["entered_threat"]
    assert rep["summary"]["min_separation_m"] == pytest.approx(60.0)
    assert [e["t_s"] for e in rep["events"]] == sorted(e["t_s"] for e in rep["events"])

    # uav2's agent says nothing: a running agent must say so, whatever the ground truth
    quiet = arrival_events("uav1", [500.0, 30.0], True) + arrival_events(
        "uav2", [500.0, -30.0], False
    )
    rep = build_report(events=quiet, fates=fates, **common)
    assert not rep["summary"]["ok"] and not rep["uavs"]["uav2"]["reached_target"]
    assert any("uav2 did not reach" in p for p in rep["summary"]["problems"])

    # ... but a killed agent's vehicle is judged by ground truth alone, and is not a survivor
    fates_killed = {**fates, "uav2": UavFate("killed", "running")}
    rep = build_report(events=quiet, fates=fates_killed, **common)
    assert rep["summary"]["ok"] and rep["uavs"]["uav2"]["reached_target"]

    # a UAV that says it arrived but is 40 m short has not arrived
    short = arrival_events("uav1", [540.0, 30.0], True) + arrival_events(
        "uav2", [500.0, -30.0], True
    )
    rep = build_report(events=short, fates=fates, **common)
    assert not rep["uavs"]["uav1"]["reached_target"]
    assert rep["uavs"]["uav1"]["target_error_m"] == pytest.approx(40.0)


def test_report_flags_separation_threat_and_digest_problems() -> None:
    tracks = {"uav1": flown("uav1", 5.0, 500.0), "uav2": flown("uav2", -5.0, 500.0)}
    events = arrival_events("uav1", [500.0, 5.0], True) + arrival_events(
        "uav2", [500.0, -5.0], True
    )
    events.append(ev(0.65, "allocation", "uav2", epoch=1, digest="different"))
    rep = build_report(
        mission="m", safe_distance_m=20.0, speedup=1.0, events=events, faults=(), tracks=tracks,
        threats=(ThreatCircle("radar", (250.0, 0.0), 10.0),),
        fates={u: UavFate("running", "running") for u in tracks}, ended="all_reached", wall_s=1.0,
    )  # fmt: skip
    s = rep["summary"]
    assert not s["ok"] and not s["separation_ok"] and not s["threat_ok"] and not s["digests_agree"]
    assert s["min_separation_m"] == pytest.approx(10.0)
    assert rep["uavs"]["uav1"]["entered_threat"] and rep["uavs"]["uav2"]["entered_threat"]
    assert len(s["problems"]) == 4


def test_report_is_strict_json_even_when_an_agent_writes_nan() -> None:
    events = [ev(1.0, "plan", "uav1", uav="uav1", waypoints_enu=[[math.nan, 0.0, 30.0]])]
    rep = build_report(
        mission="m", safe_distance_m=20.0, speedup=1.0, events=events, faults=(), tracks={},
        threats=(), fates={}, ended="duration", wall_s=1.0,
    )  # fmt: skip
    text = json.dumps(rep, allow_nan=False)
    assert json.loads(text)["events"][0]["waypoints_enu"] == [[None, 0.0, 30.0]]


def test_worst_latency_per_fault_waits_for_every_survivor() -> None:
    fault = FaultRecord("kill-agent", "uav2", 10.0, ("uav1", "uav3"))
    rep = build_report(
        mission="m", safe_distance_m=20.0, speedup=2.0, events=loss_events(), faults=(fault,),
        tracks={}, threats=(), fates={}, ended="duration", wall_s=1.0,
    )  # fmt: skip
    (worst,) = rep["summary"]["replan_worst_wall_s"]
    assert worst["all_accepted_wall_s"] == pytest.approx(0.25)  # uav3's 0.50 sim s at x2
    assert worst["all_accepted_since_detection_wall_s"] == pytest.approx((10.50 - 10.05) / 2)
    late = FaultRecord("kill-agent", "uav2", 10.0, ("uav1", "uav3", "uav4"))  # uav4 never replans
    rep = build_report(
        mission="m", safe_distance_m=20.0, speedup=2.0, events=loss_events(), faults=(late,),
        tracks={}, threats=(), fates={}, ended="duration", wall_s=1.0,
    )  # fmt: skip
    assert rep["summary"]["replan_worst_wall_s"][0]["all_accepted_wall_s"] is None


def _parked_then(uav: str, ys: tuple[float, ...]) -> UavTrack:
    """Parked at (0, ys[0]) for 10 s, then east at 10 m/s through (250 k, ys[k]) to (1000,
    ys[-1]), parked there for 10 s."""
    t = np.arange(0.0, 120.0, 0.5)
    x = np.clip(10.0 * (t - 10.0), 0.0, 1000.0)
    y = np.interp(x, [0.0, 250.0, 500.0, 750.0, 1000.0], ys)
    return UavTrack(uav, t, np.column_stack([x, y, np.full_like(t, 30.0)]))


def test_the_closest_approach_in_flight_leaves_out_the_formation() -> None:
    # parked 25 m apart, they draw apart to 80 m, pass 40 m apart at x = 500, park 60 m apart
    tracks = {"uav1": _parked_then("uav1", (12.5, 40.0, 20.0, 40.0, 30.0)),
              "uav2": _parked_then("uav2", (-12.5, -40.0, -20.0, -40.0, -30.0))}
    whole = separation(tracks)
    flying = separation(tracks, flying=True)
    assert whole.closest is not None and whole.closest.distance_m == pytest.approx(25.0)
    assert whole.closest.t_s < 11.0  # the parked formation
    assert flying.closest is not None and flying.closest.distance_m == pytest.approx(40.0)
    assert flying.closest.t_s == pytest.approx(60.0)  # x = 500 m
    rep = build_report(
        mission="m", safe_distance_m=20.0, speedup=1.0, events=[], faults=(), tracks=tracks,
        threats=(), fates={}, ended="all_reached", wall_s=1.0,
    )  # fmt: skip
    s = rep["summary"]
    assert s["min_separation_m"] == pytest.approx(25.0)
    assert s["min_separation_in_flight_m"] == pytest.approx(40.0)
    assert s["min_separation_in_flight_uavs"] == ["uav1", "uav2"]
    assert rep["uavs"]["uav1"]["min_separation_in_flight_m"] == pytest.approx(40.0)


def test_a_uav_passing_a_parked_one_is_an_approach_in_flight() -> None:
    t = np.arange(0.0, 60.0, 0.5)
    parked = UavTrack("uav2", t, np.column_stack([np.full_like(t, 300.0), np.full_like(t, 30.0),
                                                  np.full_like(t, 30.0)]))
    passing = line_track("uav1", t, (0.0, 0.0, 30.0), (10.0, 0.0, 0.0))  # x = 300 at t = 30
    got = separation({"uav1": passing, "uav2": parked}, flying=True).closest
    assert got is not None
    assert got.distance_m == pytest.approx(30.0) and got.t_s == pytest.approx(30.0)
    # two UAVs drawing apart from their formation have no approach in flight
    apart = line_track("uav2", t, (0.0, 30.0, 30.0), (10.0, 3.0, 0.0))
    assert separation({"uav1": passing, "uav2": apart}, flying=True).closest is None


def test_missions_uploaded_counts_the_take_off_as_the_agent_does() -> None:
    def accepted(t_s: float, uav: str, n: int | None) -> dict[str, Any]:
        extra = {} if n is None else {"missions_uploaded": n}
        return ev(t_s, "mission_accepted", uav, uav=uav, epoch=1, **extra)

    events = [
        ev(1.0, "go", "uav1", joining=False), ev(5.0, "airborne", "uav1"),
        accepted(6.0, "uav1", 2), accepted(30.0, "uav1", 3),   # the agent's count: take-off + 2
        ev(1.0, "go", "uav2", joining=False), ev(5.0, "airborne", "uav2"),
        accepted(6.0, "uav2", None),                           # an older agent: inferred
        ev(20.0, "go", "uav5", joining=True), ev(26.0, "airborne", "uav5"),
        accepted(21.0, "uav5", None),                          # a joiner has no take-off mission
        ev(1.0, "go", "uav3", joining=False), ev(5.0, "airborne", "uav3"),  # took off, then died
    ]  # fmt: skip
    rep = build_report(
        mission="m", safe_distance_m=20.0, speedup=1.0, events=events, faults=(), tracks={},
        threats=(), fates={u: UavFate("running", "running") for u in ("uav1", "uav2", "uav3",
                                                                       "uav5")},
        ended="duration", wall_s=1.0,
    )  # fmt: skip
    got = {u: e["missions_uploaded"] for u, e in rep["uavs"].items()}
    assert got == {"uav1": 3, "uav2": 2, "uav3": 1, "uav5": 1}
    last = [e for e in events if e["kind"] == "mission_accepted" and e["observer"] == "uav1"][-1]
    assert got["uav1"] == last["missions_uploaded"]


def test_plans_are_counted_by_cause_and_faults_keep_both_clocks() -> None:
    events = [
        ev(1.0, "plan", "uav1", uav="uav1", epoch=1, cause="first"),
        ev(9.0, "plan", "uav1", uav="uav1", epoch=1, cause="deviation"),
        ev(12.0, "plan", "uav1", uav="uav1", epoch=1, cause="deviation"),
        ev(1.0, "plan", "uav2", uav="uav2", epoch=1, cause="first"),
        ev(1.5, "plan", "uav2", uav="uav2", epoch=1, cause="conflict", because_of="uav1"),
        ev(1.6, "plan", "uav2", uav="uav1", epoch=1, cause="first"),  # uav1's, as uav2 saw it
        ev(2.0, "plan", "uav3", uav="uav3", epoch=1),                 # an older agent: no cause
    ]
    fault = FaultRecord("kill-agent", "uav3", 42.0, ("uav1", "uav2"), after_go_wall_s=6.0)
    rep = build_report(
        mission="m", safe_distance_m=20.0, speedup=10.0, events=events, faults=(fault,),
        tracks={}, threats=(), fates={u: UavFate("running", "running") for u in ("uav1", "uav2")},
        ended="duration", wall_s=1.0,
    )  # fmt: skip
    s = rep["summary"]
    assert s["plans_by_cause"] == {"first": 2, "deviation": 2, "conflict": 1, "unknown": 1}
    assert rep["uavs"]["uav1"]["plans_by_cause"] == {"deviation": 2, "first": 1}
    assert rep["uavs"]["uav2"]["plans_by_cause"] == {"conflict": 1, "first": 1}
    assert rep["faults"] == [{"t_s": 42.0, "kind": "kill-agent", "uav": "uav3",
                              "after_go_wall_s": 6.0}]
