"""Fault schedule of ``swarmplan sim``: parse ``ID@T`` specs and check them against the fleet.

A fault is one of ``kill-agent``, ``kill-uav``, ``freeze``, ``thaw`` or ``join`` (the agent
processes), ``link-down``, ``link-up``, ``reject-upload`` or ``timeout-upload`` (the vehicle,
through its control port) or ``hostile`` (a rogue Zenoh session speaking under the UAV's keys),
aimed at a UAV id at ``T`` wall-clock seconds after the swarm's go. The whole schedule is
checked before anything is launched, so that a typo costs nothing: every error names the
option, the spec and the fix.
Joining UAVs get their start spot here too (deterministic: the first free spot of the start area
at least ``safe_distance_m`` from every fleet start and every earlier joiner), so that a start area
too small for the joiners is also bad input, not a mid-flight surprise.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

from agent.errors import FaultError
from planners.scene import Point2

__all__ = [
    "FAULT_KINDS",
    "MEMBERSHIP_KINDS",
    "VEHICLE_KINDS",
    "Fault",
    "FaultError",
    "FaultKind",
    "build_schedule",
    "free_start_spot",
    "parse_fault",
]

FaultKind = Literal[
    "kill-agent", "kill-uav", "freeze", "thaw", "join",
    "link-down", "link-up", "reject-upload", "timeout-upload", "hostile", "slow",
]  # fmt: skip
FAULT_KINDS: tuple[FaultKind, ...] = (
    "kill-agent", "kill-uav", "freeze", "thaw", "join",
    "link-down", "link-up", "reject-upload", "timeout-upload", "hostile", "slow",
)  # fmt: skip
MEMBERSHIP_KINDS: frozenset[FaultKind] = frozenset(
    {"kill-agent", "kill-uav", "freeze", "thaw", "join"}
)
"""Faults that change the swarm's membership (and so are answered by a replan)."""
VEHICLE_KINDS: frozenset[FaultKind] = frozenset(
    {"link-down", "link-up", "reject-upload", "timeout-upload", "slow"}
)
"""Faults of the vehicle simulator, sent to its control port; its agent keeps running."""

_SPEC = re.compile(r"^(?P<uav>[A-Za-z0-9_-]{1,64})@(?P<t>[0-9]+(?:\.[0-9]*)?|\.[0-9]+)$")
_SLOW = re.compile(r"^(?P<uav>[A-Za-z0-9_-]{1,64})=(?P<f>[0-9]+(?:\.[0-9]*)?|\.[0-9]+)"
                   r"@(?P<t>[0-9]+(?:\.[0-9]*)?|\.[0-9]+)$")
SLOW_RANGE = (0.5, 1.5)
"""The speed factors ``--slow`` takes (the vehicle simulator's ``speed-factor`` range)."""


@dataclass(frozen=True)
class Fault:
    """One scheduled fault."""

    kind: FaultKind
    uav: str
    """The UAV it hits (for ``join``: the new UAV's id)."""
    at_s: float
    """When, in wall-clock seconds after the swarm's go [s]."""
    start: Point2 | None = None
    """``join`` only: where the new UAV stands (east, north) [m]."""
    factor: float = 1.0
    """``slow`` only: the vehicle flies this many times its commanded speed from then on."""


def parse_fault(kind: FaultKind, spec: str) -> Fault:
    """Parse one ``ID@T`` spec of option ``--<kind>``.

    Raises:
        FaultError: the spec is not ``ID@T`` with a UAV id and a non-negative number of seconds.
    """
    if kind not in FAULT_KINDS:
        raise FaultError(f"unknown fault kind {kind!r}; use one of {', '.join(FAULT_KINDS)}")
    if kind == "slow":
        s = _SLOW.match(spec.strip())
        lo, hi = SLOW_RANGE
        if s is None or not lo <= float(s.group("f")) <= hi:
            raise FaultError(
                f"--slow {spec!r}: expected ID=F@T, a UAV id, a speed factor F in [{lo:g}, "
                f"{hi:g}] and the wall-clock seconds after the go, e.g. --slow uav2=0.85@0")
        return Fault(kind=kind, uav=s.group("uav"), at_s=float(s.group("t")),
                     factor=float(s.group("f")))
    m = _SPEC.match(spec.strip())
    if m is None:
        raise FaultError(
            f"--{kind} {spec!r}: expected ID@T, a UAV id and the wall-clock seconds after the "
            f"go, e.g. --{kind} uav2@15"
        )
    at_s = float(m.group("t"))
    if not math.isfinite(at_s):
        raise FaultError(f"--{kind} {spec!r}: T must be a finite number of seconds")
    return Fault(kind=kind, uav=m.group("uav"), at_s=at_s)


def free_start_spot(
    center: Point2, radius_m: float, taken: Iterable[Point2], spacing_m: float
) -> Point2:
    """The first spot of the start circle at least ``spacing_m`` from every taken spot.

    Candidates are the centre, then rings every ``spacing_m`` outwards, each ring's points
    ``spacing_m`` apart starting due east: deterministic, so a rerun puts joiners at the same
    place.

    Raises:
        FaultError: no spot is free.
    """
    taken_list = list(taken)
    if spacing_m <= 0:
        raise FaultError(f"spacing must be > 0 m, got {spacing_m}")
    ring = 0
    while ring * spacing_m <= radius_m + 1e-9:
        r = ring * spacing_m
        count = 1 if ring == 0 else max(1, int(2 * math.pi * r // spacing_m))
        for k in range(count):
            a = 2 * math.pi * k / count
            spot = (center[0] + r * math.cos(a), center[1] + r * math.sin(a))
            if all(math.dist(spot, t) >= spacing_m for t in taken_list):
                return (round(spot[0], 3), round(spot[1], 3))
        ring += 1
    raise FaultError(
        f"no free spot in the start area (radius {radius_m} m) at least {spacing_m} m from "
        f"the {len(taken_list)} UAVs already there; enlarge start_area or join fewer UAVs"
    )


def build_schedule(
    faults: Sequence[Fault],
    fleet: Mapping[str, Point2],
    start_center: Point2,
    start_radius_m: float,
    safe_distance_m: float,
) -> tuple[Fault, ...]:
    """Order the faults by time and check that each makes sense where it happens.

    Rules: a fault hits a UAV that exists at that time (fleet, or joined earlier); an agent
    fault needs its agent still running, a vehicle fault its vehicle; ``thaw`` follows a
    ``freeze`` of the same UAV and ``link-up`` a ``link-down``; ``join`` uses a new id; a
    ``hostile`` session may speak as any UAV that exists. Faults at the same time keep their
    command-line order.

    Returns:
        The faults sorted by time, each ``join`` with its start spot.

    Raises:
        FaultError: naming the first fault that cannot happen and why.
    """
    ordered = sorted(enumerate(faults), key=lambda ik: (ik[1].at_s, ik[0]))
    exists: set[str] = set(fleet)
    alive: set[str] = set(fleet)  # agent process running (frozen counts as alive)
    frozen: set[str] = set()
    flying: set[str] = set(fleet)  # vehicle process running
    silenced: set[str] = set()
    spots: list[Point2] = list(fleet.values())
    out: list[Fault] = []
    for _, f in ordered:
        where = f"--{f.kind} {f.uav}@{f.at_s:g}"
        if f.kind == "join":
            if f.uav in exists:
                raise FaultError(f"{where}: UAV {f.uav!r} already exists; join with a new id")
            spot = free_start_spot(start_center, start_radius_m, spots, safe_distance_m)
            spots.append(spot)
            exists.add(f.uav)
            alive.add(f.uav)
            flying.add(f.uav)
            out.append(Fault(kind="join", uav=f.uav, at_s=f.at_s, start=spot))
            continue
        if f.uav not in exists:
            known = ", ".join(sorted(exists))
            raise FaultError(f"{where}: no UAV {f.uav!r} at that time; known: {known}")
        if f.kind == "hostile":
            out.append(f)
            continue
        if f.kind in VEHICLE_KINDS:
            if f.uav not in flying:
                raise FaultError(f"{where}: the vehicle of {f.uav!r} is already gone then")
            if f.kind == "link-down":
                if f.uav in silenced:
                    raise FaultError(f"{where}: the link of {f.uav!r} is already down")
                silenced.add(f.uav)
            elif f.kind == "link-up":
                if f.uav not in silenced:
                    raise FaultError(
                        f"{where}: the link of {f.uav!r} is not down then; --link-down it earlier"
                    )
                silenced.discard(f.uav)
            out.append(f)
            continue
        if f.uav not in alive:
            raise FaultError(f"{where}: the agent of {f.uav!r} is already gone at that time")
        if f.kind == "freeze":
            if f.uav in frozen:
                raise FaultError(f"{where}: {f.uav!r} is already frozen; thaw it first")
            frozen.add(f.uav)
        elif f.kind == "thaw":
            if f.uav not in frozen:
                raise FaultError(f"{where}: {f.uav!r} is not frozen then; freeze it earlier")
            frozen.discard(f.uav)
        else:  # kill-agent, kill-uav
            alive.discard(f.uav)
            frozen.discard(f.uav)
            if f.kind == "kill-uav":
                flying.discard(f.uav)
                silenced.discard(f.uav)
        out.append(f)
    return tuple(out)
