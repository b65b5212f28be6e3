"""A planning round's decisions are deterministic, keep flying UAVs in their lanes, and clip
obstacles only in the past."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest

from agent.mission.config import load_mission
from agent.protocol.round import (
    allocate_around,
    decide,
    fleet_targets,
    member_targets,
    reach_after,
)
from agent.swarm.messages import EpochAnnounce, MemberSnapshot
from planners.allocation import capacities, objective
from planners.scene import Trajectory

ROOT = Path(__file__).resolve().parent.parent
MISSION = load_mission(ROOT / "mission_configs" / "paper-4uav.yaml")


def _announce(snaps: list[MemberSnapshot], epoch: int = 2) -> EpochAnnounce:
    members = tuple(s.uav for s in snaps)
    return EpochAnnounce(epoch, members[0], members, tuple(snaps), seed=7, start_in_s=0.5)


def test_flying_uavs_keep_their_channel_and_the_rest_is_optimal() -> None:
    channels = MISSION.scene.channels
    params = MISSION.allocation
    positions = {"uav1": (400.0, 150.0), "uav2": (380.0, 120.0), "uav3": (390.0, -130.0),
                 "uav5": (0.0, 0.0), "uav6": (0.0, 30.0)}
    pinned = {"uav1": "top", "uav2": "top", "uav3": "bottom"}
    allocation, value = allocate_around(channels, positions, pinned, params)
    assert {u: allocation[u] for u in pinned} == pinned
    order = sorted(positions, key=lambda u: int(u[3:]))
    e = capacities([positions[u] for u in order], channels, params.energy_coefficient)
    w = np.array([c.value for c in channels])
    names = [c.name for c in channels]
    free = [u for u in order if u not in pinned]
    best = max(
        objective(e, w, [names.index({**pinned, **dict(zip(free, combo, strict=True))}[u])
                         for u in order])
        for combo in itertools.product(names, repeat=len(free))
    )
    assert value == best


def test_decide_is_deterministic_and_pins_moving_uavs() -> None:
    snaps = [MemberSnapshot("uav1", (400.0, 150.0, 30.0), (9.0, 2.0, 0.0), True),
             MemberSnapshot("uav2", (380.0, 120.0, 30.0), (9.0, 2.0, 0.0), True),
             MemberSnapshot("uav3", (390.0, -130.0, 30.0), (9.0, -2.0, 0.0), True)]
    a, b = decide(MISSION, _announce(snaps)), decide(MISSION, _announce(snaps))
    assert a == b
    # Without uav4, eq. (1) alone would move uav2 to the bottom; flying, it stays on top.
    assert a.allocation == {"uav1": "top", "uav2": "top", "uav3": "bottom"}


def test_a_lost_uavs_slot_is_never_reassigned_and_joiners_get_free_ones() -> None:
    fixed = fleet_targets(MISSION)
    assert len(set(fixed.values())) == 4
    without_uav2 = member_targets(MISSION, ("uav1", "uav3", "uav4", "uav5", "uav6"))
    assert fixed["uav2"] not in without_uav2.values()
    assert all(without_uav2[u] == fixed[u] for u in ("uav1", "uav3", "uav4"))
    assert len(set(without_uav2.values())) == 5


def test_reach_after_sees_a_loop_back_to_the_target() -> None:
    """A plan through its target and out on a loop (uav6, 20 UAVs at x1): at the target on the
    way out the plan still goes 90 m away, so the UAV has not arrived; on the way back it has."""
    target = (1415.0, 26.0)
    loop = Trajectory("uav6", np.array([[1395.0, 26.0, 30.0], [1415.0, 26.0, 30.0],
                                        [1505.0, 26.0, 30.0], [1415.0, 26.0, 30.0]]),
                      speed_m_s=10.0, depart_s=100.0)
    assert reach_after(loop, 102.0, target) == 90.0  # at the target at 102 s, on the way out
    assert reach_after(loop, 111.0, target) == pytest.approx(90.0)  # at the loop's far end
    assert reach_after(loop, 118.0, target) == pytest.approx(20.0)  # coming back, 20 m out
    assert reach_after(loop, 120.0, target) == pytest.approx(0.0, abs=1e-9)
    assert reach_after(loop, 500.0, target) == pytest.approx(0.0, abs=1e-9)
    assert reach_after(loop, 0.0, target) == 90.0  # before departure: the whole plan
