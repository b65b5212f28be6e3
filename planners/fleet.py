"""Deterministic fleet rules every agent must apply identically: order, seeds, targets, digest.

Every agent of a swarm computes the same allocation and the same plans only if it orders the
fleet, derives per-UAV seeds, and hands out target slots by the same rules from the same inputs.
These functions are those rules. They are pure and stable across processes and machines (no
``hash()``, no dict-order dependence, canonical float rounding).

Target assignment (``assign_targets``) is a lateral sweep: paths that keep their left-to-right
order from the gates to the targets cannot cross each other needlessly. With ``u`` the direction
from the mean gate midpoint to the slot centroid and ``v`` its left normal:

1. Use the first ``m`` slots in the given order (``target_slots`` lists them nearest the target
   centre first, so the fleet packs around the centre).
2. Sort those slots by their ``v`` coordinate (then ``u``).
3. Sort the channels by their gate midpoint's ``v`` coordinate (then name); within a channel,
   sort its UAVs by their start's ``v`` coordinate when starts are given (then priority order).
4. Zip: the right-most channel gets the right-most slots, and so on, one per UAV.
5. Within a channel, its UAVs nearest its gate midpoint first (then priority order) take its
   slots deepest first, along the direction from the gate midpoint to those slots: they arrive
   in about that order, and none parks in the way of one still to come.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import re
import zlib
from collections.abc import Iterable, Mapping, Sequence

import numpy as np

from planners.allocation import AllocationParams
from planners.scene import Channel, Point2

__all__ = [
    "DEPARTURE_HOLD_S",
    "SLOT_GAP_SLACK_M",
    "SLOT_SPACING_FACTOR",
    "allocation_digest",
    "assign_targets",
    "passable_pitch_m",
    "priority_order",
    "target_slots",
    "uav_seed",
]

SLOT_SPACING_FACTOR = 1.5
"""Recommended slot pitch as a multiple of the safe distance d_s. At exactly d_s, UAVs holding
at their slots leave no legal approach to the slots between them (measured with the paper
scene: 4 UAVs, 2 of 3 seeds infeasible at 1.0 d_s, all feasible from 1.25 d_s)."""

SLOT_GAP_SLACK_M = 2.0
"""Room beyond the clearance when passing between two parked UAVs [m] (1 m each side)."""


def passable_pitch_m(safe_distance_m: float, separation_margin_m: float) -> float:
    """The slot pitch at which a UAV can pass between two parked neighbours keeping d_s plus
    half the planning margin from each (a parked UAV has no tracking error: half the margin
    is the own): ``2 (d_s + M / 2)`` plus :data:`SLOT_GAP_SLACK_M`. Every slot is then
    reachable whichever of its neighbours are parked already. The former 2.25 d_s (45 m at
    d_s 20 m) passed between two parked UAVs at 22.5 m, under the 25 m needed once the margin
    is 10 m: at 50 UAVs an inner slot walled in by parked neighbours had no approach."""
    return 2.0 * (safe_distance_m + 0.5 * separation_margin_m) + SLOT_GAP_SLACK_M

_DIGITS = re.compile(r"(\d+)")
_MAX_SLOTS = 100_000
_ROUND_M = 6
"""Decimals [m] used to make geometric sort keys immune to float noise."""


DEPARTURE_HOLD_S = 60.0
"""Longest hold of a hovering swarm's departure past the plan clock's start [s]: a UAV still
waiting for its higher-priority prefix then leaves on what it has
(``agent.protocol.departure``); until then the higher-priority plans keep clear of its start."""

def _natural_key(uav_id: str) -> tuple[tuple[object, ...], str]:
    parts = _DIGITS.split(uav_id)
    # Even indices are text, odd indices digit runs, so element types always line up.
    key = tuple(int(p) if i % 2 else p for i, p in enumerate(parts))
    return key, uav_id


def priority_order(uav_ids: Iterable[str]) -> list[str]:
    """The fleet's planning priority: natural sort of the ids (``uav2`` before ``uav10``).

    Higher priority plans first; lower-priority UAVs plan against its committed trajectory.
    Ties of the natural key (``uav02`` and ``uav2``) fall back to plain string order.

    Raises:
        ValueError: on a duplicate or empty id.
    """
    ids = list(uav_ids)
    if len(set(ids)) != len(ids):
        dupes = sorted({i for i in ids if ids.count(i) > 1})
        raise ValueError(f"duplicate UAV ids {dupes}: every UAV needs a unique id")
    if any(not i for i in ids):
        raise ValueError("empty UAV id: every UAV needs a non-empty id")
    return sorted(ids, key=_natural_key)


def uav_seed(seed: int, uav_id: str) -> int:
    """A per-UAV seed derived from the round's seed, identical in every process.

    ``numpy.random.SeedSequence([seed, crc32(uav_id)])``: it depends on neither
    ``PYTHONHASHSEED`` nor the platform, and distinct ids give independent streams.

    Raises:
        ValueError: if ``seed`` is negative.
    """
    if seed < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    state = np.random.SeedSequence([seed, zlib.crc32(uav_id.encode("utf-8"))]).generate_state(1)
    return int(state[0])


def target_slots(center: Point2, radius_m: float, spacing_m: float) -> tuple[Point2, ...]:
    """Every slot of a hexagonal lattice (pitch ``spacing_m``) centred in the target circle.

    Hex packing is the densest arrangement with pairwise spacing >= ``spacing_m``. Slots are
    ordered by distance from the centre, then by angle counter-clockwise from east, so the
    first ``m`` slots are the ``m`` most central ones. Use a spacing above the safe distance
    (``SLOT_SPACING_FACTOR``): UAVs hold at their slots after arrival.

    Raises:
        ValueError: on a non-positive spacing, a negative radius, or too many slots.
    """
    if not spacing_m > 0.0 or not math.isfinite(spacing_m):
        raise ValueError(f"spacing_m must be a positive finite number, got {spacing_m}")
    if not radius_m >= 0.0 or not math.isfinite(radius_m):
        raise ValueError(f"radius_m must be a finite number >= 0, got {radius_m}")
    rows = math.floor(radius_m / (spacing_m * math.sqrt(3.0) / 2.0)) + 1
    cols = math.floor(radius_m / spacing_m + rows / 2.0) + 1
    if (2 * rows + 1) * (2 * cols + 1) > 4 * _MAX_SLOTS:
        raise ValueError(
            f"target circle radius {radius_m} m at spacing {spacing_m} m gives too many slots; "
            "increase the spacing or shrink the target area"
        )
    i, j = np.meshgrid(np.arange(-cols, cols + 1), np.arange(-rows, rows + 1), indexing="ij")
    dx = spacing_m * (i + 0.5 * j).ravel()
    dy = spacing_m * (math.sqrt(3.0) / 2.0 * j).ravel()
    dist = np.hypot(dx, dy)
    inside = dist <= radius_m * (1.0 + 1e-12) + 1e-9
    dx, dy, dist = dx[inside], dy[inside], dist[inside]
    angle = np.mod(np.arctan2(dy, dx), 2.0 * math.pi)
    angle = np.where(dist > 0.0, angle, 0.0)
    order = np.lexsort((np.round(angle, 9), np.round(dist, _ROUND_M)))
    cx, cy = center
    return tuple((float(cx + dx[o]), float(cy + dy[o])) for o in order)


def assign_targets(
    uav_ids_in_priority: Sequence[str],
    channels_of: Mapping[str, Channel],
    slots: Sequence[Point2],
    starts: Mapping[str, Point2] | None = None,
) -> dict[str, Point2]:
    """Give each UAV its own target slot by the lateral sweep in the module docstring.

    Args:
        uav_ids_in_priority: the fleet in priority order (``priority_order``).
        channels_of: each UAV's allocated channel.
        slots: candidate target slots (e.g. ``target_slots``); the first ``m`` are used.
        starts: optional start positions [m]; orders UAVs sharing a channel laterally.

    Raises:
        ValueError: if there are fewer slots than UAVs or a UAV has no channel.
    """
    ids = list(uav_ids_in_priority)
    if len(slots) < len(ids):
        raise ValueError(
            f"{len(ids)} UAVs but only {len(slots)} target slots: enlarge the target area "
            "or reduce the safe distance"
        )
    missing = [u for u in ids if u not in channels_of]
    if missing:
        raise ValueError(f"UAVs {missing} have no allocated channel")
    if not ids:
        return {}
    used = np.asarray(slots[: len(ids)], dtype=np.float64).reshape(len(ids), 2)
    mids = np.array([channels_of[u].midpoint for u in ids], dtype=np.float64)
    u_dir = used.mean(axis=0) - mids.mean(axis=0)
    norm = float(np.hypot(*u_dir))
    u_dir = u_dir / norm if norm > 1e-9 else np.array([1.0, 0.0])
    v_dir = np.array([-u_dir[1], u_dir[0]])

    def lateral(p: Point2 | np.ndarray) -> float:
        return round(float(np.dot(p, v_dir)), _ROUND_M)

    def along(p: Point2 | np.ndarray) -> float:
        return round(float(np.dot(p, u_dir)), _ROUND_M)

    slot_order = sorted(range(len(ids)), key=lambda k: (lateral(used[k]), along(used[k]), k))
    rank = {u: k for k, u in enumerate(ids)}

    def uav_key(u: str) -> tuple[float, float, str, float, int]:
        ch = channels_of[u]
        start_v = lateral(starts[u]) if starts is not None and u in starts else 0.0
        return (lateral(ch.midpoint), along(ch.midpoint), ch.name, start_v, rank[u])

    out: dict[str, Point2] = {}
    first = 0  # the channel's share of slot_order starts here
    for _, run in itertools.groupby(sorted(ids, key=uav_key), key=lambda u: channels_of[u].name):
        group = list(run)
        mid = channels_of[group[0]].midpoint
        mine = [slot_order[first + k] for k in range(len(group))]
        by_arrival = sorted(group, key=lambda u: (
            round(math.dist(starts[u], mid), _ROUND_M)
            if starts is not None and u in starts else 0.0, rank[u]))
        for u, k in zip(by_arrival, _deepest_first(used[mine], mid), strict=True):
            out[u] = (float(used[mine[k]][0]), float(used[mine[k]][1]))
        first += len(group)
    return out


def _deepest_first(slots: np.ndarray, gate_mid: Point2) -> list[int]:
    """Indices of one channel's ``slots``, the deepest along its approach first.

    A channel's UAVs arrive one after another, the one nearest the gate first (they leave
    together); one that parks short of the others' slots is in their way (20 UAVs: 7 of 10
    peer-free approaches came within 8-15 m of a parked peer). So the nearest gets the slot
    farthest along the direction from the gate to the slots, and so on.
    """
    a = slots.mean(axis=0) - np.asarray(gate_mid, dtype=np.float64)
    a = a / max(float(np.hypot(*a)), 1e-9)
    n = np.array([-a[1], a[0]])
    return sorted(range(len(slots)), key=lambda k: (-round(float(slots[k] @ a), _ROUND_M),
                                                     round(float(slots[k] @ n), _ROUND_M), k))


def _num(x: float) -> str:
    """A float as a canonical string: 12 significant digits, no negative zero."""
    value = float(x)
    if not math.isfinite(value):
        raise ValueError(f"non-finite number {value} in allocation inputs")
    text = f"{value:.12g}"
    return "0" if text in ("-0", "0") else text


def _mm(x: float) -> str:
    """A coordinate [m] rounded to the millimetre, canonical."""
    if not math.isfinite(float(x)):
        raise ValueError(f"non-finite coordinate {x} in allocation inputs")
    text = f"{float(x):.3f}"
    return text[1:] if text.startswith("-") and float(text) == 0.0 else text


def allocation_digest(
    epoch: int,
    members: Iterable[str],
    positions: Mapping[str, Point2],
    channels: Sequence[Channel],
    params: AllocationParams,
    allocation: Mapping[str, str],
) -> str:
    """SHA-256 (hex) over a canonical JSON of one round's allocation and all of its inputs.

    Agents publish it so that any disagreement (different membership, positions, channels,
    parameters or result) is visible at once. Members are put in priority order, positions
    rounded to the millimetre, other floats to 12 significant digits.

    Raises:
        ValueError: if a member lacks a position or an allocation.
    """
    order = priority_order(members)
    lacking = [u for u in order if u not in positions or u not in allocation]
    if lacking:
        raise ValueError(f"members {lacking} lack a position or an allocated channel")
    doc = {
        "v": "swarmplan-allocation-1",
        "epoch": int(epoch),
        "members": order,
        "positions": [[_mm(positions[u][0]), _mm(positions[u][1])] for u in order],
        "channels": [
            {
                "name": ch.name,
                "gate": [[_mm(p[0]), _mm(p[1])] for p in ch.gate],
                "value": _num(ch.value),
            }
            for ch in channels
        ],
        "params": {
            f.name: _num(v) if isinstance(v, float) else v
            for f in dataclasses.fields(params)
            for v in [getattr(params, f.name)]
        },
        "allocation": [allocation[u] for u in order],
    }
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"), ensure_ascii=True)
    return hashlib.sha256(text.encode("ascii")).hexdigest()
