"""Trajectory <-> mission item conversion: geodesy round trips and the wire's quantisation."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agent.autopilot.mission_items import (
    GeoPoint,
    as_transmitted,
    items_to_enu,
    mission_differences,
    trajectory_to_items,
)
from planners.scene import Trajectory

ORIGIN = GeoPoint(lat=47.397742, lon=8.545594, alt=488.0)

coord_m = st.floats(min_value=-5000.0, max_value=5000.0, allow_nan=False)
up_m = st.floats(min_value=5.0, max_value=300.0, allow_nan=False)
waypoint = st.tuples(coord_m, coord_m, up_m)
origins = st.builds(
    GeoPoint,
    lat=st.floats(min_value=-70.0, max_value=70.0),
    lon=st.floats(min_value=-179.0, max_value=179.0),
    alt=st.floats(min_value=-100.0, max_value=3000.0),
)


def _trajectory(points: list[tuple[float, float, float]]) -> Trajectory:
    return Trajectory(uav_id="uav1", waypoints=np.array(points), speed_m_s=8.0)


@settings(max_examples=60, deadline=None)
@given(
    points=st.lists(waypoint, min_size=2, max_size=8),
    origin=origins,
    home_offset_m=st.floats(min_value=-50.0, max_value=50.0),
)
def test_round_trip_through_the_wire_is_within_a_centimetre(
    points: list[tuple[float, float, float]], origin: GeoPoint, home_offset_m: float
) -> None:
    traj = _trajectory(points)
    home_m = origin.alt + home_offset_m
    items = trajectory_to_items(traj, origin, home_amsl_m=home_m)
    exact = items_to_enu(items, origin, home_amsl_m=home_m)
    assert np.max(np.abs(exact - traj.waypoints)) < 1e-6
    wire = items_to_enu(as_transmitted(items), origin, home_amsl_m=home_m)
    assert np.max(np.linalg.norm(wire - traj.waypoints, axis=1)) < 0.01


def test_items_carry_speed_radius_and_stop_only_at_the_target() -> None:
    traj = _trajectory([(0.0, 0.0, 30.0), (100.0, 50.0, 30.0), (200.0, 0.0, 30.0)])
    items = trajectory_to_items(traj, ORIGIN, acceptance_radius_m=3.0)
    assert [it.is_fly_through for it in items] == [True, True, False]
    assert {it.speed_m_s for it in items} == {8.0}
    assert {it.acceptance_radius_m for it in items} == {3.0}
    # The first waypoint is straight above the origin: same lat/lon, altitude above home.
    assert items[0].latitude_deg == pytest.approx(ORIGIN.lat, abs=1e-12)
    assert items[0].longitude_deg == pytest.approx(ORIGIN.lon, abs=1e-12)
    assert items[0].relative_altitude_m == pytest.approx(30.0, abs=1e-6)
    # 100 m east at 47.4 N (WGS-84: about 75.5 km per degree of longitude).
    assert items[1].longitude_deg - ORIGIN.lon == pytest.approx(100.0 / 75_500.0, rel=1e-3)


def test_home_above_the_origin_lowers_the_relative_altitude() -> None:
    traj = _trajectory([(0.0, 0.0, 30.0), (10.0, 0.0, 30.0)])
    items = trajectory_to_items(traj, ORIGIN, home_amsl_m=ORIGIN.alt + 12.0)
    assert items[0].relative_altitude_m == pytest.approx(18.0, abs=1e-6)


def test_differences_name_the_item_and_the_field() -> None:
    traj = _trajectory([(0.0, 0.0, 30.0), (100.0, 0.0, 30.0), (200.0, 0.0, 30.0)])
    items = trajectory_to_items(traj, ORIGIN)
    assert mission_differences(items, as_transmitted(items)) == ()
    moved = list(items)
    moved[1] = dataclasses.replace(items[1], latitude_deg=items[1].latitude_deg + 1e-5)
    moved[2] = dataclasses.replace(items[2], speed_m_s=5.0)
    diffs = mission_differences(items, moved)
    assert len(diffs) == 2
    assert diffs[0].startswith("item 1: horizontal position off by 1.11")
    assert diffs[1].startswith("item 2: speed 5.000")
    assert mission_differences(items, items[:2]) == ("item count: expected 3, got 2",)
