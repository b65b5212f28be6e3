"""agent.protocol.monitor and agent.runtime.guard: the last-resort conflict monitor's
decisions, pure cases."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agent.protocol.monitor import (
    Reach,
    closest_approach,
    conflicts,
    must_hold,
    reaction_horizon_s,
)
from agent.runtime.guard import Guard
from agent.swarm.messages import State, Status

D_S = 20.0


def test_head_on_pair_the_lower_priority_one_holds_and_only_it() -> None:
    a = Reach("uav1", (0.0, 0.0, 30.0), (10.0, 0.0, 0.0))
    b = Reach("uav2", (60.0, 0.0, 30.0), (-10.0, 0.0, 0.0))
    horizon = reaction_horizon_s(5.0, 0.1, 10.0)
    assert 3.5 < horizon < 4.5
    decided = conflicts([a, b], D_S, horizon)
    assert [u for u, _ in decided] == ["uav2"]
    (_, c), = decided
    assert c.uav == "uav1" and c.distance_m == pytest.approx(0.0, abs=1e-9)
    assert c.in_s == pytest.approx(3.0)


def test_beyond_the_horizon_or_diverging_is_no_conflict() -> None:
    a = Reach("uav1", (0.0, 0.0, 30.0), (10.0, 0.0, 0.0))
    far = Reach("uav2", (400.0, 0.0, 30.0), (-10.0, 0.0, 0.0))
    assert conflicts([a, far], D_S, 4.0) == []  # they would meet in 20 s: plans handle that
    apart = Reach("uav2", (30.0, 0.0, 30.0), (10.0, 0.0, 0.0))
    assert conflicts([a, apart], D_S, 4.0) == []  # 30 m, in step
    parallel = Reach("uav2", (0.0, 15.0, 30.0), (10.0, 0.0, 0.0))
    assert [u for u, _ in conflicts([a, parallel], D_S, 4.0)] == ["uav2"]  # within d_s now


def test_a_holding_peer_is_a_fixed_obstacle_for_any_priority() -> None:
    held = Reach("uav9", (50.0, 0.0, 30.0), (3.0, 0.0, 0.0), holding=True)
    me = Reach("uav1", (0.0, 0.0, 30.0), (10.0, 0.0, 0.0))
    c = must_hold(me, [held], D_S, 4.0)
    assert c is not None and c.uav == "uav9"  # uav1 outranks it, but it cannot move away
    assert must_hold(held, [me], D_S, 4.0) is None  # it holds already


def test_an_old_state_is_moved_forward_by_its_velocity() -> None:
    me = Reach("uav2", (0.0, 0.0, 30.0), (0.0, 0.0, 0.0))
    stale = Reach("uav1", (-60.0, 0.0, 30.0), (10.0, 0.0, 0.0), age_s=4.0)  # now at -20 m
    d, t = closest_approach(me, stale, 1.0)
    assert d == pytest.approx(10.0) and t == pytest.approx(1.0)


@settings(max_examples=80, deadline=None, derandomize=True)
@given(x=st.floats(-200, 200), y=st.floats(-200, 200), vx=st.floats(-12, 12),
       vy=st.floats(-12, 12), ux=st.floats(-12, 12), uy=st.floats(-12, 12))
def test_exactly_one_of_a_conflicting_pair_holds(x: float, y: float, vx: float, vy: float,
                                                  ux: float, uy: float) -> None:
    a = Reach("uav1", (0.0, 0.0, 30.0), (vx, vy, 0.0))
    b = Reach("uav10", (x, y, 30.0), (ux, uy, 0.0))
    d, _ = closest_approach(a, b, 4.0)
    holders = [u for u, _ in conflicts([a, b], D_S, 4.0)]
    assert holders == (["uav10"] if d < D_S else [])  # natural order: uav1 before uav10


def _state(uav: str, pos: tuple[float, float, float], vel: tuple[float, float, float],
           status: Status = Status.FLYING, link_up: bool = True) -> State:
    return State(uav=uav, instance="i", position_enu=pos, geodetic=None, velocity_enu=vel,
                 battery_fraction=1.0, status=status, epoch=1, digest="ab",
                 vehicle_link_up=link_up)


def test_the_runtime_guard_holds_the_lower_uav_on_a_head_on_course() -> None:
    guard = Guard(safe_distance_m=20.0, state_rate_hz=5.0, speed_m_s=10.0)
    me = Reach("uav2", (0.0, 0.0, 30.0), (10.0, 0.0, 0.0))
    ahead = _state("uav1", (60.0, 0.0, 30.0), (-10.0, 0.0, 0.0))
    hit = guard.check(me, ahead)
    assert hit is not None and hit.uav == "uav1" and hit.distance_m < 20.0
    # the higher-priority one flies on: the lower one's hold resolves it
    assert guard.check(Reach("uav1", (60.0, 0.0, 30.0), (-10.0, 0.0, 0.0)),
                       _state("uav2", (0.0, 0.0, 30.0), (10.0, 0.0, 0.0))) is None
    # a UAV still on the ground, or whose vehicle link is down (stale position), is not judged
    assert guard.check(me, _state("uav1", (60.0, 0.0, 30.0), (-10.0, 0.0, 0.0),
                                  Status.WAITING)) is None
    assert guard.check(me, _state("uav1", (60.0, 0.0, 30.0), (-10.0, 0.0, 0.0),
                                  link_up=False)) is None


def test_the_guard_looks_further_ahead_when_the_clock_runs_faster() -> None:
    # at x8 a State is 8 times older in mission seconds: a 150 m gap closing at 20 m/s is
    # within the horizon there, not at x1
    me = Reach("uav2", (0.0, 0.0, 30.0), (10.0, 0.0, 0.0))
    ahead = _state("uav1", (150.0, 0.0, 30.0), (-10.0, 0.0, 0.0))
    assert Guard(20.0, 5.0, 10.0, speedup=1.0).check(me, ahead) is None
    assert Guard(20.0, 5.0, 10.0, speedup=8.0).check(me, ahead) is not None


def test_a_holding_or_arrived_peer_holds_a_lower_uav_and_never_a_higher_one() -> None:
    guard = Guard(safe_distance_m=20.0, state_rate_hz=5.0, speed_m_s=10.0)
    me = Reach("uav9", (0.0, 0.0, 30.0), (10.0, 0.0, 0.0))
    for status in (Status.HOLDING, Status.ARRIVED):
        hit = guard.check(me, _state("uav1", (30.0, 5.0, 30.0), (0.0, 0.0, 0.0), status))
        assert hit is not None and hit.uav == "uav1"
    # passing it 25 m abeam is no conflict
    assert guard.check(me, _state("uav1", (30.0, 25.0, 30.0), (0.0, 0.0, 0.0),
                                  Status.HOLDING)) is None
    # the higher-priority UAV flies on: its planner keeps clear of a lower one hovering off
    # its plan; holding it too made both hold and replan across each other
    higher = Reach("uav1", (0.0, 0.0, 30.0), (10.0, 0.0, 0.0))
    assert guard.check(higher, _state("uav9", (30.0, 5.0, 30.0), (0.0, 0.0, 0.0),
                                      Status.HOLDING)) is None


def test_a_follower_closing_slowly_on_a_turning_leader_need_not_hold() -> None:
    # Flown straight on to the horizon the follower would come 18.5 m from the leader; braking
    # after the next State it stays clear: no hold (real PX4, paper-4uav: held at a predicted
    # 19 m, flown 31 m). Head-on, braking cannot help: that one holds.
    guard = Guard(safe_distance_m=20.0, state_rate_hz=5.0, speed_m_s=10.0)
    me = Reach("uav2", (0.0, 0.0, 30.0), (10.0, 0.0, 0.0))
    leader = _state("uav1", (30.0, 0.0, 30.0), (6.0, 3.0, 0.0))
    assert must_hold(me, [Reach("uav1", (30.0, 0.0, 30.0), (6.0, 3.0, 0.0))], 20.0,
                     guard.horizon_s) is not None
    assert guard.check(me, leader) is None
    assert guard.check(me, _state("uav1", (70.0, 0.0, 30.0), (-10.0, 0.0, 0.0))) is not None
