"""Checks across fields of a structurally valid mission, and the generated channels.

The pydantic models (:mod:`agent.mission.schema`) check one field at a time. Here are the
relations an operator can get wrong while every single number is fine: areas inside threats,
gates that are not beside their threat, a geofence that leaves no way through, a target area too
small for the fleet at the safe distance. Each problem is a :class:`Problem` with the field path
it is about and a message that says what to change.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from agent.mission.schema import ChannelSpec, MissionSpec, ThreatSpec
from planners.fleet import SLOT_SPACING_FACTOR, passable_pitch_m, target_slots
from planners.geometry import point_in_polygon, point_segment_distance, segments_intersect
from planners.scene import Point2

__all__ = [
    "GATE_TOLERANCE_M",
    "Problem",
    "check_mission",
    "fleet_size",
    "generate_channels",
    "target_spacing_m",
    "travel_direction",
]

GATE_TOLERANCE_M = 1.0
"""How far a gate's inner end may be from its threat's edge (and how far inside) [m]."""

GENERATED_GATE_FACTOR = 1.5
"""A generated gate reaches this many threat radii out from the threat's edge."""

_BESIDE_COS = math.cos(math.radians(45.0))
"""A gate is beside its threat when it attaches within 45 deg of the cross-track direction."""

Loc = tuple[str | int, ...]


@dataclass(frozen=True)
class Problem:
    """One thing wrong with a mission: where (a field path) and what to do about it."""

    loc: Loc
    message: str


def _fmt(p: Sequence[float] | NDArray[np.float64]) -> str:
    return "[" + ", ".join(f"{float(v):g}" for v in p) + "]"


def _boundary_distance(points: NDArray[np.float64], polygon: NDArray[np.float64]
                       ) -> NDArray[np.float64]:
    """Distance [m] from each point (N, 2) to the nearest polygon edge."""
    nxt = np.roll(polygon, -1, axis=0)
    return np.asarray(point_segment_distance(points[:, None, :], polygon, nxt).min(axis=1))


def _circle_inside(center: Point2, radius_m: float, polygon: NDArray[np.float64]) -> bool:
    c = np.asarray(center, dtype=np.float64)[None, :]
    return bool(point_in_polygon(c, polygon)[0]) and bool(
        _boundary_distance(c, polygon)[0] >= radius_m)


def travel_direction(spec: MissionSpec) -> NDArray[np.float64]:
    """Unit vector from the start area's centre to the target area's (east, north)."""
    d = np.subtract(spec.target_area.center, spec.start_area.center)
    norm = float(np.linalg.norm(d))
    return d / norm if norm > 0 else np.array([1.0, 0.0])


def target_spacing_m(spec: MissionSpec) -> float:
    """Distance between neighbouring target slots [m]: d_s with planners.fleet's margin.

    UAVs hold at their slots after arrival; at exactly d_s apart they would block each other's
    approach (measured by helper alloc), hence ``SLOT_SPACING_FACTOR`` x d_s, or the passable
    pitch (:func:`planners.fleet.passable_pitch_m`) when the target area holds the fleet that
    far apart (then a UAV can pass between two parked ones).
    """
    wide = passable_pitch_m(spec.safe_distance_m, spec.planner.separation_margin_m)
    try:
        if len(target_slots(spec.target_area.center, spec.target_area.radius_m, wide)) \
                >= fleet_size(spec):
            return wide
    except ValueError:
        pass  # too many slots even at the wide pitch: the narrow one is checked and reported
    return SLOT_SPACING_FACTOR * spec.safe_distance_m


def fleet_size(spec: MissionSpec) -> int:
    """How many UAVs the mission must accommodate: the fleet, else the agent's minimum."""
    return len(spec.fleet) or (spec.agent.min_fleet or 1)


def _free_length_along(start: NDArray[np.float64], end: NDArray[np.float64], spec: MissionSpec,
                       samples: int = 2001) -> float:
    """Length [m] of the segment inside the geofence and outside every threat (sampled)."""
    t = np.linspace(0.0, 1.0, samples)[:, None]
    pts = start + t * (end - start)
    free = point_in_polygon(pts, np.asarray(spec.geofence.polygon, dtype=np.float64))
    for th in spec.threats:
        free &= np.linalg.norm(pts - np.asarray(th.center), axis=1) >= th.radius_m
    return float(free.mean() * np.linalg.norm(end - start))


def _ray_clearance(origin: NDArray[np.float64], direction: NDArray[np.float64], length_m: float,
                   spec: MissionSpec, own: str) -> float:
    """How far [m] along the ray stays inside the geofence and clear of other threats."""
    samples = 1001
    s = np.linspace(0.0, length_m, samples)
    pts = origin + s[:, None] * direction
    free = point_in_polygon(pts, np.asarray(spec.geofence.polygon, dtype=np.float64))
    for th in spec.threats:
        if th.name != own:
            free &= np.linalg.norm(pts - np.asarray(th.center), axis=1) >= th.radius_m
    blocked = np.flatnonzero(~free)
    if blocked.size == 0:
        return length_m
    return float(s[blocked[0] - 1]) if blocked[0] > 0 else 0.0


def generate_channels(spec: MissionSpec) -> tuple[ChannelSpec, ...]:
    """Two channels per threat: a gate beside each side, perpendicular to the travel direction.

    Each gate runs from the threat's edge straight out, cross-track, for 1.5 threat radii or
    until it meets the geofence or another threat. With one threat the channels are called
    "top" (left of the start->target direction) and "bottom"; otherwise "<threat>-left" and
    "<threat>-right". A side with less than ``safe_distance_m`` of room is left out.
    """
    d = travel_direction(spec)
    left = np.array([-d[1], d[0]])
    out: list[ChannelSpec] = []
    for th in spec.threats:
        c = np.asarray(th.center, dtype=np.float64)
        for side, normal in (("left", left), ("right", -left)):
            if len(spec.threats) == 1:
                name = "top" if side == "left" else "bottom"
            else:
                name = f"{th.name}-{side}"
            inner = c + normal * th.radius_m
            length = _ray_clearance(inner, normal, GENERATED_GATE_FACTOR * th.radius_m, spec,
                                    th.name)
            if length < spec.safe_distance_m:
                continue
            outer = inner + normal * length
            gate = ((float(inner[0]), float(inner[1])), (float(outer[0]), float(outer[1])))
            # Built without re-validation: "<threat>-right" may exceed the 64 characters
            # allowed for names typed by the operator, and nothing else here can be invalid.
            out.append(ChannelSpec.model_construct(name=name, gate=gate, value=th.value,
                                                   threat=th.name))
    return tuple(out)


def _duplicates(names: Sequence[str], field: str, what: str) -> list[Problem]:
    problems: list[Problem] = []
    first: dict[str, int] = {}
    key = "id" if field == "fleet" else "name"
    for i, name in enumerate(names):
        if name in first:
            problems.append(Problem(
                (field, i, key),
                f"{name!r} is already used by {field}[{first[name]}]; each {what} needs its "
                f"own {key}"))
        else:
            first[name] = i
    return problems


def _check_geofence(spec: MissionSpec) -> list[Problem]:
    problems: list[Problem] = []
    poly = np.asarray(spec.geofence.polygon, dtype=np.float64)
    n = len(poly)
    for i in range(n):
        for j in range(i + 2, n):
            if i == 0 and j == n - 1:
                continue
            if segments_intersect(poly[i], poly[(i + 1) % n], poly[j], poly[(j + 1) % n]):
                problems.append(Problem(
                    ("geofence", "polygon", j),
                    f"edge {j}-{(j + 1) % n} crosses edge {i}-{i + 1}; list the vertices in "
                    "order around the boundary"))
                return problems
    x, y = poly[:, 0], poly[:, 1]
    area = 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
    if abs(area) < 1.0:
        problems.append(Problem(("geofence", "polygon"),
                                f"encloses {abs(area):.3g} m^2; give at least 3 vertices that "
                                "enclose the operating area"))
        return problems
    gf = spec.geofence
    if gf.min_altitude_m >= gf.max_altitude_m:
        problems.append(Problem(("geofence", "min_altitude_m"),
                                f"{gf.min_altitude_m:g} must be below max_altitude_m "
                                f"{gf.max_altitude_m:g}"))
    elif not gf.min_altitude_m <= spec.cruise.altitude_m <= gf.max_altitude_m:
        problems.append(Problem(("cruise", "altitude_m"),
                                f"{spec.cruise.altitude_m:g} must be within the geofence's "
                                f"altitude band [{gf.min_altitude_m:g}, {gf.max_altitude_m:g}] m"))
    return problems


def _check_areas(spec: MissionSpec) -> list[Problem]:
    problems: list[Problem] = []
    poly = np.asarray(spec.geofence.polygon, dtype=np.float64)
    for field in ("start_area", "target_area"):
        area = getattr(spec, field)
        for k, th in enumerate(spec.threats):
            gap = math.dist(area.center, th.center) - th.radius_m - area.radius_m
            if gap < 0:
                problems.append(Problem(
                    (field,), f"circle at {_fmt(area.center)} r {area.radius_m:g} m overlaps "
                    f"threat {th.name!r} (centre {_fmt(th.center)}, r {th.radius_m:g} m) by "
                    f"{-gap:.1f} m; move it away, or shrink {field}.radius_m or "
                    f"threats[{k}].radius_m"))
        if not _circle_inside(area.center, area.radius_m, poly):
            problems.append(Problem(
                (field,), f"circle at {_fmt(area.center)} r {area.radius_m:g} m is not inside "
                "geofence.polygon; enlarge the geofence or move the area"))
    if math.dist(spec.start_area.center, spec.target_area.center) < 1e-6:
        problems.append(Problem(("target_area", "center"),
                                "is the start_area's centre; the target must lie elsewhere"))
    return problems


def _check_fleet(spec: MissionSpec,
                 slots_of: Callable[[Point2, float, float], tuple[Point2, ...]]) -> list[Problem]:
    problems = _duplicates([u.id for u in spec.fleet], "fleet", "UAV")
    sa = spec.start_area
    d_s = spec.safe_distance_m
    for i, uav in enumerate(spec.fleet):
        off = math.dist(uav.start, sa.center) - sa.radius_m
        if off > 1e-9:
            problems.append(Problem(("fleet", i, "start"),
                                    f"{_fmt(uav.start)} is {off:.1f} m outside start_area "
                                    f"(centre {_fmt(sa.center)}, r {sa.radius_m:g} m)"))
        for th in spec.threats:
            depth = th.radius_m - math.dist(uav.start, th.center)
            if depth > 0:  # inside the start area only when the area overlaps it (reported)
                problems.append(Problem(("fleet", i, "start"),
                                        f"{_fmt(uav.start)} is {depth:.1f} m inside threat "
                                        f"{th.name!r} (centre {_fmt(th.center)}, r "
                                        f"{th.radius_m:g} m); move it out of the threat"))
        for j in range(i):
            gap = math.dist(uav.start, spec.fleet[j].start)
            if gap < d_s:
                problems.append(Problem(("fleet", i, "start"),
                                        f"{_fmt(uav.start)} is {gap:.1f} m from "
                                        f"{spec.fleet[j].id}'s start; UAVs must start at least "
                                        f"safe_distance_m ({d_s:g} m) apart"))
    n = fleet_size(spec)
    if spec.agent.min_fleet is not None and spec.fleet and spec.agent.min_fleet > len(spec.fleet):
        problems.append(Problem(("agent", "min_fleet"),
                                f"{spec.agent.min_fleet} must not exceed the fleet's "
                                f"{len(spec.fleet)} UAVs"))
    ta = spec.target_area
    spacing = target_spacing_m(spec)
    try:
        fits = len(slots_of(ta.center, ta.radius_m, spacing))
    except ValueError as exc:  # e.g. a huge area at a tiny spacing: too many slots to lay out
        problems.append(Problem(("target_area", "radius_m"), f"{ta.radius_m:g}: {exc}"))
        return problems
    if fits < n:
        needed = ta.radius_m
        while len(slots_of(ta.center, needed, spacing)) < n:
            needed += d_s / 4.0
        problems.append(Problem(("target_area", "radius_m"),
                                f"{ta.radius_m:g} fits {fits} target slot(s) {spacing:g} m "
                                f"apart ({SLOT_SPACING_FACTOR:g} x safe_distance_m), the fleet "
                                f"needs {n}; make it at least {needed:g} m or lower "
                                "safe_distance_m"))
    if spec.cruise.speed_m_s > spec.agent.vehicle_max_speed_m_s:
        problems.append(Problem(("cruise", "speed_m_s"),
                                f"{spec.cruise.speed_m_s:g} exceeds the vehicle's top speed "
                                f"(agent.vehicle_max_speed_m_s "
                                f"{spec.agent.vehicle_max_speed_m_s:g}); lower it"))
    return problems


def _gate_threat(spec: MissionSpec, ch: ChannelSpec) -> ThreatSpec | None:
    if ch.threat is not None:
        return next((t for t in spec.threats if t.name == ch.threat), None)

    def gap(t: ThreatSpec) -> float:
        return min(math.dist(p, t.center) for p in ch.gate) - t.radius_m

    return min(spec.threats, key=gap)


def _check_channel(spec: MissionSpec, i: int, ch: ChannelSpec) -> list[Problem]:
    loc: Loc = ("channels", i, "gate")
    a, b = (np.asarray(p, dtype=np.float64) for p in ch.gate)
    if float(np.linalg.norm(b - a)) < 1e-6:
        return [Problem(loc, f"{_fmt(ch.gate[0])} to itself is a point; a gate needs two "
                             "different ends")]
    problems: list[Problem] = []
    for other in spec.threats:
        reach = float(point_segment_distance(np.asarray(other.center, dtype=np.float64), a, b))
        if reach < other.radius_m - GATE_TOLERANCE_M:
            problems.append(Problem(loc, f"crosses threat {other.name!r}: it comes {reach:.1f} m "
                                         f"from the centre, radius {other.radius_m:g} m; a gate "
                                         "runs from the threat's edge outward"))
    if problems:
        return problems
    th = _gate_threat(spec, ch)
    if th is None:
        return [Problem(("channels", i, "threat"),
                        f"{ch.threat!r} is not a threat of this mission; use one of "
                        f"{', '.join(t.name for t in spec.threats)}")]
    c = np.asarray(th.center, dtype=np.float64)
    inner = min((a, b), key=lambda p: float(np.linalg.norm(p - c)))
    gap = float(np.linalg.norm(inner - c)) - th.radius_m
    if gap > GATE_TOLERANCE_M:
        return [Problem(loc, f"does not touch threat {th.name!r}: its nearer end "
                             f"{_fmt(inner)} is {gap:.1f} m from the edge; start it on the "
                             f"edge, {th.radius_m:g} m from the centre {_fmt(th.center)}")]
    radial = (inner - c) / float(np.linalg.norm(inner - c))
    if abs(float(radial @ travel_direction(spec))) > _BESIDE_COS:
        problems.append(Problem(loc, f"attaches to threat {th.name!r} at {_fmt(inner)}, in "
                                     "front of or behind it; put the gate beside the threat, "
                                     "across the start->target direction"))
    poly = np.asarray(spec.geofence.polygon, dtype=np.float64)
    if not point_in_polygon(inner[None, :], poly)[0]:
        problems.append(Problem(loc, f"its end at the threat {_fmt(inner)} is outside "
                                     "geofence.polygon; no UAV could use this channel"))
    else:
        free = _free_length_along(a, b, spec)
        if free < spec.safe_distance_m:
            problems.append(Problem(loc, f"only {free:.1f} m of it is inside the geofence and "
                                         "clear of threats; a channel needs at least "
                                         f"safe_distance_m ({spec.safe_distance_m:g} m)"))
    return problems


def _check_passage(spec: MissionSpec, cells: int = 240) -> list[Problem]:
    """Is there a way from start to target area inside the fence and outside every threat?

    A flood fill on a grid of ``cells`` across the geofence. A cell counts as free when free
    space may lie within it (its centre is within half a diagonal of it), so gaps narrower
    than the grid never cause a false error; the planner is the judge of those.
    """
    poly = np.asarray(spec.geofence.polygon, dtype=np.float64)
    lo, hi = poly.min(axis=0), poly.max(axis=0)
    h = max(float((hi - lo).max()) / cells, 0.5)
    slack = h * math.sqrt(0.5)
    xs = np.arange(lo[0], hi[0] + h, h)
    ys = np.arange(lo[1], hi[1] + h, h)
    gx, gy = np.meshgrid(xs, ys)
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    free = point_in_polygon(pts, poly) | (_boundary_distance(pts, poly) < slack)
    for th in spec.threats:
        free &= np.linalg.norm(pts - np.asarray(th.center), axis=1) > th.radius_m - slack
    grid = free.reshape(gx.shape)

    def cell(p: Point2) -> tuple[int, int]:
        return (round((p[1] - lo[1]) / h), round((p[0] - lo[0]) / h))

    s, t = cell(spec.start_area.center), cell(spec.target_area.center)
    reached = np.zeros_like(grid)
    reached[s] = grid[s]
    while not reached[t]:
        grown = reached.copy()
        grown[1:, :] |= reached[:-1, :]
        grown[:-1, :] |= reached[1:, :]
        grown[:, 1:] |= reached[:, :-1]
        grown[:, :-1] |= reached[:, 1:]
        grown &= grid
        if np.array_equal(grown, reached):
            return [Problem(("threats",),
                            "leave no way from start_area to target_area inside "
                            "geofence.polygon; widen the geofence or move the threats")]
        reached = grown
    return []


def check_mission(spec: MissionSpec,
                  slots_of: Callable[[Point2, float, float], tuple[Point2, ...]]
                  ) -> list[Problem]:
    """Every cross-field problem of a structurally valid mission (empty when it is sound).

    ``slots_of(center, radius_m, spacing_m)`` lays out the target slots (planners.fleet).
    """
    problems = _duplicates([t.name for t in spec.threats], "threats", "threat")
    if spec.channels is not None:
        problems += _duplicates([c.name for c in spec.channels], "channels", "channel")
    geofence = _check_geofence(spec)
    problems += geofence
    if any(p.loc[:2] == ("geofence", "polygon") for p in geofence):
        return problems
    areas = _check_areas(spec)
    problems += areas + _check_fleet(spec, slots_of)
    if spec.channels is None:
        if not generate_channels(spec):
            problems.append(Problem(("channels",),
                                    "none can be generated: every side of every threat is "
                                    "blocked by the geofence or another threat; give channels"))
    else:
        for i, ch in enumerate(spec.channels):
            problems += _check_channel(spec, i, ch)
    if not areas:
        problems += _check_passage(spec)
    return problems
