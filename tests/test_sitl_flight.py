"""The vehicle's pure model: point-mass kinematics, geodesy, and PX4's flight logic."""

from __future__ import annotations

import math
from dataclasses import replace

import pymap3d
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planners.flight_model import DEFAULT_MODEL
from sitl import flight
from sitl.flight import FlightState, Result
from sitl.geo import Origin
from sitl.kinematics import Body, Setpoint, step_body
from sitl.mission import MissionItem, to_plan
from sitl.modes import FlightMode, LandedState, MissionState

ORIGIN = Origin(47.397742, 8.545594, 488.0)
MODEL = DEFAULT_MODEL
DT = 0.05


def wp(seq: int, east_m: float, north_m: float, up_m: float = 20.0,
       hold_s: float = 0.0) -> MissionItem:
    lat, lon, _ = ORIGIN.to_geodetic(east_m, north_m, 0.0)
    return MissionItem(seq, 3, 16, int(seq == 0), 1, hold_s, 3.0, 0.0, math.nan,
                       round(lat * 1e7), round(lon * 1e7), up_m)


def speed(seq: int, speed_m_s: float) -> MissionItem:
    return MissionItem(seq, 2, 178, 0, 1, 1.0, speed_m_s, -1.0, 0.0, 0, 0, math.nan)


def mavsdk_mission(points: list[tuple[float, float]], speed_m_s: float = 8.0,
                   ) -> tuple[MissionItem, ...]:
    """Items as MAVSDK encodes MissionItems with a speed: NAV_WAYPOINT + DO_CHANGE_SPEED."""
    items: list[MissionItem] = []
    for e, n in points:
        items.append(wp(len(items), e, n))
        items.append(speed(len(items), speed_m_s))
    return tuple(items)


def run(s: FlightState, seconds: float) -> FlightState:
    for _ in range(round(seconds / DT)):
        s = flight.step(s, DT)
    return s


def run_until(s: FlightState, cond: object, limit_s: float = 600.0) -> FlightState:
    assert callable(cond)
    for _ in range(round(limit_s / DT)):
        s = flight.step(s, DT)
        if cond(s):
            return s
    raise AssertionError(f"condition not met within {limit_s} s: {s.mode} {s.body}")


def loaded(points: list[tuple[float, float]], mission_id: int = 7) -> FlightState:
    s = FlightState()
    return flight.load_mission(s, to_plan(mavsdk_mission(points), ORIGIN), mission_id)


def started(points: list[tuple[float, float]]) -> FlightState:
    s, r = flight.arm(loaded(points))
    assert r is Result.ACCEPTED
    s, r = flight.set_mode(s, FlightMode.MISSION)
    assert r is Result.ACCEPTED
    return s


# ------------------------------------------------------------------ kinematics

finite = st.floats(-500.0, 500.0)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(e=finite, n=finite, u=st.floats(0.0, 100.0), speed_m_s=st.floats(0.5, 20.0),
       ve=st.floats(-10, 10), vn=st.floats(-10, 10))
def test_step_body_respects_the_tilt_and_speed_limits(
    e: float, n: float, u: float, speed_m_s: float, ve: float, vn: float
) -> None:
    """PX4's chain on SIH: the airframe accelerates at most at the tilt limit (against the
    drag), flies no faster than MPC_XY_VEL_MAX (nor than the tilt limit holds once settled) and
    stays within the vertical rates."""
    body = Body(v_east_m_s=ve * 0.5, v_north_m_s=vn * 0.5, up_m=10.0)
    sp = Setpoint(e, n, u, speed_m_s)
    top = max(body.ground_speed_m_s, min(speed_m_s, MODEL.max_speed_m_s)) + 0.5
    for _ in range(200):
        nxt = step_body(body, sp, MODEL, DT)
        dv = math.hypot(nxt.v_east_m_s - body.v_east_m_s, nxt.v_north_m_s - body.v_north_m_s)
        assert dv <= (MODEL.tilt_accel_m_s2 + MODEL.drag_per_s * body.ground_speed_m_s) * DT + 1e-9
        assert nxt.ground_speed_m_s <= top
        assert -MODEL.descent_m_s - 0.5 <= nxt.v_up_m_s <= MODEL.climb_m_s + 0.5
        assert nxt.up_m >= 0.0
        body = nxt


@settings(max_examples=20, deadline=None, derandomize=True)
@given(e=finite, n=finite, u=st.floats(0.0, 60.0))
def test_step_body_arrives_and_stops_at_a_stop_target(e: float, n: float, u: float) -> None:
    body = Body()
    sp = Setpoint(e, n, u, 8.0)
    for _ in range(round(200 / DT)):
        body = step_body(body, sp, MODEL, DT)
    assert math.hypot(body.east_m - e, body.north_m - n) < 0.05
    assert body.up_m == pytest.approx(u, abs=0.05)
    assert body.ground_speed_m_s < 0.05


def test_fly_through_target_is_passed_at_speed() -> None:
    """A straight fly-through is passed at the steady speed: 8 m/s holds 7.8 (the anti-windup
    bleeds the integrator, as PX4's does)."""
    body = Body(up_m=20.0)
    sp = Setpoint(0.0, 300.0, 20.0, 8.0, accept_radius_m=2.0, next=(0.0, 600.0),
                  previous=(0.0, 0.0))
    while body.north_m < 299.0:
        body = step_body(body, sp, MODEL, DT)
    assert body.ground_speed_m_s == pytest.approx(MODEL.steady_speed_m_s(8.0), abs=0.1)


@settings(max_examples=50, deadline=None, derandomize=True)
@given(e=st.floats(-5000, 5000), n=st.floats(-5000, 5000), u=st.floats(-50, 500))
def test_geo_matches_pymap3d_and_round_trips(e: float, n: float, u: float) -> None:
    lat, lon, alt = ORIGIN.to_geodetic(e, n, u)
    ref = pymap3d.enu2geodetic(e, n, u, ORIGIN.lat_deg, ORIGIN.lon_deg, ORIGIN.alt_m)
    assert lat == pytest.approx(ref[0], abs=1e-9)
    assert lon == pytest.approx(ref[1], abs=1e-9)
    assert alt == pytest.approx(ref[2], abs=1e-3)
    back = ORIGIN.to_enu(lat, lon, alt)
    assert back == pytest.approx((e, n, u), abs=1e-3)


# ------------------------------------------------------------------ flight logic


def test_mission_start_on_ground_climbs_vertically_then_flies() -> None:
    s = started([(0.0, 60.0), (60.0, 60.0)])
    s = run(s, 0.5)
    assert s.landed is LandedState.TAKEOFF
    assert s.body.up_m == 0.0  # spool-up and take-off ramp first, as PX4 (about 4 s)
    s = run_until(s, lambda x: x.landed is LandedState.IN_AIR)
    assert s.t_s >= MODEL.takeoff_delay_s
    # PX4 counts the take-off altitude reached within NAV_MC_ALT_RAD
    assert 20.0 - MODEL.alt_accept_m - 0.05 <= s.body.up_m <= 20.0
    assert math.hypot(s.body.east_m, s.body.north_m) < 0.01  # straight up over home
    assert s.current_seq == 0
    s = run_until(s, lambda x: x.current_seq == 2)
    assert s.reached_seq == 1  # the DO_CHANGE_SPEED after WP0, as PX4 reports it
    assert s.speed_m_s == 8.0


def test_mission_end_hovers_armed_in_loiter_at_last_waypoint() -> None:
    s = started([(0.0, 40.0), (40.0, 40.0)])
    s = run_until(s, lambda x: x.complete)
    assert s.mode is FlightMode.LOITER
    assert s.mission_state is MissionState.COMPLETE
    assert s.current_seq == 3 and s.reached_seq == 3
    s = run(s, 20.0)
    assert s.armed and s.landed is LandedState.IN_AIR
    assert math.hypot(s.body.east_m - 40.0, s.body.north_m - 40.0) < 3.5
    again, r = flight.set_mode(s, FlightMode.MISSION)  # start on a completed mission
    assert r is Result.ACCEPTED
    assert again.mode is FlightMode.LOITER and again.complete


def test_new_mission_in_flight_is_flown_from_item_zero_without_start() -> None:
    s = started([(0.0, 50.0), (50.0, 50.0), (50.0, 0.0)])
    s = run_until(s, lambda x: x.current_seq == 2)
    new = to_plan(mavsdk_mission([(-60.0, 80.0), (-60.0, 0.0)]), ORIGIN)
    s = flight.load_mission(s, new, 99)
    assert s.mode is FlightMode.MISSION
    assert s.current_seq == 0 and s.mission_state is MissionState.ACTIVE
    s = run_until(s, lambda x: x.current_seq == 2)
    assert math.hypot(s.body.east_m + 60.0, s.body.north_m - 80.0) < 3.5


def test_hold_pauses_and_start_resumes_towards_the_same_item() -> None:
    s = started([(0.0, 100.0), (100.0, 100.0)])
    s = run_until(s, lambda x: x.in_air and x.body.north_m > 30.0)
    s, _ = flight.set_mode(s, FlightMode.LOITER)
    assert s.mission_state is MissionState.PAUSED
    s = run(s, 10.0)
    held = s.body
    assert held.ground_speed_m_s < 0.3  # the integrator still unwinds (PX4 wobbles < 0.9 m/s)
    assert s.current_seq == 0
    s, _ = flight.set_mode(s, FlightMode.MISSION)
    assert s.current_seq == 0 and s.mission_state is MissionState.ACTIVE
    s = run(s, 3.0)
    assert s.body.north_m > held.north_m + 1.0


def test_rtl_climbs_to_return_altitude_returns_lands_and_disarms() -> None:
    s = started([(0.0, 80.0)])
    s = run_until(s, lambda x: x.complete)
    s, r = flight.set_mode(s, FlightMode.RTL)
    assert r is Result.ACCEPTED
    peak = 0.0
    while s.armed:
        s = flight.step(s, DT)
        peak = max(peak, s.body.up_m)
        assert s.t_s < 400.0
        if s.landed is LandedState.LANDING:  # overshoots home a little, as PX4
            assert math.hypot(s.body.east_m, s.body.north_m) < 1.5
    assert peak == pytest.approx(30.0, abs=0.3)
    assert s.landed is LandedState.ON_GROUND and s.body.up_m == 0.0
    assert s.mode is FlightMode.LOITER  # the mode before RTL
    assert s.t_s - (s.landed_at_s or 0.0) == pytest.approx(2.0, abs=0.06)


def test_takeoff_land_and_the_refusals_px4_makes() -> None:
    s = FlightState()
    assert flight.arm(flight.set_gps(s, False))[1] is Result.TEMPORARILY_REJECTED
    s, r = flight.set_mode(s, FlightMode.MISSION)  # no mission: MISSION, not armable
    assert r is Result.ACCEPTED and s.mode is FlightMode.MISSION and not s.prearm_ok
    assert flight.arm(s)[1] is Result.TEMPORARILY_REJECTED
    s, _ = flight.set_mode(s, FlightMode.LOITER)
    s, _ = flight.arm(s)
    s, r = flight.takeoff(s, 10.0)
    assert r is Result.ACCEPTED and s.mode is FlightMode.TAKEOFF
    s = run_until(s, lambda x: x.mode is FlightMode.LOITER)  # within NAV_MC_ALT_RAD
    assert s.body.up_m == pytest.approx(10.0, abs=MODEL.alt_accept_m + 0.05)
    assert s.landed is LandedState.IN_AIR
    s = run(s, 5.0)
    assert s.body.up_m == pytest.approx(10.0, abs=0.2)  # and holds the take-off altitude
    assert flight.disarm(s)[1] is Result.TEMPORARILY_REJECTED
    s, _ = flight.set_mode(s, FlightMode.LAND)
    s = run_until(s, lambda x: not x.armed)
    assert s.body.up_m == 0.0


def test_armed_on_ground_without_takeoff_disarms_after_preflight_timeout() -> None:
    s, _ = flight.arm(FlightState())
    s = run(s, 9.5)
    assert s.armed
    s = run(s, 1.0)
    assert not s.armed


def test_gps_loss_in_flight_descends() -> None:
    s = started([(0.0, 200.0)])
    s = run_until(s, lambda x: x.in_air and x.body.up_m > 15.0)
    s = flight.set_gps(s, False)
    assert s.mode is FlightMode.LAND
    s = run_until(s, lambda x: not x.armed)
    assert s.body.up_m == 0.0


def test_waypoint_hold_time_and_battery_drain() -> None:
    items = (wp(0, 0.0, 20.0, hold_s=5.0), wp(1, 20.0, 20.0))
    s = flight.load_mission(FlightState(), to_plan(items, ORIGIN), 1)
    s, _ = flight.arm(s)
    s, _ = flight.set_mode(s, FlightMode.MISSION)
    s = run_until(s, lambda x: x.phase is flight.Phase.HOLD)
    t_hold = s.t_s
    s = run_until(s, lambda x: x.current_seq == 1)
    assert s.t_s - t_hold == pytest.approx(5.0, abs=0.1)
    assert 90.0 < s.battery_pct < 100.0
    low = flight.set_battery(s, 3.0)
    assert low.battery_pct == 3.0 and replace(low, armed=False).prearm_ok


points = st.lists(st.tuples(st.floats(-100, 100), st.floats(-100, 100)), min_size=1, max_size=4)


@settings(max_examples=8, deadline=None, derandomize=True)
@given(pts=points, speed_m_s=st.floats(2.0, 15.0))
def test_any_mission_is_flown_in_order_within_limits(
    pts: list[tuple[float, float]], speed_m_s: float
) -> None:
    items: list[MissionItem] = []
    for e, n in pts:
        items.append(wp(len(items), e, n))
        items.append(speed(len(items), speed_m_s))
    s = flight.load_mission(FlightState(), to_plan(items, ORIGIN), 1)
    s, _ = flight.arm(s)
    s, _ = flight.set_mode(s, FlightMode.MISSION)
    reached: list[int] = []
    count = 0
    for _ in range(round(900 / DT)):
        s = flight.step(s, DT)
        # the first leg is flown at MPC_XY_CRUISE: PX4 runs DO_CHANGE_SPEED after WP0
        assert s.body.up_m >= 0.0 and s.body.ground_speed_m_s <= max(speed_m_s, 5.0) + 1e-6
        if s.reached_count != count:
            count = s.reached_count
            reached.append(s.reached_seq)
        if s.complete:
            break
    assert reached == [2 * i + 1 for i in range(len(pts))]  # each DO_CHANGE_SPEED, in order
    assert s.mode is FlightMode.LOITER and s.armed and s.landed is LandedState.IN_AIR
    e, n = pts[-1]
    assert math.hypot(s.body.east_m - e, s.body.north_m - n) <= 3.0 + 0.02  # + degE7 rounding


actions = st.lists(
    st.one_of(
        st.tuples(st.just("mode"), st.sampled_from(list(FlightMode))),
        st.tuples(st.just("arm"), st.booleans()),
        st.tuples(st.just("takeoff"), st.floats(1.0, 40.0)),
        st.tuples(st.just("upload"), points),
        st.tuples(st.just("current"), st.integers(-1, 8)),
        st.tuples(st.just("gps"), st.booleans()),
        st.tuples(st.just("wait"), st.floats(0.0, 30.0)),
    ),
    min_size=1, max_size=12,
)


def _apply(s: FlightState, action: tuple[str, object]) -> FlightState:
    kind, arg = action
    if kind == "mode":
        assert isinstance(arg, FlightMode)
        s, _ = flight.set_mode(s, arg)
    elif kind == "arm":
        s, _ = flight.arm(s) if arg else flight.disarm(s)
    elif kind == "takeoff":
        assert isinstance(arg, float)
        s, _ = flight.takeoff(s, arg)
    elif kind == "upload":
        assert isinstance(arg, list)
        s = flight.load_mission(s, to_plan(mavsdk_mission(arg), ORIGIN), len(arg))
    elif kind == "current":
        assert isinstance(arg, int)
        s, _ = flight.set_current(s, arg)
    elif kind == "gps":
        s = flight.set_gps(s, bool(arg))
    return s


@settings(max_examples=40, deadline=None, derandomize=True)
@given(script=actions)
def test_any_command_sequence_keeps_the_vehicle_consistent(
    script: list[tuple[str, object]],
) -> None:
    s = FlightState()
    for action in script:
        s = _apply(s, action)
        steps = round(float(action[1]) / DT) if action[0] == "wait" else 5  # type: ignore[arg-type]
        for _ in range(steps):
            s = flight.step(s, DT)
            b = s.body
            assert b.up_m >= 0.0
            assert b.ground_speed_m_s <= MODEL.max_speed_m_s + 1e-6
            assert s.armed or b.up_m == 0.0  # disarmed means on the ground
            if s.landed is LandedState.ON_GROUND:
                assert b.up_m == 0.0
            if s.landed is LandedState.TAKEOFF:
                assert s.mode in (FlightMode.TAKEOFF, FlightMode.MISSION)
            if s.landed is LandedState.LANDING:
                assert s.mode in (FlightMode.LAND, FlightMode.RTL, FlightMode.MISSION)
            if s.plan:
                assert 0 <= s.current_seq < len(s.plan)
            assert 0.0 <= s.battery_pct <= 100.0


def test_the_agents_altitude_acceptance_reaches_the_flight_model() -> None:
    """The agent widens NAV_MC_ALT_RAD in flight (agent.runtime.watch); the sitl accepts a
    waypoint by the parameter's value, as PX4 does, and keeps PX4's 0.8 m until told."""
    from sitl.flight import FlightConfig
    from sitl.params import ParamStore

    params = ParamStore(sysid=1)
    assert params.apply(FlightConfig()).model.alt_accept_m == pytest.approx(0.8)
    assert params.set("NAV_MC_ALT_RAD", 3.0)
    assert params.apply(FlightConfig()).model.alt_accept_m == pytest.approx(3.0)
