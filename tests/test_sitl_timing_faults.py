"""The sitl vehicle's timing faults: a speed factor and a steady wind, in flight and as knobs."""

from __future__ import annotations

import math

import pytest

from planners.flight_model import DEFAULT_MODEL
from sitl import flight
from sitl.cli import build_parser
from sitl.flight import FlightState
from sitl.kinematics import Disturbance
from sitl.mission import to_plan
from sitl.modes import FlightMode
from sitl.replay import ORIGIN, hovering, mission_items
from sitl.vehicle import Vehicle, VehicleConfig


def _cruise(points: list[tuple[float, float]], speed_m_s: float, disturbance: Disturbance,
            seconds: float) -> FlightState:
    s = flight.set_disturbance(hovering(0.0, 0.0), disturbance)
    s = flight.load_mission(s, to_plan(mission_items(points, speed_m_s, 2.0), ORIGIN), 1)
    s, _ = flight.set_mode(s, FlightMode.MISSION)
    for _ in range(round(seconds / 0.05)):
        s = flight.step(s, 0.05)
    return s


@pytest.mark.parametrize("factor", [0.85, 1.10])
def test_a_speed_factor_flies_that_many_times_the_command(factor: float) -> None:
    s = _cruise([(0.0, 0.0), (3000.0, 0.0)], 8.0, Disturbance(speed_factor=factor), 80.0)
    assert s.body.ground_speed_m_s == pytest.approx(factor * DEFAULT_MODEL.steady_speed_m_s(8.0),
                                                    abs=0.1)


def test_a_speed_factor_cannot_beat_the_tilt_limit() -> None:
    s = _cruise([(0.0, 0.0), (3000.0, 0.0)], 10.0, Disturbance(speed_factor=1.2), 80.0)
    assert s.body.ground_speed_m_s == pytest.approx(DEFAULT_MODEL.steady_speed_limit_m_s, abs=0.05)


def test_a_headwind_near_the_tilt_limit_costs_ground_speed_a_tailwind_does_not_add_it() -> None:
    """At the tilt limit the airframe holds 9.62 m/s of airspeed: into 3 m/s of wind that is
    6.6 m/s over the ground; with the wind behind it the controller holds the commanded 8."""
    head = _cruise([(0.0, 0.0), (3000.0, 0.0)], 10.0, Disturbance(wind_east_m_s=-3.0), 100.0)
    assert head.body.ground_speed_m_s == pytest.approx(
        DEFAULT_MODEL.steady_speed_limit_m_s - 3.0, abs=0.1)
    tail = _cruise([(0.0, 0.0), (3000.0, 0.0)], 8.0, Disturbance(wind_east_m_s=3.0), 100.0)
    assert tail.body.ground_speed_m_s == pytest.approx(DEFAULT_MODEL.steady_speed_m_s(8.0),
                                                       abs=0.1)


def test_a_crosswind_leaves_a_tracking_error_after_a_turn_that_the_integrator_removes() -> None:
    s = flight.set_disturbance(hovering(0.0, 0.0), Disturbance(wind_north_m_s=-4.0))
    pts = [(0.0, 0.0), (300.0, 0.0), (300.0, 300.0)]
    s = flight.load_mission(s, to_plan(mission_items(pts, 8.0, 2.0), ORIGIN), 1)
    s, _ = flight.set_mode(s, FlightMode.MISSION)
    off_first = off_late = 0.0
    for _ in range(round(120.0 / 0.05)):
        s = flight.step(s, 0.05)
        b = s.body
        if 20.0 < b.east_m < 280.0 and b.north_m < 50.0:  # the first leg, crosswind from north
            off_first = max(off_first, abs(b.north_m))
            if b.east_m > 200.0:
                off_late = max(off_late, abs(b.north_m))
    assert s.complete
    assert 0.3 < off_first < 5.0  # blown off the line at first, held within metres
    assert off_late < 0.5 * off_first  # the integrator takes the wind out


def test_the_faults_are_knobs_on_the_control_port_and_flags_on_the_command_line() -> None:
    v = Vehicle(VehicleConfig())
    assert v.control("speed-factor 0.9") == "ok"
    assert v.state.disturbance.speed_factor == 0.9
    assert v.control("wind 5 270") == "ok"  # 5 m/s from the west: the air moves east
    d = v.state.disturbance
    assert d.wind_east_m_s == pytest.approx(5.0) and d.wind_north_m_s == pytest.approx(0.0)
    assert "speed_factor=0.9" in v.control("status") and "wind_m_s=5" in v.control("status")
    for bad in ("speed-factor 0", "speed-factor nan", "wind -1 0", "wind 5", "place 1 2"):
        assert v.control(bad).startswith("error"), bad
    assert v.control("place 100 -20 20") == "ok"
    s = v.state
    assert (s.body.east_m, s.body.north_m, s.body.up_m) == (100.0, -20.0, 20.0)
    assert s.armed and s.mode is FlightMode.LOITER and s.in_air
    args = build_parser().parse_args(["--speed-factor", "1.1", "--wind", "6@45"])
    assert args.speed_factor == 1.1 and args.wind == (6.0, 45.0)
    for bad_args in (["--speed-factor", "5"], ["--wind", "6"], ["--wind", "40@0"]):
        with pytest.raises(SystemExit):
            build_parser().parse_args(bad_args)
    assert math.isnan(FlightState().started_at_s)
