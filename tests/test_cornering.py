"""The turn limit: what it measures, that the sitl vehicle needs it, and that plans keep it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planners.cornering import MAX_TURN_DEG, turn_excess_m
from planners.flight_predict import predict
from planners.params import PlannerParams
from planners.planning import flyable, plan_own
from planners.scene import Geofence, Scene, Trajectory, UavTask
from sitl import flight
from sitl.flight import FlightState
from sitl.geo import Origin
from sitl.kinematics import Body
from sitl.mission import MissionItem, to_plan
from sitl.modes import FlightMode, LandedState

V, A = 10.0, 3.0
ORIGIN = Origin(47.397742, 8.545594, 488.0)


def _corner(turn_deg: float, leg_m: float = 200.0) -> np.ndarray:
    th = math.radians(turn_deg)
    return np.array([[0.0, 0.0], [0.0, leg_m],
                     [leg_m * math.sin(th), leg_m + leg_m * math.cos(th)]])


def test_turns_up_to_the_limit_cost_nothing_and_sharper_ones_cost_the_swing() -> None:
    assert float(turn_excess_m(_corner(0.0), None, V, A)) == 0.0
    assert float(turn_excess_m(_corner(MAX_TURN_DEG - 0.1), None, V, A)) == 0.0
    right = float(turn_excess_m(_corner(90.0), None, V, A))
    assert right == pytest.approx(math.radians(90.0 - MAX_TURN_DEG) * V * V / A)
    assert float(turn_excess_m(_corner(120.0), None, V, A)) > right


def test_the_first_waypoint_turns_only_when_the_vehicle_is_moving() -> None:
    north = np.array([[0.0, 0.0], [0.0, 300.0]])
    assert float(turn_excess_m(north, None, V, A)) == 0.0
    assert float(turn_excess_m(north, np.array([0.5, 0.0]), V, A)) == 0.0  # a hover's drift
    east = float(turn_excess_m(north, np.array([10.0, 0.0]), V, A))
    assert east == pytest.approx(math.radians(90.0 - MAX_TURN_DEG) * V * V / A)
    assert float(turn_excess_m(north, np.array([0.0, 10.0]), V, A)) == 0.0  # already north


@settings(max_examples=60, deadline=None, derandomize=True)
@given(pts=st.lists(st.tuples(st.floats(-500, 500), st.floats(-500, 500)), min_size=2,
                    max_size=8),
       angle=st.floats(-math.pi, math.pi), shift=st.tuples(st.floats(-1e3, 1e3),
                                                           st.floats(-1e3, 1e3)),
       vel=st.tuples(st.floats(-12, 12), st.floats(-12, 12)))
def test_the_turn_excess_does_not_depend_on_where_or_which_way_the_path_lies(
    pts: list[tuple[float, float]], angle: float, shift: tuple[float, float],
    vel: tuple[float, float],
) -> None:
    p = np.array(pts)
    rot = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    v = np.array(vel)
    here = float(turn_excess_m(p, v, V, A))
    there = float(turn_excess_m(p @ rot.T + np.array(shift), v @ rot.T, V, A))
    assert there == pytest.approx(here, abs=1e-6 * (1.0 + here))
    assert here >= 0.0
    batch = turn_excess_m(np.stack((p, p[::-1])), v, V, A)  # one call for a whole swarm
    assert float(batch[0]) == pytest.approx(here)
    assert float(batch[1]) == pytest.approx(float(turn_excess_m(p[::-1], v, V, A)))


def _items(points: np.ndarray) -> tuple[MissionItem, ...]:
    """NAV_WAYPOINT + DO_CHANGE_SPEED per point, as the agent's MAVSDK missions are."""
    out: list[MissionItem] = []
    for e, n in points:
        lat, lon, _ = ORIGIN.to_geodetic(float(e), float(n), 0.0)
        out.append(MissionItem(len(out), 3, 16, int(not out), 1, 0.0, 2.0, 0.0, math.nan,
                               round(lat * 1e7), round(lon * 1e7), 30.0))
        out.append(MissionItem(len(out), 2, 178, 0, 1, 1.0, V, -1.0, 0.0, 0, 0, math.nan))
    return tuple(out)


def _fly_corner(points: np.ndarray) -> tuple[list[float], list[np.ndarray], float]:
    """Fly ``points`` with the sitl vehicle from a hover: times, positions, arrival."""
    s = FlightState(body=Body(east_m=points[0, 0], north_m=points[0, 1], up_m=30.0),
                    armed=True, landed=LandedState.IN_AIR,
                    target=(points[0, 0], points[0, 1], 30.0))
    s = flight.load_mission(s, to_plan(_items(points), ORIGIN), 7)
    s, _ = flight.set_mode(s, FlightMode.MISSION)
    ts, ps = [], []
    t, dt, arrival = 0.0, 0.05, math.inf
    while t < 120.0 and not (s.complete and t > arrival + 2.0):
        s, t = flight.step(s, dt), t + dt
        ts.append(t)
        ps.append(np.array([s.body.east_m, s.body.north_m]))
        if s.complete and arrival == math.inf:
            arrival = t
    return ts, ps, arrival


def _worst_off(ts: list[float], ps: list[np.ndarray], want: object, until_s: float) -> float:
    assert callable(want)
    return max(float(np.hypot(*(p - want(t)))) for t, p in zip(ts, ps, strict=True)
               if t < until_s)


def test_the_sitl_vehicle_keeps_to_the_flight_models_timing_not_a_constant_speed_plan() -> None:
    """The sitl vehicle flies PX4's chain now: even a straight 400 m at 10 m/s from a hover
    takes 7 s longer than a constant-speed plan says (the creep to cruise speed, the stop), and
    every corner costs more with its angle. Against the flight model's own prediction
    (``planners.flight_predict``, what plans will be timed with) it stays within a few metres
    at any corner; against the constant-speed plan it falls tens of metres behind.
    (Under the old point-mass sitl a constant-speed plan held to 4 m up to 30 degrees: the
    turn limit's origin, ``planners.cornering``.)"""
    arrivals = []
    for turn in (0.0, MAX_TURN_DEG, 60.0, 90.0, 120.0):
        pts = _corner(turn)
        ts, ps, arrival = _fly_corner(pts)
        arrivals.append(arrival)
        pts3 = np.column_stack((pts, np.full(len(pts), 30.0)))
        pred = predict(pts3, V, 2.0)
        plan = Trajectory("u", pts3, V, depart_s=V / (2 * A))
        assert arrival == pytest.approx(pred.waypoint_times_s[-1], abs=1.5)
        assert _worst_off(ts, ps, lambda t, p=pred: p.position_at(t)[:2], arrival) <= 7.0
        assert _worst_off(ts, ps, lambda t, p=plan: p.position_at(t)[:2], plan.arrive_s) >= 20.0
    assert arrivals == sorted(arrivals)  # a sharper corner costs more time
    assert arrivals[0] >= 400.0 / V + 6.0  # the creep alone


def _open_scene() -> Scene:
    fence = Geofence(((-500.0, -500.0), (500.0, -500.0), (500.0, 500.0), (-500.0, 500.0)),
                     max_altitude_m=120.0)
    return Scene(threats=(), channels=(), safe_distance_m=20.0, cruise_altitude_m=30.0,
                 speed_m_s=V, geofence=fence)


def test_a_plan_from_a_moving_start_turns_gently_into_its_new_heading() -> None:
    """A replan in flight starts where the vehicle will be, at its speed: a target abeam is
    reached by a curve, not by a right angle at the first waypoint."""
    scene, params = _open_scene(), PlannerParams(particles=30, iterations=120)
    hover = plan_own(scene, UavTask("uav1", (0.0, 0.0), (0.0, 300.0)), None, [], params, 3)
    moving = UavTask("uav1", (0.0, 0.0), (0.0, 300.0), velocity=(V, 0.0))
    res = plan_own(scene, moving, None, [], params, 3)
    assert hover.trajectory is not None and res.trajectory is not None
    assert hover.trajectory.length_m == pytest.approx(300.0, abs=0.5)  # straight north
    first = res.trajectory.waypoints[1, :2] - res.trajectory.waypoints[0, :2]
    assert math.degrees(math.atan2(first[1], first[0])) <= MAX_TURN_DEG + 1.0  # goes on east
    assert flyable(res.trajectory, moving, params)
    assert not flyable(hover.trajectory, moving, params)
