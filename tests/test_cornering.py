"""The turn limit: what it measures, that the sitl vehicle needs it, and that plans keep it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planners.cornering import MAX_TURN_DEG, turn_excess_m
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


def _worst_off_plan_m(points: np.ndarray) -> float:
    """Fly ``points`` with the sitl vehicle from a hover, started v/(2a) ahead of the plan as
    the agent does; the largest distance from where the plan says it is, before it arrives."""
    s = FlightState(body=Body(east_m=points[0, 0], north_m=points[0, 1], up_m=30.0),
                    armed=True, landed=LandedState.IN_AIR,
                    target=(points[0, 0], points[0, 1], 30.0))
    s = flight.load_mission(s, to_plan(_items(points), ORIGIN), 7)
    s, _ = flight.set_mode(s, FlightMode.MISSION)
    plan = Trajectory("u", np.column_stack((points, np.full(len(points), 30.0))), V,
                      depart_s=V / (2 * A))
    worst, t, dt = 0.0, 0.0, 0.05
    while t < plan.arrive_s - 2.0:  # the braking into the target is not a corner
        s, t = flight.step(s, dt), t + dt
        want = plan.position_at(t)
        worst = max(worst, math.hypot(s.body.east_m - want[0], s.body.north_m - want[1]))
    return worst


def test_the_sitl_vehicle_flies_corners_up_to_the_limit_on_time_and_sharper_ones_not() -> None:
    """The limit is where the vehicle starts to leave its plan: the separation margin is
    10 m for both vehicles together."""
    gentle = _worst_off_plan_m(_corner(MAX_TURN_DEG))
    sharp = _worst_off_plan_m(_corner(60.0))
    right = _worst_off_plan_m(_corner(90.0))
    assert gentle <= 5.0
    assert sharp >= 10.0
    assert right > sharp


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
