"""Fleet rules: priority order, per-UAV seeds, target slots and assignment, allocation digest."""

from __future__ import annotations

import dataclasses
import itertools
import math
import random
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planners.allocation import AllocationParams, mcts_allocation
from planners.fleet import (
    allocation_digest,
    assign_targets,
    priority_order,
    target_slots,
    uav_seed,
)
from planners.scene import Channel

ROOT = Path(__file__).resolve().parent.parent
TOP = Channel("top", ((700.0, 200.0), (700.0, 500.0)))
BOTTOM = Channel("bottom", ((700.0, -200.0), (700.0, -500.0)))


def test_priority_order_is_natural_and_rejects_duplicates() -> None:
    assert priority_order(["uav10", "uav2", "uav1", "alpha"]) == ["alpha", "uav1", "uav2", "uav10"]
    assert priority_order(["b2c10", "b2c9", "b10c1"]) == ["b2c9", "b2c10", "b10c1"]
    with pytest.raises(ValueError, match="duplicate"):
        priority_order(["uav1", "uav1"])


@given(st.lists(st.from_regex(r"[a-z]{1,3}[0-9]{0,3}", fullmatch=True), unique=True, max_size=8))
@settings(max_examples=50, deadline=None)
def test_priority_order_ignores_input_order(ids: list[str]) -> None:
    assert priority_order(ids) == priority_order(reversed(ids))
    assert sorted(priority_order(ids)) == sorted(ids)


def test_uav_seed_differs_per_uav_and_seed() -> None:
    seeds = {uav_seed(s, f"uav{k}") for s in range(3) for k in range(20)}
    assert len(seeds) == 60
    assert all(0 <= s < 2**32 for s in seeds)
    with pytest.raises(ValueError, match="seed"):
        uav_seed(-1, "uav1")


@given(
    st.floats(0.0, 150.0),
    st.floats(5.0, 60.0),
    st.tuples(st.floats(-1e4, 1e4), st.floats(-1e4, 1e4)),
)
@settings(max_examples=40, deadline=None)
def test_target_slots_fit_and_are_spaced(
    radius_m: float, spacing_m: float, center: tuple[float, float]
) -> None:
    slots = target_slots(center, radius_m, spacing_m)
    assert slots[0] == pytest.approx(center)
    for x, y in slots:
        assert math.hypot(x - center[0], y - center[1]) <= radius_m + 1e-6
    for (ax, ay), (bx, by) in itertools.combinations(slots, 2):
        assert math.hypot(ax - bx, ay - by) >= spacing_m * (1.0 - 1e-9)
    dists = [math.hypot(x - center[0], y - center[1]) for x, y in slots]
    assert all(b >= a - 1e-6 for a, b in itertools.pairwise(dists))


def test_target_slots_hex_count() -> None:
    # One centre slot and a full ring of six at exactly one spacing.
    assert len(target_slots((0.0, 0.0), 20.0, 20.0)) == 7
    assert len(target_slots((0.0, 0.0), 19.0, 20.0)) == 1
    with pytest.raises(ValueError, match="spacing_m"):
        target_slots((0.0, 0.0), 10.0, 0.0)


def _fleet(k: int) -> list[str]:
    return [f"uav{i + 1}" for i in range(k)]


@given(st.lists(st.booleans(), min_size=1, max_size=12), st.integers(0, 6))
@settings(max_examples=40, deadline=None)
def test_assign_targets_injective_and_deterministic(tops: list[bool], extra: int) -> None:
    ids = _fleet(len(tops))
    channels_of = {u: TOP if t else BOTTOM for u, t in zip(ids, tops, strict=True)}
    starts = {u: (0.0, 10.0 * i) for i, u in enumerate(ids)}
    slots = target_slots((1400.0, 0.0), 200.0, 20.0)[: len(ids) + extra]
    first = assign_targets(ids, channels_of, slots, starts=starts)
    again = assign_targets(list(ids), dict(reversed(channels_of.items())), slots, starts=starts)
    assert first == again
    assert sorted(first) == sorted(ids)
    assert len(set(first.values())) == len(ids)
    assert set(first.values()) <= set(slots)


def test_assign_targets_keeps_channel_sides_and_fills_deepest_first() -> None:
    ids = _fleet(4)
    channels_of = {"uav1": TOP, "uav2": BOTTOM, "uav3": TOP, "uav4": BOTTOM}
    slots = [(1400.0, -60.0), (1400.0, -20.0), (1400.0, 20.0), (1400.0, 60.0)]
    starts = {"uav1": (0.0, -30.0), "uav2": (0.0, -10.0), "uav3": (0.0, 10.0), "uav4": (0.0, 30.0)}
    got = assign_targets(ids, channels_of, slots, starts=starts)
    # Bottom channel takes the two southern slots. Within a channel, the UAV nearer its gate
    # arrives first and takes the slot farther along the approach from the gate (for the top
    # gate, coming from the north-west, the southern one), so it parks out of the way of the
    # one that follows.
    assert got == {
        "uav2": (1400.0, -20.0),
        "uav4": (1400.0, -60.0),
        "uav3": (1400.0, 20.0),
        "uav1": (1400.0, 60.0),
    }


@given(st.integers(2, 10), st.integers(0, 2**16))
@settings(max_examples=30, deadline=None)
def test_assign_targets_nearest_the_gate_parks_deepest(n: int, seed: int) -> None:
    rng = random.Random(seed)
    ids = _fleet(n)
    starts = {u: (rng.uniform(-100.0, 100.0), rng.uniform(-100.0, 100.0)) for u in ids}
    slots = target_slots((1400.0, 0.0), 200.0, 30.0)[:n]
    got = assign_targets(ids, dict.fromkeys(ids, TOP), slots, starts=starts)
    approach = np.subtract(np.mean(slots, axis=0), TOP.midpoint)
    depth = {u: float(np.dot(got[u], approach)) for u in ids}
    by_distance = sorted(ids, key=lambda u: (math.dist(starts[u], TOP.midpoint), u))
    assert all(depth[a] >= depth[b] - 1e-6 for a, b in itertools.pairwise(by_distance))


def test_assign_targets_too_few_slots() -> None:
    with pytest.raises(ValueError, match="target slots"):
        assign_targets(_fleet(3), dict.fromkeys(_fleet(3), TOP), [(0.0, 0.0), (30.0, 0.0)])


def _digest_inputs() -> dict[str, object]:
    return {
        "epoch": 3,
        "members": ["uav2", "uav1"],
        "positions": {"uav1": (0.0, 10.0), "uav2": (0.0, -10.0)},
        "channels": [TOP, BOTTOM],
        "params": AllocationParams(energy_coefficient=4e-3, iterations=1000, seed=0),
        "allocation": {"uav1": "top", "uav2": "bottom"},
    }


def test_digest_equal_for_equal_inputs() -> None:
    a = allocation_digest(**_digest_inputs())  # type: ignore[arg-type]
    inputs = _digest_inputs()
    inputs["members"] = ["uav1", "uav2"]  # order of members does not matter
    inputs["positions"] = {"uav2": (0.0, -10.0 + 1e-7), "uav1": (-0.0, 10.0)}  # below 1 mm
    assert allocation_digest(**inputs) == a  # type: ignore[arg-type]
    assert len(a) == 64 and int(a, 16) >= 0


@pytest.mark.parametrize(
    "change",
    [
        {"epoch": 4},
        {"members": ["uav1", "uav2", "uav3"],
         "positions": {"uav1": (0.0, 10.0), "uav2": (0.0, -10.0), "uav3": (0.0, 0.0)},
         "allocation": {"uav1": "top", "uav2": "bottom", "uav3": "top"}},
        {"positions": {"uav1": (0.0, 10.01), "uav2": (0.0, -10.0)}},
        {"channels": [TOP, dataclasses.replace(BOTTOM, value=1.5)]},
        {"channels": [BOTTOM, TOP]},
        {"channels": [TOP, dataclasses.replace(BOTTOM, gate=((700.0, -210.0), (700.0, -500.0)))]},
        {"params": AllocationParams(energy_coefficient=4.1e-3)},
        {"params": AllocationParams(iterations=999)},
        {"params": AllocationParams(seed=1)},
        {"allocation": {"uav1": "bottom", "uav2": "bottom"}},
    ],
)
def test_digest_changes_with_any_input(change: dict[str, object]) -> None:
    base = allocation_digest(**_digest_inputs())  # type: ignore[arg-type]
    assert allocation_digest(**(_digest_inputs() | change)) != base  # type: ignore[arg-type]


def _allocation_text() -> str:
    """A seeded 30-UAV MCTS allocation as text, to compare across processes."""
    rng = np.random.default_rng(1)
    e = rng.uniform(0.01, 0.2, size=(30, 3))
    return "".join(map(str, mcts_allocation(e, np.ones(3), 600, seed=4).choice))


def test_seed_digest_and_allocation_stable_across_processes() -> None:
    code = (
        "from tests.test_fleet import _digest_inputs;"
        "from planners.fleet import allocation_digest, uav_seed;"
        "from tests.test_fleet import _allocation_text;"
        "print(uav_seed(7, 'uav3'), uav_seed(0, 'uav10'), allocation_digest(**_digest_inputs()),"
        "      _allocation_text())"
    )
    outputs = {
        tuple(
            subprocess.run(
            [sys.executable, "-c", code],
                env={"PYTHONHASHSEED": str(h), "PYTHONPATH": str(ROOT)},
                cwd=ROOT,
                capture_output=True,
                text=True,
                check=True,
            ).stdout.split()
        )
        for h in (1, 2)
    }
    here = [str(uav_seed(7, "uav3")), str(uav_seed(0, "uav10")),
            allocation_digest(**_digest_inputs()), _allocation_text()]  # type: ignore[arg-type]
    assert outputs == {tuple(here)}
