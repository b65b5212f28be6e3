"""Plans on PX4's clock: the timed trajectory, its commit on the wire, and the departure rule.

``planners.timing.fly`` times a path by the flight model; a peer rebuilds the same flight from
the commit alone (``waypoint_s``, ``track_enu_t``), and a forged flight is dropped and counted.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from agent.protocol.departure import settled
from agent.protocol.round import commit_trajectory
from agent.swarm import keys
from agent.swarm.decode import Decoder
from agent.swarm.keys import Topic
from agent.swarm.messages import PlanCommit, RejectReason, encode, timing_fields, waypoints_of
from planners.flight_model import DEFAULT_MODEL
from planners.scene import Geofence, Scene
from planners.timing import fly

SCENE = Scene(threats=(), channels=(),
              geofence=Geofence(((-5e3, -5e3), (5e3, -5e3), (5e3, 5e3), (-5e3, 5e3)), 120.0),
              safe_distance_m=20.0, cruise_altitude_m=30.0, speed_m_s=8.0,
              flight=DEFAULT_MODEL, accept_radius_m=2.0)
CONSTANT = dataclasses.replace(SCENE, flight=None)
MISSION = "timing"

legs = st.lists(st.tuples(st.floats(-400, 400), st.floats(-400, 400)), min_size=1, max_size=6)


def _path(offsets: list[tuple[float, float]]) -> np.ndarray:
    xy = np.vstack(([0.0, 0.0], np.cumsum(np.array(offsets), axis=0)))
    keep = np.concatenate(([True], np.hypot(*np.diff(xy, axis=0).T) > 5.0))
    xy = xy[keep] if keep.sum() >= 2 else np.array([[0.0, 0.0], [100.0, 0.0]])
    return np.column_stack((xy, np.full(len(xy), 30.0)))


@settings(max_examples=60, deadline=None)
@given(legs, st.floats(0.0, 100.0))
def test_px4_is_never_ahead_of_the_constant_speed_clock(offsets: list[tuple[float, float]],
                                                         depart_s: float) -> None:
    wp = _path(offsets)
    timed = fly(SCENE, "uav1", wp, depart_s=depart_s)
    naive = fly(CONSTANT, "uav1", wp, depart_s=depart_s)
    assert timed.timing is not None and naive.timing is None
    # off a hover and through every corner PX4 is slower: every waypoint later, never earlier
    assert np.all(timed.times() >= naive.times() - 1e-6)
    assert timed.arrive_s > naive.arrive_s
    assert np.allclose(timed.position_at(depart_s - 5.0), wp[0])
    assert np.allclose(timed.position_at(timed.arrive_s + 5.0), wp[-1], atol=0.01)
    pts, ts = timed.timed()
    assert np.all(np.diff(ts) > 0.0)
    # no faster than the steady speed anywhere on the track (over steps the 1 cm / 1 ms
    # rounding of the wire cannot distort)
    dt = np.diff(ts)
    long = dt >= 0.05
    speeds = np.hypot(*np.diff(pts[:, :2], axis=0).T)[long] / dt[long]
    assert speeds.size == 0 or speeds.max() <= SCENE.speed_m_s * 1.02


@settings(max_examples=40, deadline=None)
@given(legs, st.floats(0.0, 1.0), st.floats(0.0, 60.0))
def test_a_clipped_or_delayed_flight_is_the_same_flight(
        offsets: list[tuple[float, float]], at: float, wait_s: float) -> None:
    traj = fly(SCENE, "uav1", _path(offsets), depart_s=10.0)
    t0 = 10.0 + at * (traj.arrive_s - 10.0)
    clipped = traj.clip_from(t0)
    for t in np.linspace(t0, traj.arrive_s + 2.0, 17):
        assert np.allclose(clipped.position_at(float(t)), traj.position_at(float(t)), atol=1e-6)
    assert math.isclose(clipped.arrive_s, traj.arrive_s, abs_tol=1e-6)
    waited = dataclasses.replace(traj, depart_s=traj.depart_s + wait_s)
    assert np.allclose(waited.position_at(30.0 + wait_s), traj.position_at(30.0))


def _commit(traj_wp: np.ndarray, depart_s: float, **extra: object) -> PlanCommit:
    traj = fly(SCENE, "uav1", traj_wp, depart_s=depart_s)
    return PlanCommit(1, "uav1", 0, 0, "top", waypoints_of(traj), SCENE.speed_m_s, depart_s,
                      **{**timing_fields(traj.timing), **extra})


def test_a_peer_rebuilds_the_committed_flight_from_the_wire() -> None:
    wp = _path([(300.0, 0.0), (0.0, 200.0), (-250.0, 50.0)])
    own = fly(SCENE, "uav1", wp, depart_s=4.0)
    decoder = Decoder(MISSION)
    got = decoder.decode(keys.uav_key(MISSION, Topic.PLAN, "uav1"), encode(_commit(wp, 4.0)))
    assert isinstance(got, PlanCommit) and got.track_enu_t
    theirs = commit_trajectory(got)
    for t in np.linspace(0.0, own.arrive_s + 5.0, 50):
        assert np.allclose(theirs.position_at(float(t)), own.position_at(float(t)), atol=1e-9)
    # the PX4 clock is what they judge: seconds behind the constant-speed one by the end
    assert own.arrive_s - fly(CONSTANT, "uav1", wp, depart_s=4.0).arrive_s > 5.0


def test_a_forged_flight_is_dropped_and_counted() -> None:
    wp = _path([(300.0, 0.0), (0.0, 200.0)])
    good = json.loads(encode(_commit(wp, 0.0)))
    key = keys.uav_key(MISSION, Topic.PLAN, "uav1")
    teleport = json.loads(json.dumps(good))
    teleport["track_enu_t"][3][0] += 500.0  # 500 m in one vertex step: faster than any UAV
    backwards = json.loads(json.dumps(good))
    backwards["track_enu_t"][3][3] = backwards["track_enu_t"][2][3] - 0.1
    short = good | {"waypoint_s": good["waypoint_s"][:-1]}
    half = {k: v for k, v in good.items() if k != "track_enu_t"}
    decoder = Decoder(MISSION)
    for obj, reason in ((teleport, RejectReason.IMPOSSIBLE_TRAJECTORY),
                        (backwards, RejectReason.IMPOSSIBLE_TRAJECTORY),
                        (short, RejectReason.BAD_FIELD), (half, RejectReason.BAD_FIELD)):
        assert decoder.decode(key, json.dumps(obj).encode()) is None
        assert decoder.last_rejection is not None
        assert decoder.last_rejection.reason is reason, decoder.last_rejection.detail
    assert decoder.drops.total == 4


def test_a_commit_made_in_flight_is_judged_from_its_departure_only() -> None:
    # uav1 flew east past (200, 0) at t = 20-30 s; uav2, replanned in flight at t = 60 s,
    # starts at (200, 10): before its departure it was elsewhere, on its previous plan
    lead = _commit(_path([(600.0, 0.0)]), 0.0)
    wp2 = np.array([[200.0, 10.0, 30.0], [200.0, 400.0, 30.0]])
    follower = fly(SCENE, "uav2", wp2, depart_s=60.0, start_velocity=(0.0, 8.0))
    hovered = dataclasses.replace(
        _commit(wp2, 60.0), uav="uav2", priority=1,
        **timing_fields(fly(SCENE, "uav2", wp2, depart_s=60.0).timing))
    in_flight = dataclasses.replace(hovered, **timing_fields(follower.timing))
    assert in_flight.in_flight and not hovered.in_flight
    # read as a hover at (200, 10) from the start, the pair meets; from 60 s on it does not
    assert not settled([lead, hovered], SCENE.safe_distance_m)
    assert settled([lead, in_flight], SCENE.safe_distance_m)
