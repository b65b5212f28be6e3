"""Routes a multicopter flies at speed: the shortest path through a channel, made flyable, and
its lanes.

The shortest path past circular threats (:mod:`planners.visibility`) hugs the circles; a
multicopter cannot fly an arc, it flies waypoints, and PX4 slows down at every waypoint by how
much it turns there (``planners.flight_model.passing_speeds``). So each arc becomes the polygon
circumscribed about it whose edges are tangent to the circle and whose vertices turn by at most
``max_turn_deg``: it stays outside the keep-out circle everywhere (the edges touch it at their
midpoints), is longer than the arc by ``2 r (m tan(d/2) - theta/2)`` (0.1 % at 15 degrees), and
keeps PX4 near cruise speed (R 10 m, 15 degrees: 7.8 of 8 m/s).

A *lane* is the same route round the channel's threat inflated by ``j`` lane widths: parallel
to the first at ``j`` times the lane width, so UAVs that share a channel at the same time can
fly it side by side.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence

import numpy as np

from planners.geometry import FloatArray
from planners.scene import Channel, Point2, Scene
from planners.visibility import Arc, Circles, Piece, Route, shortest_through_gate

__all__ = ["clear_route_cache", "flyable_polyline", "lane_circles", "route_through"]


def flyable_polyline(route: Route, max_turn_deg: float = 15.0) -> FloatArray:
    """The route's waypoints ``(k, 2)``: its end points, the points where it bends off a
    circle (a gate point), and every arc as a circumscribed polygon (module docs)."""
    max_turn = math.radians(max_turn_deg)
    out: list[tuple[float, float]] = []
    pieces = _merged(route.pieces)
    for n, piece in enumerate(pieces):
        if isinstance(piece, Arc):
            m = max(1, math.ceil(abs(piece.sweep_rad) / max_turn - 1e-9))
            delta = piece.sweep_rad / m
            reach = piece.radius_m / math.cos(delta / 2.0)
            cx, cy = piece.center
            for i in range(m):
                a = piece.start_rad + (i + 0.5) * delta
                out.append((cx + reach * math.cos(a), cy + reach * math.sin(a)))
            continue
        # a point next to an arc is that arc's tangent point: on the polygon's first or last
        # edge, so it is no waypoint (unless it is an end of the route)
        beside_arc = (n > 0 and isinstance(pieces[n - 1], Arc)) or (
            n + 1 < len(pieces) and isinstance(pieces[n + 1], Arc))
        if (n in (0, len(pieces) - 1) or not beside_arc) and (
                not out or math.dist(out[-1], piece) > 1e-6):
            out.append(piece)
    return _drop_straight(np.array(out, dtype=np.float64))


def _merged(pieces: Sequence[Piece], near_m: float = 2.0) -> list[Piece]:
    """Arcs of one circle in one direction that meet at a point on it (the gate point, up to
    ``near_m`` off the circle) joined into one: the polygon then has no vertex there."""
    out: list[Piece] = []
    for piece in pieces:
        if isinstance(piece, Arc):
            k = len(out) - 1
            while k >= 0 and not isinstance(out[k], Arc):
                k -= 1
            prev = out[k] if k >= 0 else None
            if isinstance(prev, Arc) and prev.index == piece.index \
                    and (prev.sweep_rad > 0) == (piece.sweep_rad > 0) \
                    and all(abs(math.dist(p, prev.center) - prev.radius_m) <= near_m
                            for p in out[k + 1:] if not isinstance(p, Arc)):
                end = prev.start_rad + prev.sweep_rad
                gap = (piece.start_rad - end + math.pi) % (2 * math.pi) - math.pi
                out[k:] = [Arc(prev.index, prev.center, prev.radius_m, prev.start_rad,
                               prev.sweep_rad + gap + piece.sweep_rad)]
                continue
        out.append(piece)
    return out


def _drop_straight(p: FloatArray, tol_rad: float = 1e-6) -> FloatArray:
    """Without interior points where the route goes straight on."""
    if len(p) <= 2:
        return p
    keep = [0]
    for i in range(1, len(p) - 1):
        a, b = p[i] - p[keep[-1]], p[i + 1] - p[i]
        na, nb = float(np.hypot(*a)), float(np.hypot(*b))
        if na < 1e-6 or nb < 1e-6:
            continue
        cross = float(a[0] * b[1] - a[1] * b[0]) / (na * nb)
        if abs(cross) > tol_rad or float(a @ b) < 0.0:
            keep.append(i)
    keep.append(len(p) - 1)
    return p[keep]


def lane_circles(scene: Scene, channel: Channel | None, margin_m: float, lane: int,
                 lane_width_m: float) -> Circles:
    """The threats as keep-out circles (radius + ``margin_m``), the channel's own threat (the
    one nearest its gate) grown by ``lane`` lane widths."""
    centers = [t.center for t in scene.threats]
    radii = [t.radius_m + margin_m for t in scene.threats]
    if lane and channel is not None and scene.threats:
        gate = np.array(channel.gate, dtype=np.float64)
        near = min(range(len(scene.threats)), key=lambda k: float(np.min(
            np.hypot(*(gate - np.array(scene.threats[k].center)).T)) - scene.threats[k].radius_m))
        radii[near] += lane * lane_width_m
    return Circles.of(centers, radii)


@functools.lru_cache(maxsize=4096)
def _route(start: Point2, target: Point2, gate: tuple[Point2, Point2] | None,
           key: tuple[float, ...]) -> Route | None:
    n = len(key) // 3
    circles = Circles(np.array(key[: 2 * n]).reshape(-1, 2), np.array(key[2 * n:]))
    if gate is None:
        from planners.visibility import shortest_path

        return shortest_path(start, target, circles)
    # a gate whose inner part lies inside a grown circle: cross it beyond
    return shortest_through_gate(start, target, gate, circles)


def clear_route_cache() -> None:
    """Forget the memoised routes (benchmarks time a cold start)."""
    _route.cache_clear()


def route_through(start: Sequence[float], target: Sequence[float], channel: Channel | None,
                  circles: Circles) -> Route | None:
    """The shortest route from ``start`` through ``channel``'s gate to ``target`` outside
    ``circles`` (memoised: a hovering UAV replans the same route); None if there is none."""
    s = (round(float(start[0]), 6), round(float(start[1]), 6))
    t = (round(float(target[0]), 6), round(float(target[1]), 6))
    gate = None if channel is None else (
        (float(channel.gate[0][0]), float(channel.gate[0][1])),
        (float(channel.gate[1][0]), float(channel.gate[1][1])))
    return _route(s, t, gate, circles.key())
