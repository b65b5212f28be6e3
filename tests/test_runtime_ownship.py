"""agent.runtime.ownship: the own vehicle's telemetry in the mission's frame, and when it is
not to be trusted."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agent.mission.config import load_mission
from agent.runtime.ownship import RESUME_SETTLE_S, Ownship
from tests.runtime_kit import PAPER4, fed_vehicle, world

MISSION = load_mission(PAPER4)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(e=st.floats(-3000, 3000), n=st.floats(-3000, 3000), u=st.floats(0, 120),
       vn=st.floats(-15, 15), ve=st.floats(-15, 15), vd=st.floats(-3, 3))
def test_position_and_velocity_come_out_in_the_missions_enu(e: float, n: float, u: float,
                                                            vn: float, ve: float,
                                                            vd: float) -> None:
    own = Ownship("uavT", MISSION, None, None)  # type: ignore[arg-type]
    own.vehicle = fed_vehicle(MISSION, (e, n, u), (vn, ve, vd))
    pos = own.enu()
    assert pos is not None
    assert pos == pytest.approx((e, n, u), abs=1e-3)
    assert own.velocity_enu() == pytest.approx((ve, vn, -vd))
    assert own.speed_m_s() == pytest.approx(math.hypot(ve, vn))


def test_without_a_vehicle_there_is_no_position_and_no_trust() -> None:
    own = Ownship("uavT", MISSION, None, None)  # type: ignore[arg-type]
    assert own.enu() is None and own.velocity_enu() == (0.0, 0.0, 0.0)
    assert own.report().position_enu is None
    assert own.climb_s() == 0.0


def test_climb_time_counts_the_spool_up_on_the_ground_only() -> None:
    own = Ownship("uavT", MISSION, None, None)  # type: ignore[arg-type]
    cruise = MISSION.scene.cruise_altitude_m
    own.vehicle = fed_vehicle(MISSION, (0.0, 0.0, 0.0), in_air=False, relative_altitude_m=0.0)
    on_ground = own.climb_s()
    own.vehicle = fed_vehicle(MISSION, (0.0, 0.0, cruise / 2), relative_altitude_m=cruise / 2)
    half_way = own.climb_s()
    own.vehicle = fed_vehicle(MISSION, (0.0, 0.0, cruise), relative_altitude_m=cruise)
    assert own.climb_s() == 0.0 and own.cruising()
    assert 0.0 < half_way < on_ground
    assert on_ground - 2 * half_way > 0.0  # the spool-up, on top of twice the half climb


async def test_telemetry_is_not_trusted_while_the_link_is_down_or_just_after_a_resume() -> None:
    async with world("uav2") as w:
        own = Ownship("uav2", w.mission, w.clocks, w.events)
        own.vehicle = fed_vehicle(w.mission, (10.0, 0.0, 30.0), link_ok=False)
        assert not own.telemetry_trusted()
        own.vehicle = fed_vehicle(w.mission, (10.0, 0.0, 30.0))
        assert own.telemetry_trusted()
        own.note_resume(4.2)
        assert not own.telemetry_trusted()
        w.clock.now[0] += RESUME_SETTLE_S - 0.05
        assert not own.telemetry_trusted()
        w.clock.now[0] += 0.1
        assert own.telemetry_trusted()


def test_the_report_clamps_the_battery_and_says_airborne() -> None:
    own = Ownship("uavT", MISSION, None, None)  # type: ignore[arg-type]
    own.vehicle = fed_vehicle(MISSION, (5.0, 5.0, 30.0), battery_remaining_percent=130.0)
    r = own.report()
    assert r.battery_fraction == 1.0 and r.airborne and r.vehicle_link_up
    own.vehicle = fed_vehicle(MISSION, (5.0, 5.0, 0.0), battery_remaining_percent=math.nan,
                              in_air=False)
    r = own.report()
    assert r.battery_fraction == 0.0 and not r.airborne
