"""The timing predictor: against real PX4's recorded missions, and the properties it keeps."""

from __future__ import annotations

import math
import statistics
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planners.flight_batch import waypoint_times
from planners.flight_model import DEFAULT_MODEL, speed_from_distance_at, speed_limit_at
from planners.flight_predict import predict
from planners.flight_rules import (
    entry_speed,
    passing_speeds,
    speed_from_distance,
    speed_limit,
    turn_speed,
)
from planners.flight_takeoff import predict_takeoff
from sitl.replay import ALTITUDE_M, Scenario, load_fixture

SCENARIOS = load_fixture()
ARRIVAL_LIMIT_S = 1.5
CONSTANT_SPEED = [name for name, sc in SCENARIOS.items() if not sc.speed_commands]
"""The predictor flies one commanded speed; s4 changes it by command in mid-leg."""


def _recorded_prediction(sc: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """Predicted reached times of ``sc``'s waypoints, as PX4 flew them: the first leg at
    MPC_XY_CRUISE unless the vehicle starts at the first item (or flies on from a mission at
    speed), after a take-off climb when it starts on the ground."""
    start = np.array(sc.start[:2])
    at_first = math.dist(start, sc.waypoints[0]) <= sc.accept_radius_m
    first = None if at_first or sc.moving_start else DEFAULT_MODEL.default_cruise_m_s
    velocity = np.array(sc.start_velocity) if sc.moving_start else None
    climb = predict_takeoff(ALTITUDE_M).reached_s if sc.on_ground else 0.0
    pts = np.vstack([start, sc.waypoints])
    one = predict(pts, sc.speed_m_s, sc.accept_radius_m, velocity, first_leg_speed_m_s=first)
    batch = waypoint_times(pts, sc.speed_m_s, sc.accept_radius_m, velocity,
                           first_leg_speed_m_s=first)
    return one.waypoint_times_s[1:] + climb, np.asarray(batch)[1:] + climb


@pytest.mark.parametrize("name", sorted(CONSTANT_SPEED))
def test_the_predicted_arrival_at_every_waypoint_is_within_1_5_s_of_px4(name: str) -> None:
    sc = SCENARIOS[name]
    predicted, _ = _recorded_prediction(sc)
    px4 = np.array([math.nan if t is None else t for t in sc.reached_s])
    errors = predicted - px4
    print(f"{name}: predicted - PX4 per waypoint {np.round(errors, 2).tolist()} s")
    assert np.nanmax(np.abs(errors)) <= ARRIVAL_LIMIT_S


def test_the_first_leg_at_px4s_default_cruise_is_the_quirk_the_recordings_show() -> None:
    """The planned path flown at 10 m/s took 1.57x the planned time on PX4 because its 661 m
    first leg was flown at MPC_XY_CRUISE; predicted with the item speed it is much sooner."""
    sc = SCENARIOS["p_paper-4uav_uav1"]
    pts = np.vstack([np.array(sc.start[:2]), sc.waypoints])
    quirk = predict(pts, sc.speed_m_s, sc.accept_radius_m,
                    first_leg_speed_m_s=DEFAULT_MODEL.default_cruise_m_s)
    fixed = predict(pts, sc.speed_m_s, sc.accept_radius_m)
    assert quirk.waypoint_times_s[1] == pytest.approx(sc.reached_s[0], abs=ARRIVAL_LIMIT_S)
    assert fixed.waypoint_times_s[-1] < 0.75 * quirk.waypoint_times_s[-1]


def test_the_take_off_waits_for_the_spool_up_then_climbs_as_px4() -> None:
    """PX4 armed on the ground: about 4 s before the climb, 1.4 m/s on average, 20 m reached
    (within NAV_MC_ALT_RAD) 18.5 s after the start."""
    tk = predict_takeoff(ALTITUDE_M)
    assert tk.climb_start_s == pytest.approx(DEFAULT_MODEL.takeoff_delay_s, abs=0.01)
    assert tk.reached_s == pytest.approx(SCENARIOS["s1_takeoff_straight_8"].reached_s[0],
                                         abs=ARRIVAL_LIMIT_S)
    assert np.all(np.diff(tk.times_s) > 0) and np.all(np.diff(tk.up_m) >= 0)
    assert tk.up_m[-1] == pytest.approx(ALTITUDE_M, abs=0.1)


# ---------------------------------------------------------------- PX4's speed rule


def test_the_corner_speed_is_px4s_circle_at_the_acceptance_radius() -> None:
    """PX4 (``computeMaxSpeedInWaypoint``): sqrt(a R tan(alpha / 2)) with a = 0.5 * 3 m/s^2;
    PX4 passed 2 m-radius corners of 30, 45 and 60 degrees at 3.3, 2.6 and 2.4 m/s."""
    a = DEFAULT_MODEL.turn_gain * DEFAULT_MODEL.accel_m_s2
    assert float(turn_speed(math.radians(90.0), a, 2.0)) == pytest.approx(math.sqrt(3.0))
    assert float(turn_speed(0.0, a, 2.0)) == math.inf
    assert float(turn_speed(math.pi, a, 2.0)) == pytest.approx(0.0, abs=1e-6)
    for deg, px4 in ((30.0, 3.32), (45.0, 2.60), (60.0, 2.36)):
        assert float(turn_speed(math.radians(deg), a, 2.0)) == pytest.approx(px4, abs=0.15)


def test_speed_from_distance_is_px4s_braking_rule() -> None:
    """v^2 + (4 a^2 / j) v = 2 a d + v_f^2, never below v_f."""
    v = float(speed_from_distance(18.5, 0.0, 3.0, 4.0))
    assert v * v + 9.0 * v == pytest.approx(2.0 * 3.0 * 18.5)
    assert float(speed_from_distance(0.0, 2.5, 3.0, 4.0)) == 2.5


points2 = st.tuples(st.floats(-300, 300), st.floats(-300, 300))


@settings(max_examples=80, deadline=None, derandomize=True)
@given(pos=points2, tgt=points2, nxt=points2, radius=st.floats(0.5, 25.0),
       cruise=st.floats(1.0, 14.0))
def test_the_rule_on_floats_equals_the_vectorised_rule(
    pos: tuple[float, float], tgt: tuple[float, float], nxt: tuple[float, float], radius: float,
    cruise: float,
) -> None:
    """The simulated vehicle evaluates the rule on floats every step, the planners on arrays:
    one rule."""
    fast = speed_limit_at(*pos, *tgt, *nxt, radius, cruise)
    ref = float(speed_limit(np.array(pos), np.array(tgt), np.array(nxt), radius, cruise))
    assert fast == pytest.approx(ref, rel=1e-9, abs=1e-9)
    assert 0.0 <= fast <= min(cruise, DEFAULT_MODEL.max_speed_m_s) + 1e-9
    d = math.dist(pos, tgt)
    assert speed_from_distance_at(d, 1.0, 3.0, 4.0) == pytest.approx(
        float(speed_from_distance(d, 1.0, 3.0, 4.0)))
    batch = entry_speed(np.array([pos, pos]), np.array([tgt, tgt]), np.array([nxt, nxt]),
                        0.0, radius, cruise)
    assert batch.shape == (2,)


def test_passing_speeds_look_two_waypoints_ahead_as_px4() -> None:
    """PX4's triplet holds the next item only: the speed at a waypoint is capped by a stop at
    the one after it, however straight the line goes on."""
    line = np.array([[0.0, 0.0], [100.0, 0.0], [110.0, 0.0], [400.0, 0.0]])
    v = passing_speeds(line, 10.0, 2.0)
    assert v[0] == 0.0 and v[-1] == 0.0
    assert v[1] == pytest.approx(float(speed_from_distance(10.0, 0.0, 3.0, 4.0)))
    assert v[2] == pytest.approx(10.0)
    batch = passing_speeds(np.stack([line, line[::-1]]), 10.0, 2.0)
    assert batch.shape == (2, 4) and np.allclose(batch[0], v)


# ---------------------------------------------------------------- properties


def _path(rng: np.random.Generator, k: int, leg_m: tuple[float, float] = (20.0, 300.0),
          max_turn_deg: float = 120.0) -> np.ndarray:
    heading = rng.uniform(0.0, 2.0 * math.pi)
    pts = [np.zeros(2)]
    for _ in range(k - 1):
        heading += math.radians(rng.uniform(-max_turn_deg, max_turn_deg))
        pts.append(pts[-1] + rng.uniform(*leg_m) * np.array([math.cos(heading),
                                                             math.sin(heading)]))
    return np.array(pts)


seeds = st.integers(0, 2**31 - 1)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(seed=seeds, k=st.integers(2, 10), speed=st.floats(2.0, 12.0),
       radius=st.sampled_from([1.0, 2.0, 5.0, 10.0, 20.0]))
def test_times_increase_and_the_polyline_runs_from_start_to_stop(
    seed: int, k: int, speed: float, radius: float,
) -> None:
    p = _path(np.random.default_rng(seed), k)
    pr = predict(p, speed, radius)
    assert pr.waypoint_times_s[0] == 0.0
    assert np.all(np.diff(pr.waypoint_times_s) >= 0.0)
    assert pr.stop_s >= pr.waypoint_times_s[-1]
    assert np.all(np.diff(pr.times_s) > 0.0)
    assert pr.times_s[0] == 0.0 and pr.times_s[-1] == pytest.approx(pr.stop_s)
    assert np.allclose(pr.points[0, :2], p[0]) and np.allclose(pr.points[-1, :2], p[-1])
    # the vehicle reaches each waypoint's acceptance radius when it is reported reached
    for j in range(1, k):
        at = pr.position_at(float(pr.waypoint_times_s[j]))[:2]
        assert math.dist(at, p[j]) <= radius + 0.5
    # and flies no faster than it can
    v = np.linalg.norm(np.diff(pr.points[:, :2], axis=0), axis=1) / np.diff(pr.times_s)
    assert np.all(v <= DEFAULT_MODEL.steady_speed_limit_m_s + 0.05)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(seed=seeds, k=st.integers(2, 8), speed=st.floats(2.0, 12.0),
       radius=st.sampled_from([2.0, 5.0, 20.0]))
def test_the_polyline_interpolates_the_continuous_profile_within_its_tolerance(
    seed: int, k: int, speed: float, radius: float,
) -> None:
    p = _path(np.random.default_rng(seed), k)
    coarse = predict(p, speed, radius, tol_m=0.3)
    fine = predict(p, speed, radius, tol_m=0.002)
    t = np.linspace(0.0, fine.stop_s, 2000)
    a = np.column_stack([np.interp(t, coarse.times_s, coarse.points[:, i]) for i in range(2)])
    b = np.column_stack([np.interp(t, fine.times_s, fine.points[:, i]) for i in range(2)])
    assert np.max(np.linalg.norm(a - b, axis=1)) <= 0.3 + 0.05
    assert len(coarse.times_s) < len(fine.times_s)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(length=st.floats(200.0, 2000.0), cuts=st.integers(1, 5), speed=st.floats(3.0, 12.0),
       heading=st.floats(0.0, 2.0 * math.pi))
def test_collinear_waypoints_far_apart_change_nothing(
    length: float, cuts: int, speed: float, heading: float,
) -> None:
    """Points on a straight line, farther apart than PX4's stop-at-the-next lookahead needs
    (the braking distance from cruise), are passed at speed: same arrival as without them."""
    u = np.array([math.cos(heading), math.sin(heading)])
    step = length / (cuts + 1)
    if step < 60.0:
        return
    plain = predict(np.array([[0.0, 0.0], length * u]), speed, 2.0)
    via = predict(np.array([i * step * u for i in range(cuts + 2)]), speed, 2.0)
    assert via.waypoint_times_s[-1] == pytest.approx(plain.waypoint_times_s[-1], abs=0.3)


@settings(max_examples=50, deadline=None, derandomize=True)
@given(seed=seeds, k=st.integers(2, 8), speed=st.floats(2.0, 12.0),
       radius=st.sampled_from([2.0, 5.0, 10.0]), start=st.floats(0.0, 1.0))
def test_from_a_moving_start_never_slower_than_from_a_hover(
    seed: int, k: int, speed: float, radius: float, start: float,
) -> None:
    p = _path(np.random.default_rng(seed), k)
    u = (p[1] - p[0]) / max(np.linalg.norm(p[1] - p[0]), 1e-9)
    hover = predict(p, speed, radius)
    moving = predict(p, speed, radius, start_velocity=start * speed * u)
    assert np.all(moving.waypoint_times_s <= hover.waypoint_times_s + 1e-6)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(seed=seeds, n=st.integers(1, 6), k=st.integers(2, 9), speed=st.floats(3.0, 12.0),
       radius=st.sampled_from([2.0, 5.0, 10.0, 20.0]))
def test_the_batch_agrees_with_the_single_path_predictor(
    seed: int, n: int, k: int, speed: float, radius: float,
) -> None:
    """The PSO's vectorised times stay within a few percent of :func:`predict` (the batch
    takes each corner's arrival at the steady speed)."""
    rng = np.random.default_rng(seed)
    paths = np.stack([_path(rng, k, (40.0, 300.0), 60.0) for _ in range(n)])
    batch = waypoint_times(paths, speed, radius)
    assert batch.shape == (n, k)
    for i in range(n):
        one = predict(paths[i], speed, radius).waypoint_times_s
        assert np.all(np.abs(batch[i] - one) <= 1.0 + 0.04 * one)


def test_predict_and_the_batch_are_fast() -> None:
    """Budgets: a 10-waypoint path well under 1 ms; 50 paths x 8 waypoints about 0.2 ms
    (printed; asserted with room for a loaded CI machine)."""
    rng = np.random.default_rng(7)
    one = _path(rng, 10, (40.0, 300.0), 45.0)
    swarm = np.stack([_path(rng, 8, (40.0, 300.0), 45.0) for _ in range(50)])

    def per_call(fn: object, reps: int) -> float:
        assert callable(fn)
        runs = []
        for _ in range(5):
            t0 = time.perf_counter()
            for _ in range(reps):
                fn()
            runs.append((time.perf_counter() - t0) / reps)
        return statistics.median(runs)

    t_one = per_call(lambda: predict(one, 10.0, 2.0), 50)
    t_swarm = per_call(lambda: waypoint_times(swarm, 10.0, 2.0), 50)
    print(f"predict 10 waypoints: {1e3 * t_one:.3f} ms; batch 50 x 8: {1e3 * t_swarm:.3f} ms")
    assert t_one < 5e-3
    assert t_swarm < 5e-3
