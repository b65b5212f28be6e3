"""The safety gate: what it refuses, and that only a passing check yields an uploadable token."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agent.autopilot.mission_items import GeoPoint, as_transmitted, trajectory_to_items
from agent.autopilot.safety_gate import ApprovedMission, GateResult, UploadLimits, check_mission
from agent.errors import UnsafeMission
from planners.scene import Channel, Geofence, Scene, Threat, Trajectory

ORIGIN = GeoPoint(lat=47.397742, lon=8.545594, alt=488.0)
TOP = Channel(name="top", gate=((700.0, 250.0), (700.0, 550.0)))
SCENE = Scene(
    threats=(Threat(name="radar", center=(700.0, 0.0), radius_m=200.0),),
    channels=(TOP, Channel(name="bottom", gate=((700.0, -550.0), (700.0, -250.0)))),
    geofence=Geofence(
        polygon=((-200.0, -800.0), (1600.0, -800.0), (1600.0, 800.0), (-200.0, 800.0)),
        max_altitude_m=120.0,
        min_altitude_m=10.0,
    ),
    safe_distance_m=20.0,
    cruise_altitude_m=30.0,
    speed_m_s=10.0,
)
OVER_THE_TOP = ((0.0, 0.0, 30.0), (400.0, 300.0, 30.0), (1000.0, 300.0, 30.0), (1400.0, 0.0, 30.0))


def _traj(
    points: object = OVER_THE_TOP, uav_id: str = "uav1", speed_m_s: float = 10.0
) -> Trajectory:
    return Trajectory(uav_id=uav_id, waypoints=np.array(points), speed_m_s=speed_m_s)


def _kinds(result: GateResult) -> set[str]:
    return {f.kind for f in result.findings}


def test_a_safe_mission_passes_with_exactly_the_transmitted_items() -> None:
    traj = _traj()
    result = check_mission(SCENE, traj, TOP, [], ORIGIN)
    assert result.passed and result.findings == ()
    mission = result.approved()
    assert mission.items == as_transmitted(trajectory_to_items(traj, ORIGIN))
    assert mission.uav_id == "uav1" and mission.home_amsl_m == ORIGIN.alt


def test_through_the_threat_is_refused_and_yields_no_token() -> None:
    result = check_mission(SCENE, _traj([(0.0, 0.0, 30.0), (1400.0, 0.0, 30.0)]), None, [], ORIGIN)
    assert not result.passed and result.mission is None
    assert "threat" in _kinds(result)
    with pytest.raises(UnsafeMission, match="radar"):
        result.approved()


def test_a_ghost_too_close_is_refused_but_the_own_previous_plan_is_not_an_obstacle() -> None:
    shifted = [(e, n + 5.0, u) for e, n, u in OVER_THE_TOP]
    ghost = _traj(shifted, uav_id="uav2")
    assert "separation" in _kinds(check_mission(SCENE, _traj(), TOP, [ghost], ORIGIN))
    own_previous = _traj(shifted, uav_id="uav1")
    assert check_mission(SCENE, _traj(), TOP, [own_previous], ORIGIN).passed


def test_altitude_outside_the_geofence_band_and_below_home_are_refused() -> None:
    high = [(e, n, 150.0) for e, n, _ in OVER_THE_TOP]
    assert "altitude" in _kinds(check_mission(SCENE, _traj(high), TOP, [], ORIGIN))
    # Home 29 m above the origin: 30 m above the origin is 1 m above home.
    low = check_mission(SCENE, _traj(), TOP, [], ORIGIN, home_amsl_m=ORIGIN.alt + 29.0)
    assert "relative_altitude" in _kinds(low)


@settings(max_examples=25, deadline=None)
@given(speed_m_s=st.floats(min_value=0.1, max_value=30.0))
def test_speed_passes_exactly_within_the_vehicle_limits(speed_m_s: float) -> None:
    limits = UploadLimits(max_speed_m_s=12.0, min_speed_m_s=0.5)
    result = check_mission(SCENE, _traj(speed_m_s=speed_m_s), TOP, [], ORIGIN, limits=limits)
    assert result.passed == (0.5 <= speed_m_s <= 12.0)
    assert ("speed" in _kinds(result)) == (not result.passed)


def test_too_many_items_non_finite_and_far_off_frames_are_refused() -> None:
    many = check_mission(SCENE, _traj(), TOP, [], ORIGIN, limits=UploadLimits(max_items=3))
    assert _kinds(many) == {"item_count"}
    nan = check_mission(SCENE, _traj([(0.0, 0.0, 30.0), (np.nan, 0.0, 30.0)]), None, [], ORIGIN)
    assert _kinds(nan) == {"nonfinite"}
    # 15 000 km north in a flat ENU frame no longer survives the wire: the round trip catches it.
    huge = dataclasses.replace(
        SCENE,
        threats=(),
        geofence=Geofence(
            polygon=((-1e8, -1e8), (1e8, -1e8), (1e8, 1e8), (-1e8, 1e8)),
            max_altitude_m=1e9,
            min_altitude_m=-1e9,
        ),
    )
    far = check_mission(huge, _traj([(0.0, 0.0, 30.0), (0.0, 1.5e7, 30.0)]), None, [], ORIGIN)
    assert "roundtrip" in _kinds(far)


def test_an_approved_mission_cannot_be_forged() -> None:
    items = as_transmitted(trajectory_to_items(_traj(), ORIGIN))
    with pytest.raises(TypeError, match="safety_gate"):
        ApprovedMission(uav_id="uav1", items=items, trajectory=_traj(), home_amsl_m=488.0)


@pytest.mark.parametrize("ghost_speed_m_s", [10.0, 9.0])
def test_following_a_ghost_the_in_flight_mission_is_checked_from_its_first_item_on(
        ghost_speed_m_s: float) -> None:
    """The refusal loop of issue 4: following a ghost 28 m ahead (> d_s, < d_s + margin), the
    in-flight mission from 1.5 s ahead used to be compared, before its first item's time, as
    if it waited there, 13 m behind the ghost: refused every 0.5 s. From its first item's time
    on, it is what is flown; a ghost that really slows down is still refused."""
    lane = [(0.0, -300.0, 30.0), (1200.0, -300.0, 30.0)]
    mine = _traj(lane)
    ghost = Trajectory("uav2", np.array([(28.0, -300.0, 30.0), (1228.0, -300.0, 30.0)]),
                       speed_m_s=ghost_speed_m_s)
    flown = mine.clip_from(1.5)
    old = check_mission(SCENE, flown, None, [ghost], ORIGIN)
    windowed = check_mission(SCENE, flown, None, [ghost], ORIGIN, separation_from_s=1.5)
    whole = check_mission(SCENE, mine, None, [ghost], ORIGIN, separation_from_s=0.0)
    assert "separation" in _kinds(old)
    if ghost_speed_m_s == 10.0:
        assert windowed.passed and whole.passed
        assert windowed.approved().items == as_transmitted(trajectory_to_items(flown, ORIGIN))
    else:  # 1 m/s slower: 8 m closer after 8 s, in the window
        assert _kinds(windowed) == {"separation"} and _kinds(whole) == {"separation"}


def test_separation_window_keeps_the_other_checks_on_the_whole_plan() -> None:
    """A plan through the threat is refused whatever the window; a ghost that was close only
    before the window is not."""
    through = _traj([(0.0, 0.0, 30.0), (1400.0, 0.0, 30.0)])
    assert "threat" in _kinds(check_mission(SCENE, through, None, [], ORIGIN,
                                            separation_from_s=100.0))
    crossing = Trajectory("uav2", np.array([(0.0, 60.0, 30.0), (0.0, -600.0, 30.0)]),
                          speed_m_s=10.0)  # over my start at t = 6 s
    mine = Trajectory("uav1", np.array(OVER_THE_TOP), speed_m_s=10.0, depart_s=10.0)
    assert "separation" in _kinds(check_mission(SCENE, mine, TOP, [crossing], ORIGIN))
    assert check_mission(SCENE, mine, TOP, [crossing], ORIGIN, separation_from_s=9.0).passed
