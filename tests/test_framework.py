"""Algorithm 1 end to end: allocation split, targets, planning, separation, determinism."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("planners.planning", reason="needs the trajectory planner (helper traj)")

from planners import params
from planners.allocation import capacities, exact_allocation
from planners.fleet import SLOT_SPACING_FACTOR, target_slots
from planners.framework import AllocationParams, allocate_channels, solve
from planners.scene import Channel, Geofence, Scene, Threat

SCENE = Scene(
    threats=(Threat("radar", (700.0, 0.0), 200.0),),
    channels=(
        Channel("top", ((700.0, 200.0), (700.0, 500.0))),
        Channel("bottom", ((700.0, -200.0), (700.0, -500.0))),
    ),
    geofence=Geofence(
        ((-200.0, -800.0), (1700.0, -800.0), (1700.0, 800.0), (-200.0, 800.0)), 120.0
    ),
    safe_distance_m=20.0,
    cruise_altitude_m=30.0,
    speed_m_s=10.0,
)
STARTS = {"uav1": (0.0, 60.0), "uav2": (0.0, 20.0), "uav3": (0.0, -20.0), "uav4": (0.0, -60.0)}
FAST = params.PlannerParams(particles=20, iterations=60)


@pytest.mark.parametrize(
    ("ids", "top"),
    [(["uav2", "uav3"], {"uav2"}), (["uav1", "uav2", "uav3", "uav4"], {"uav1", "uav2"})],
)
def test_allocate_channels_paper_splits(ids: list[str], top: set[str]) -> None:
    positions = {u: STARTS[u] for u in ids}
    allocation, value = allocate_channels(SCENE, positions, AllocationParams(4e-3, 1000, 0))
    assert {u for u, ch in allocation.items() if ch == "top"} == top
    assert set(allocation) == set(ids)
    e = capacities([positions[u] for u in sorted(ids)], SCENE.channels, 4e-3)
    assert value == pytest.approx(exact_allocation(e, np.ones(2)).objective)


def test_allocate_channels_ignores_mapping_order() -> None:
    forward = allocate_channels(SCENE, STARTS, AllocationParams())
    backward = allocate_channels(SCENE, dict(reversed(STARTS.items())), AllocationParams())
    assert forward == backward


def test_solve_paper_two_uavs_feasible_separated_and_deterministic() -> None:
    starts = {u: STARTS[u] for u in ("uav2", "uav3")}
    slots = target_slots((1400.0, 0.0), 60.0, SLOT_SPACING_FACTOR * SCENE.safe_distance_m)
    plan = solve(SCENE, starts, slots, AllocationParams(seed=3), FAST)
    assert plan.allocation == {"uav2": "top", "uav3": "bottom"}
    assert plan.feasible
    assert plan.min_separation_m >= SCENE.safe_distance_m
    assert len(set(plan.targets.values())) == 2
    for uid, res in plan.results.items():
        assert res.trajectory is not None
        assert tuple(res.trajectory.waypoints[-1, :2]) == pytest.approx(plan.targets[uid])
        assert tuple(res.trajectory.waypoints[0, :2]) == pytest.approx(starts[uid])
    again = solve(SCENE, starts, slots, AllocationParams(seed=3), FAST)
    assert again.allocation == plan.allocation and again.targets == plan.targets
    for uid, res in plan.results.items():
        other = again.results[uid].trajectory
        assert res.trajectory is not None and other is not None
        np.testing.assert_array_equal(res.trajectory.waypoints, other.waypoints)


def test_solve_rejects_too_few_slots() -> None:
    with pytest.raises(ValueError, match="target slots"):
        solve(SCENE, STARTS, [(1400.0, 0.0)], AllocationParams(), FAST)


@pytest.mark.parametrize("name", ["paper-4uav", "three-threats", "swarm-20", "swarm-50"])
def test_shipped_fleets_fly_near_their_own_shortest_paths(name: str) -> None:
    """Issue 18's bar: every UAV feasible, none over 1.05 times its own shortest path L* (round
    the threats through its channel to its slot), the fleet within 1.01 of the sum of L*.
    swarm-50 was the regression: a slot walled in by parked neighbours (2.25 d_s pitch), and a
    hovering UAV held to the full margin from peers passing it."""
    from pathlib import Path

    from agent.mission.config import load_mission
    from planners.routes import route_through
    from planners.visibility import Circles

    mission = load_mission(Path(__file__).parent.parent / "mission_configs" / f"{name}.yaml")
    starts = mission.starts()
    plan = solve(mission.scene, starts, mission.target_slots, mission.allocation,
                 mission.planner)
    threats = mission.scene.threats
    circles = Circles.of([t.center for t in threats], [t.radius_m for t in threats])
    flown = shortest = 0.0
    for uid, result in plan.results.items():
        assert result.feasible and result.trajectory is not None, (uid, result.violations)
        best = route_through(starts[uid], plan.targets[uid],
                             mission.scene.channel(plan.allocation[uid]), circles)
        assert best is not None
        assert result.trajectory.length_m <= 1.05 * best.length_m, uid
        flown += result.trajectory.length_m
        shortest += best.length_m
    assert flown <= 1.01 * shortest
