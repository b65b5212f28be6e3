"""agent.runtime.pacer: speed commands that keep the plan's clock, within the airframe."""

from __future__ import annotations

import numpy as np
import pytest

from agent.runtime import pacer as pacer_mod
from agent.runtime.pacer import Pacer
from planners.flight_model import DEFAULT_MODEL
from planners.scene import Trajectory

PLAN = Trajectory("uav1", np.array([[0.0, 0.0, 30.0], [2000.0, 0.0, 30.0]]), speed_m_s=8.0)


@pytest.fixture(autouse=True)
def no_rate_limit(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(pacer_mod, "COMMAND_EVERY_S", 0.0)


def test_ahead_slows_down_behind_speeds_up_within_what_the_airframe_holds() -> None:
    # at t = 50 s the plan is at 400 m
    ahead = Pacer(top_m_s=12.0).command(PLAN, (430.0, 0.0), 50.0, 0)
    behind = Pacer(top_m_s=12.0).command(PLAN, (370.0, 0.0), 50.0, 0)
    assert ahead is not None and 0.4 * 8.0 <= ahead < 8.0
    assert behind is not None and 8.0 < behind <= 12.0
    assert Pacer(top_m_s=12.0).command(PLAN, (400.5, 0.0), 50.0, 0) is None  # on the clock
    # SIH holds 9.6 m/s at the tilt limit: a plan at 10 m/s has nothing to catch up with
    fast = Trajectory("uav1", PLAN.waypoints, speed_m_s=10.0)
    sih = Pacer.of(DEFAULT_MODEL, vehicle_max_m_s=12.0)
    assert sih.top_m_s == pytest.approx(DEFAULT_MODEL.steady_speed_limit_m_s)
    assert sih.top_m_s < 10.0
    assert sih.command(fast, (400.0, 0.0), 50.0, 0) is None  # 100 m behind: 10 m/s is all


def test_a_command_is_renewed_after_each_waypoint_and_not_repeated_meanwhile() -> None:
    p = Pacer(top_m_s=12.0)
    first = p.command(PLAN, (430.0, 0.0), 50.0, 0)
    assert first is not None
    assert p.command(PLAN, (430.0, 0.0), 50.0, 0) is None  # the same: no new command
    assert p.command(PLAN, (430.0, 0.0), 50.0, 1) == first  # PX4 reset it at the waypoint
    assert p.command(PLAN, (430.0, 0.0), -5.0, 1) is None  # before the plan departs
