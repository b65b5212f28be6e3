"""agent.protocol.monitor: the last-resort conflict monitor's decisions, pure cases."""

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
