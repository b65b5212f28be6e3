"""The fault schedule of ``sim``: specs parse or fail with a clear message; schedules make sense."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agent.sim.faults import (
    FAULT_KINDS,
    Fault,
    FaultError,
    FaultKind,
    build_schedule,
    free_start_spot,
    parse_fault,
)

FLEET = {"uav1": (0.0, 45.0), "uav2": (0.0, 15.0), "uav3": (0.0, -15.0), "uav4": (0.0, -45.0)}


def schedule(*faults: Fault) -> tuple[Fault, ...]:
    return build_schedule(faults, FLEET, (0.0, 0.0), 60.0, 20.0)


@pytest.mark.parametrize(
    ("spec", "uav", "at_s"),
    [("uav2@15", "uav2", 15.0), ("uav2@0.5", "uav2", 0.5), ("u-3_x@.25", "u-3_x", 0.25),
     (" uav10@7. ", "uav10", 7.0), ("uav1@0", "uav1", 0.0)],
)  # fmt: skip
def test_good_specs_parse(spec: str, uav: str, at_s: float) -> None:
    f = parse_fault("kill-agent", spec)
    assert (f.kind, f.uav, f.at_s) == ("kill-agent", uav, at_s)


@pytest.mark.parametrize(
    "spec", ["uav9@x", "@5", "uav2", "uav2@-1", "uav2@5@6", "uav2@inf", "", "uav 2@3", "uav2@1e3"]
)
def test_bad_specs_name_the_option_and_the_form(spec: str) -> None:
    with pytest.raises(FaultError) as exc:
        parse_fault("freeze", spec)
    assert "--freeze" in str(exc.value)
    assert "ID@T" in str(exc.value)


@settings(max_examples=60)
@given(
    kind=st.sampled_from(FAULT_KINDS),
    uav=st.from_regex(r"[A-Za-z0-9_-]{1,20}", fullmatch=True),
    at_s=st.floats(min_value=0.0, max_value=1e5, allow_nan=False),
)
def test_any_id_and_time_round_trip(kind: FaultKind, uav: str, at_s: float) -> None:
    spec = f"{uav}=0.85@{at_s:.6f}" if kind == "slow" else f"{uav}@{at_s:.6f}"
    f = parse_fault(kind, spec)
    assert (f.kind, f.uav) == (kind, uav)
    assert math.isclose(f.at_s, at_s, abs_tol=1e-6)
    assert f.factor == (0.85 if kind == "slow" else 1.0)


@pytest.mark.parametrize("spec", ["uav2@3", "uav2=2.0@3", "uav2=0.85", "=0.9@1", "uav2=x@1"])
def test_a_slow_fault_needs_an_id_a_factor_in_range_and_a_time(spec: str) -> None:
    with pytest.raises(FaultError, match=r"--slow .*ID=F@T"):
        parse_fault("slow", spec)


def test_schedule_is_sorted_by_time() -> None:
    got = schedule(Fault("kill-agent", "uav2", 20.0), Fault("freeze", "uav3", 5.0))
    assert [(f.kind, f.at_s) for f in got] == [("freeze", 5.0), ("kill-agent", 20.0)]


@pytest.mark.parametrize(
    ("faults", "needle"),
    [
        ((Fault("kill-agent", "uav9", 1.0),), "no UAV 'uav9'"),
        ((Fault("kill-agent", "uav2", 1.0), Fault("kill-uav", "uav2", 2.0)), "already gone"),
        ((Fault("thaw", "uav2", 1.0),), "not frozen"),
        ((Fault("freeze", "uav2", 1.0), Fault("freeze", "uav2", 2.0)), "already frozen"),
        ((Fault("join", "uav1", 1.0),), "already exists"),
        ((Fault("kill-agent", "uav5", 1.0), Fault("join", "uav5", 2.0)), "no UAV 'uav5'"),
        ((Fault("freeze", "uav2", 3.0), Fault("thaw", "uav2", 1.0)), "not frozen"),
        ((Fault("link-up", "uav2", 1.0),), "not down then"),
        ((Fault("link-down", "uav2", 1.0), Fault("link-down", "uav2", 2.0)), "already down"),
        ((Fault("kill-uav", "uav3", 1.0), Fault("reject-upload", "uav3", 2.0)), "vehicle"),
        ((Fault("hostile", "uav9", 1.0),), "no UAV 'uav9'"),
    ],
)
def test_impossible_schedules_are_refused(faults: tuple[Fault, ...], needle: str) -> None:
    with pytest.raises(FaultError, match=needle):
        schedule(*faults)


def test_a_joined_uav_can_be_hit_after_its_join() -> None:
    got = schedule(Fault("join", "uav5", 2.0), Fault("kill-uav", "uav5", 9.0))
    assert [f.kind for f in got] == ["join", "kill-uav"]


def test_joiners_get_distinct_free_spots_in_the_start_area() -> None:
    got = schedule(Fault("join", "uav5", 2.0), Fault("join", "uav6", 3.0))
    spots = [f.start for f in got]
    assert all(s is not None for s in spots)
    taken = list(FLEET.values())
    for s in spots:
        assert s is not None
        assert math.hypot(*s) <= 60.0 + 1e-6
        assert min(math.dist(s, t) for t in taken) >= 20.0 - 1e-6
        taken.append(s)


@settings(max_examples=40)
@given(
    taken=st.lists(st.tuples(st.floats(-50, 50), st.floats(-50, 50)), min_size=0, max_size=6),
    spacing=st.floats(5.0, 30.0),
)
def test_free_spot_is_free_and_inside(taken: list[tuple[float, float]], spacing: float) -> None:
    try:
        spot = free_start_spot((0.0, 0.0), 60.0, taken, spacing)
    except FaultError:
        return
    assert math.hypot(*spot) <= 60.0 + 1e-6
    assert all(math.dist(spot, t) >= spacing - 1e-2 for t in taken)


def test_a_full_start_area_is_bad_input() -> None:
    with pytest.raises(FaultError, match="no free spot"):
        free_start_spot((0.0, 0.0), 10.0, [(0.0, 0.0)], 20.0)


def test_vehicle_faults_and_hostile_input_need_no_live_agent() -> None:
    """A vehicle outlives its killed agent (its link can still fail); a rogue may speak on any
    existing UAV's keys, a dead one's included."""
    got = schedule(
        Fault("kill-agent", "uav2", 1.0), Fault("link-down", "uav2", 2.0),
        Fault("link-up", "uav2", 3.0), Fault("timeout-upload", "uav2", 4.0),
        Fault("kill-uav", "uav3", 1.0), Fault("hostile", "uav3", 5.0),
    )  # fmt: skip
    assert [f.kind for f in got] == [
        "kill-agent", "kill-uav", "link-down", "link-up", "timeout-upload", "hostile"]
