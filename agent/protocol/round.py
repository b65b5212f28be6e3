"""One planning round's deterministic decisions, from the epoch announcement's inputs alone.

Every agent calls :func:`decide` with the same announcement and mission and so computes the same
allocation, digest and target slots: nothing here reads a clock, a peer or the vehicle.
:func:`own_task` and :func:`channel_constraint` then shape this agent's own planning problem.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from agent.mission.config import Mission
from agent.swarm.messages import EpochAnnounce, PlanCommit, trajectory_of
from planners.allocation import (
    AllocationParams,
    capacities,
    mcts_allocation,
    objective,
    objective_batch,
)
from planners.fleet import allocation_digest, assign_targets, priority_order
from planners.framework import allocate_channels
from planners.scene import Channel, Point2, Trajectory, UavTask

__all__ = [
    "RoundDecision",
    "channel_constraint",
    "commit_trajectory",
    "decide",
    "own_task",
    "reach_after",
]


@dataclass(frozen=True)
class RoundDecision:
    """What every member of an epoch agrees on."""

    epoch: int
    members: tuple[str, ...]
    """Priority order (rank 0 first)."""
    positions: dict[str, Point2]
    """Where each member will be when the plan takes effect [m]."""
    airborne: dict[str, bool]
    allocation: dict[str, str]
    """uav -> channel name."""
    objective: float
    digest: str
    targets: dict[str, Point2]


def decide(mission: Mission, announce: EpochAnnounce) -> RoundDecision:
    """Allocation (MCTS, eq. 1), digest and target slots for ``announce``'s members."""
    positions = {s.uav: (s.position_enu[0], s.position_enu[1]) for s in announce.snapshot}
    airborne = {s.uav: s.airborne for s in announce.snapshot}
    params = dataclasses.replace(mission.allocation, seed=announce.seed)
    names = {c.name for c in mission.scene.channels}
    pinned = {
        s.uav: s.channel if s.channel in names
        else nearest_channel(mission.scene.channels, positions[s.uav])
        for s in announce.snapshot if s.airborne and math.hypot(*s.velocity_enu[:2]) > 1.0
    }
    if pinned:
        allocation, value = allocate_around(mission.scene.channels, positions, pinned, params)
    else:
        allocation, value = allocate_channels(mission.scene, positions, params)
        allocation = prefer_nearer(mission.scene.channels, positions, allocation, params)
    members = tuple(priority_order(announce.members))
    digest = allocation_digest(
        announce.epoch, members, positions, mission.scene.channels, params, allocation
    )
    targets = member_targets(mission, members)
    return RoundDecision(
        announce.epoch, members, positions, airborne, allocation, value, digest, targets
    )


def nearest_channel(channels: tuple[Channel, ...], position: Point2) -> str:
    """The channel whose gate midpoint is nearest (first one on a tie)."""
    return min(channels, key=lambda c: math.dist(position, c.midpoint)).name


_MAX_FREE = 8
"""Most unpinned UAVs allocated exactly around the pinned ones (n**8 = 6561 for n = 3)."""


def allocate_around(
    channels: tuple[Channel, ...],
    positions: Mapping[str, Point2],
    pinned: Mapping[str, str],
    params: AllocationParams,
) -> tuple[dict[str, str], float]:
    """Eq. (1) with the UAVs already flying a channel kept on it; the others chosen optimally.

    A replan in flight must not send a UAV across the threat to another channel because eq. (1)
    now balances differently (a lost or joining UAV): it would cross its peers' lanes. UAVs that
    are airborne and moving keep the channel they are flying (from the announcement's snapshot;
    the nearest gate if it names none); the rest (joiners,
    UAVs still on the ground) are enumerated exactly when few (<= 8), else taken from MCTS over
    everyone and re-pinned. Deterministic from the announcement's inputs.
    """
    order = priority_order(positions)
    names = [c.name for c in channels]
    e = capacities([positions[u] for u in order], channels, params.energy_coefficient)
    w = np.array([c.value for c in channels])
    free = [i for i, u in enumerate(order) if u not in pinned]
    base = np.array([names.index(pinned[u]) if u in pinned else 0 for u in order])
    if len(free) <= _MAX_FREE:
        grids = np.array(list(itertools.product(range(len(names)), repeat=len(free))), dtype=int)
        choices = np.repeat(base[None, :], len(grids), axis=0)
        if free:
            choices[:, free] = grids
        values = objective_batch(e, w, choices)
        best = int(np.argmax(values))  # first maximum: deterministic
        choice = choices[best]
    else:
        found = mcts_allocation(e, w, params.iterations, params.seed)
        choice = np.array(found.choice)
        choice[[i for i, u in enumerate(order) if u in pinned]] = base[
            [i for i, u in enumerate(order) if u in pinned]]
    value = objective(e, w, [int(c) for c in choice])
    return {u: names[int(c)] for u, c in zip(order, choice, strict=True)}, value


def prefer_nearer(
    channels: tuple[Channel, ...],
    positions: Mapping[str, Point2],
    allocation: Mapping[str, str],
    params: AllocationParams,
) -> dict[str, str]:
    """Among allocations of equal eq. (1) value, move each UAV to its nearest channel.

    Capacities clipped at 1 make eq. (1) flat for every UAV within 1/alpha of two gates, and
    MCTS then breaks the tie arbitrarily; a replan would send a UAV beside one gate across to
    the other. One deterministic pass in priority order moves a UAV to a nearer gate whenever
    that keeps the objective (to 1e-12), so the result is still optimal.
    """
    order = priority_order(positions)
    if not order:
        return {}
    names = [c.name for c in channels]
    e = capacities([positions[u] for u in order], channels, params.energy_coefficient)
    w = np.array([c.value for c in channels])
    choice = [names.index(allocation[u]) for u in order]
    best = objective(e, w, choice)
    for i, u in enumerate(order):
        dist = [float(np.hypot(*np.subtract(positions[u], c.midpoint))) for c in channels]
        for j in sorted(range(len(channels)), key=lambda k: (dist[k], k)):
            if dist[j] >= dist[choice[i]]:
                break
            trial = [*choice[:i], j, *choice[i + 1:]]
            value = objective(e, w, trial)
            if value >= best - 1e-12:
                choice, best = trial, max(best, value)
                break
    return {u: names[c] for u, c in zip(order, choice, strict=True)}


def fleet_targets(mission: Mission) -> dict[str, Point2]:
    """Each fleet UAV's target slot, fixed for the whole mission.

    Computed from the mission alone, as ``swarmplan plan`` does (allocation from the fleet
    starts, then the lateral sweep of ``assign_targets``), so every agent agrees without
    messages, and a lost UAV's slot - where its autopilot may still be hovering - is never
    given to anyone else.
    """
    starts = mission.starts()
    if not starts:
        return {}
    allocation, _ = allocate_channels(mission.scene, starts, mission.allocation)
    order = priority_order(starts)
    channels_of = {u: mission.scene.channel(allocation[u]) for u in order}
    return assign_targets(order, channels_of, mission.target_slots, starts=starts)


def member_targets(mission: Mission, members: tuple[str, ...]) -> dict[str, Point2]:
    """Targets of an epoch's members: fleet slots, then free slots for joiners in id order.

    Joiners take the free slots nearest the target area's centre (``target_slots`` is sorted
    that way). Raises ValueError when there are more UAVs than slots.
    """
    fixed = fleet_targets(mission)
    taken = set(fixed.values())
    free = [s for s in mission.target_slots if s not in taken]
    targets: dict[str, Point2] = {}
    for uav in priority_order(members):
        if uav in fixed:
            targets[uav] = fixed[uav]
        elif free:
            targets[uav] = free.pop(0)
        else:
            raise ValueError(f"no free target slot for {uav}: enlarge the target area")
    return targets


def _axis(mission: Mission) -> tuple[np.ndarray, np.ndarray]:
    a = np.asarray(mission.start_area.center, dtype=np.float64)
    b = np.asarray(mission.target_area.center, dtype=np.float64)
    d = b - a
    n = float(np.hypot(*d))
    return a, (d / n if n > 1e-9 else np.array([1.0, 0.0]))


def channel_constraint(mission: Mission, channel: Channel, start: Point2) -> Channel | None:
    """The channel to enforce, or None when the UAV is already past its gate.

    A UAV that has flown beyond the gate (along the start-area -> target-area axis) must not be
    sent back through it by a replan; it keeps clear of the threats and its peers only.
    """
    origin, axis = _axis(mission)
    along_uav = float(np.dot(np.asarray(start) - origin, axis))
    along_gate = float(np.dot(np.asarray(channel.midpoint) - origin, axis))
    return channel if along_uav < along_gate else None


def own_task(
    decision: RoundDecision, me: str, start: Point2, depart_s: float,
    velocity: Point2 | None = None,
) -> UavTask:
    """This agent's planning problem in the round (``velocity``: None from a hover)."""
    return UavTask(me, start, decision.targets[me], depart_s=depart_s, velocity=velocity)


def commit_trajectory(commit: PlanCommit, shift_s: float = 0.0) -> Trajectory:
    """A peer's committed plan as a trajectory, its times moved by ``shift_s`` [s]."""
    return trajectory_of(commit, shift_s)


def reach_after(traj: Trajectory, t0_s: float, point: Point2) -> float:
    """How far from ``point`` the plan still goes after ``t0_s`` [m] (its remaining vertices,
    including where it is at ``t0_s``).

    A UAV is at its target only when its plan is: a plan can pass the target and come back to
    it later (PSO makes such loops to lose time), and a vehicle that passed within 5 m on the
    way out was taken to have arrived; nothing then watched it fly the loop 13 s late, across
    a lower UAV parked at its slot (0.44 m, 20 UAVs at x1)."""
    rest = traj.clip_from(t0_s).waypoints[:, :2]
    return float(np.max(np.hypot(rest[:, 0] - point[0], rest[:, 1] - point[1])))
