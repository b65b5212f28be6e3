"""Shortest paths among circular threats: the tangent (reduced visibility) graph, exactly.

Among all curves between two points that keep out of a set of open discs, the shortest is made
of straight segments tangent to the discs and arcs along them (Lozano-Perez and Wesley's
visibility graph, with circles instead of polygons). The graph's nodes are the tangent points of
the query points and of every pair of circles; its edges are the free tangent segments and the
arcs between neighbouring tangent points of one circle; Dijkstra finds the shortest.

:func:`shortest_through_gate` adds the channel constraint of eq. (9): the path must cross the
gate segment. Its length is the minimum over the crossing point g of the shortest path from the
start to g and from g to the target. Dijkstra runs twice, from the start and from the target;
each g then costs only its own tangents (the distance to a tangent point of g is the best arc
from a node already reached on that circle), so a coarse scan of the gate and a golden-section
refinement cost about a millisecond. For one threat and a gate beside it this is the
tangent-arc-tangent path of :mod:`planners.shortest` (the benchmark's L*).

Pure: numpy and :mod:`heapq`.
"""

from __future__ import annotations

import functools
import heapq
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from planners.geometry import FloatArray

__all__ = ["Arc", "Circles", "Piece", "Route", "shortest_path", "shortest_through_gate"]

_TWO_PI = 2.0 * math.pi
_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0


@dataclass(frozen=True, eq=False)
class Circles:
    """Keep-out discs: ``centers`` (n, 2) [m], ``radii`` (n,) [m]."""

    centers: FloatArray
    radii: FloatArray
    _list: list[tuple[float, float, float]] = field(init=False, repr=False, compare=False)

    @classmethod
    def of(cls, centers: Sequence[Sequence[float]], radii: Sequence[float]) -> Circles:
        return cls(np.asarray(centers, dtype=np.float64).reshape(-1, 2),
                   np.asarray(radii, dtype=np.float64).reshape(-1))

    def __len__(self) -> int:
        return len(self.radii)

    def key(self) -> tuple[float, ...]:
        return (*self.centers.ravel().tolist(), *self.radii.tolist())

    def __post_init__(self) -> None:
        # plain floats: a handful of circles is cheaper in Python than through numpy calls
        object.__setattr__(self, "_list", [(float(x), float(y), float(r)) for (x, y), r
                                           in zip(self.centers, self.radii, strict=True)])

    def inside(self, p: FloatArray) -> bool:
        """Whether ``p`` lies inside any disc (its boundary is outside)."""
        px, py = float(p[0]), float(p[1])
        return any(math.hypot(px - x, py - y) < r * (1.0 - 1e-9) for x, y, r in self._list)

    def segment_free(self, a: FloatArray, b: FloatArray, skip: tuple[int, ...] = ()) -> bool:
        """Whether segment a-b keeps out of every open disc but ``skip`` (touching is allowed)."""
        ax, ay, bx, by = float(a[0]), float(a[1]), float(b[0]), float(b[1])
        dx, dy = bx - ax, by - ay
        denom = dx * dx + dy * dy
        for k, (x, y, r) in enumerate(self._list):
            if k in skip:
                continue
            s = ((x - ax) * dx + (y - ay) * dy) / denom if denom > 0.0 else 0.0
            s = 0.0 if s < 0.0 else (1.0 if s > 1.0 else s)
            if math.hypot(x - ax - s * dx, y - ay - s * dy) < r * (1.0 - 1e-9) - 1e-6:
                return False
        return True


@dataclass(frozen=True)
class Arc:
    """An arc along circle ``index``: from angle ``start_rad`` turning by ``sweep_rad``
    (positive counter-clockwise)."""

    index: int
    center: tuple[float, float]
    radius_m: float
    start_rad: float
    sweep_rad: float

    @property
    def length_m(self) -> float:
        return abs(self.sweep_rad) * self.radius_m


Piece = tuple[float, float] | Arc


@dataclass(frozen=True)
class Route:
    """A shortest path: its length and its pieces in order, points and arcs (a point at
    either end of every arc)."""

    length_m: float
    pieces: tuple[Piece, ...]

    def polyline(self, arc_step_rad: float = math.radians(2.0)) -> FloatArray:
        """The route as a dense polyline ``(k, 2)`` (arcs sampled every ``arc_step_rad``)."""
        out: list[tuple[float, float]] = []
        for piece in self.pieces:
            if isinstance(piece, Arc):
                n = max(2, math.ceil(abs(piece.sweep_rad) / arc_step_rad) + 1)
                ang = piece.start_rad + np.linspace(0.0, piece.sweep_rad, n)
                cx, cy = piece.center
                out += [(cx + piece.radius_m * math.cos(a), cy + piece.radius_m * math.sin(a))
                        for a in ang[1:-1]]
            elif not out or out[-1] != piece:
                out.append(piece)
        return np.array(out, dtype=np.float64)


def _on(c: FloatArray, r: float, ang: float) -> FloatArray:
    return np.array([c[0] + r * math.cos(ang), c[1] + r * math.sin(ang)])


def _point_tangents(p: FloatArray, c: FloatArray, r: float) -> list[float]:
    """Angles (about the centre) of the tangent points from ``p`` to the circle."""
    d = math.hypot(float(p[0] - c[0]), float(p[1] - c[1]))
    if d < r * (1.0 - 1e-9):
        return []
    phi = math.atan2(float(p[1] - c[1]), float(p[0] - c[0]))
    if d <= r:
        return [phi]
    beta = math.acos(min(1.0, r / d))
    return [phi + beta, phi - beta]


def _bitangents(c1: FloatArray, r1: float, c2: FloatArray, r2: float
                ) -> list[tuple[float, float]]:
    """(angle on circle 1, angle on circle 2) of the tangent points of their common tangents."""
    d = math.hypot(float(c2[0] - c1[0]), float(c2[1] - c1[1]))
    phi = math.atan2(float(c2[1] - c1[1]), float(c2[0] - c1[0]))
    out = []
    if d > abs(r1 - r2):  # outer tangents
        a = math.acos((r1 - r2) / d)
        out += [(phi + a, phi + a), (phi - a, phi - a)]
    if d > r1 + r2:  # inner tangents
        a = math.acos((r1 + r2) / d)
        out += [(phi + a, phi + a + math.pi), (phi - a, phi - a + math.pi)]
    return out


def _sweep(a_from: float, a_to: float, ccw: bool) -> float:
    """The signed turn from ``a_from`` to ``a_to`` going counter-clockwise (or clockwise)."""
    return (a_to - a_from) % _TWO_PI if ccw else -((a_from - a_to) % _TWO_PI)


class _Tangents:
    """The tangent graph of a set of circles plus fixed query points (the start, the target);
    Dijkstra from each query point; then any further point's distance in closed form."""

    def __init__(self, circles: Circles, points: Sequence[FloatArray]) -> None:
        self.c = circles
        gap = np.hypot(*(circles.centers[:, None, :] - circles.centers[None, :, :]).transpose(
            2, 0, 1)) - circles.radii[:, None] - circles.radii[None, :]
        np.fill_diagonal(gap, math.inf)
        self.overlapping = frozenset(int(i) for i in np.nonzero((gap < 0).any(axis=1))[0])
        """Circles that overlap another: only their arcs can run through another circle."""
        self.nodes: list[tuple[int, float]] = []
        """(circle, angle) of every node; the query points are circle -1 - their index."""
        self.adj: list[list[tuple[int, float]]] = []
        for qn in range(len(points)):
            self._node(-1 - qn, 0.0)
        self.points = [np.asarray(p, dtype=np.float64) for p in points]
        cs, rs = circles.centers, circles.radii
        for i in range(len(circles)):
            for j in range(i + 1, len(circles)):
                for a1, a2 in _bitangents(cs[i], float(rs[i]), cs[j], float(rs[j])):
                    p, q = _on(cs[i], float(rs[i]), a1), _on(cs[j], float(rs[j]), a2)
                    if circles.segment_free(p, q, skip=(i, j)) and self._clear_of_own(p, q, i, j):
                        self._link(self._node(i, a1), self._node(j, a2),
                                   float(math.hypot(*(q - p))))
        for qi, p in enumerate(self.points):
            for i in range(len(circles)):
                for ang in _point_tangents(p, cs[i], float(rs[i])):
                    t = _on(cs[i], float(rs[i]), ang)
                    if circles.segment_free(p, t, skip=(i,)):
                        self._link(qi, self._node(i, ang), float(math.hypot(*(t - p))))
        for qi in range(len(self.points)):
            for qj in range(qi + 1, len(self.points)):
                if circles.segment_free(self.points[qi], self.points[qj]):
                    self._link(qi, qj, float(math.hypot(*(self.points[qj] - self.points[qi]))))
        self.on_circle: dict[int, list[int]] = {}
        for n, (i, _) in enumerate(self.nodes):
            if i >= 0:
                self.on_circle.setdefault(i, []).append(n)
        for i, ns in self.on_circle.items():
            ns.sort(key=lambda n: self.nodes[n][1])
            r = float(rs[i])
            for k, n in enumerate(ns):
                m = ns[(k + 1) % len(ns)]
                if m != n:
                    sweep = (self.nodes[m][1] - self.nodes[n][1]) % _TWO_PI
                    if self._arc_free(i, self.nodes[n][1], sweep):
                        self._link(n, m, r * sweep)
        self.dist: list[list[float]] = []
        self.prev: list[list[int]] = []
        for qi in range(len(self.points)):
            d, pv = self._dijkstra(qi)
            self.dist.append(d)
            self.prev.append(pv)
        self._dist_np = [np.array(d) for d in self.dist]
        self._nodes_np = {i: np.array(ns) for i, ns in self.on_circle.items()}
        self._angles_np = {i: np.array([self.nodes[n][1] for n in ns])
                           for i, ns in self.on_circle.items()}

    def _node(self, i: int, ang: float) -> int:
        self.nodes.append((i, ang % _TWO_PI))
        self.adj.append([])
        return len(self.nodes) - 1

    def _link(self, u: int, v: int, w: float) -> None:
        self.adj[u].append((v, w))
        self.adj[v].append((u, w))

    def _clear_of_own(self, p: FloatArray, q: FloatArray, i: int, j: int) -> bool:
        mid = 0.5 * (p + q)
        return all(math.hypot(*(mid - self.c.centers[k])) >= self.c.radii[k] * (1.0 - 1e-9)
                   for k in (i, j))

    def _arc_free(self, i: int, a0: float, sweep: float) -> bool:
        """Whether the arc of circle i from ``a0`` by ``sweep`` stays out of the others."""
        if i not in self.overlapping or abs(sweep) < 1e-12:
            return True
        others = [k for k in range(len(self.c)) if k != i]
        rest = Circles(self.c.centers[others], self.c.radii[others])
        n = max(2, math.ceil(abs(sweep) / math.radians(5.0)))
        return not any(rest.inside(_on(self.c.centers[i], float(self.c.radii[i]),
                                       a0 + sweep * (s + 0.5) / n)) for s in range(n))

    def _dijkstra(self, src: int) -> tuple[list[float], list[int]]:
        dist = [math.inf] * len(self.nodes)
        prev = [-1] * len(self.nodes)
        dist[src] = 0.0
        heap = [(0.0, src)]
        while heap:
            d, u = heapq.heappop(heap)
            if d > dist[u]:
                continue
            for v, w in self.adj[u]:
                nd = d + w
                if nd < dist[v] - 1e-12:
                    dist[v], prev[v] = nd, u
                    heapq.heappush(heap, (nd, v))
        return dist, prev

    def to_point(self, src: int, g: FloatArray, pieces: bool = True
                 ) -> tuple[float, list[Piece]]:
        """The shortest distance from query point ``src`` to any point ``g`` and (with
        ``pieces``) that path's pieces without ``g`` itself; inf if none."""
        c = self.c
        if c.inside(g):
            return math.inf, []
        best = math.inf
        how: tuple[int, int, float, float, FloatArray] | None = None
        """(via node, circle or -1, arc start, sweep, tangent point) of the best so far."""
        for qj in range(len(self.points)):
            if self.dist[src][qj] < math.inf and c.segment_free(self.points[qj], g):
                d = self.dist[src][qj] + float(math.hypot(*(g - self.points[qj])))
                if d < best:
                    best, how = d, (qj, -1, 0.0, 0.0, g)
        dist = self._dist_np[src]
        for i, ns in self.on_circle.items():
            r = float(c.radii[i])
            angles, reach = self._angles_np[i], dist[self._nodes_np[i]]
            for ang in _point_tangents(g, c.centers[i], r):
                t = _on(c.centers[i], r, ang)
                if not c.segment_free(t, g, skip=(i,)):
                    continue
                leg = float(math.hypot(*(g - t)))
                ccw = (ang - angles) % _TWO_PI
                cw = (angles - ang) % _TWO_PI
                for sweeps, sign in ((ccw, 1.0), (cw, -1.0)):
                    total = reach + r * sweeps + leg
                    for k in np.argsort(total):
                        if total[k] >= best:
                            break
                        sweep = sign * float(sweeps[k])
                        if self._arc_free(i, float(angles[k]), sweep):
                            best = float(total[k])
                            how = (ns[int(k)], i, float(angles[k]), sweep, t)
                            break
        if how is None or not pieces:
            return best, []
        n, i, a_n, sweep, t = how
        if i < 0:
            return best, self._chain(src, n)
        cx, cy = (float(x) for x in c.centers[i])
        return best, [*self._chain(src, n), Arc(i, (cx, cy), float(c.radii[i]), a_n, sweep),
                      (float(t[0]), float(t[1]))]

    def _point(self, n: int) -> tuple[float, float]:
        i, ang = self.nodes[n]
        p = self.points[-1 - i] if i < 0 else _on(self.c.centers[i], float(self.c.radii[i]), ang)
        return (float(p[0]), float(p[1]))

    def _chain(self, src: int, n: int) -> list[Piece]:
        """The pieces from query point ``src`` to node ``n`` (both ends as points)."""
        seq = [n]
        while seq[-1] != src:
            seq.append(self.prev[src][seq[-1]])
        seq.reverse()
        out: list[Piece] = [self._point(seq[0])]
        for u, v in itertools.pairwise(seq):
            (iu, au), (iv, av) = self.nodes[u], self.nodes[v]
            if iu >= 0 and iu == iv:
                ccw, cw = (av - au) % _TWO_PI, (au - av) % _TWO_PI
                sweep = ccw if ccw <= cw else -cw
                cx, cy = (float(x) for x in self.c.centers[iu])
                out.append(Arc(iu, (cx, cy), float(self.c.radii[iu]), au, sweep))
            out.append(self._point(v))
        return out


@functools.lru_cache(maxsize=256)
def _tangents(key: tuple[float, ...], points: tuple[tuple[float, float], ...]) -> _Tangents:
    n = len(key) // 3
    circles = Circles(np.array(key[: 2 * n], dtype=np.float64).reshape(-1, 2),
                      np.array(key[2 * n:], dtype=np.float64))
    return _Tangents(circles, [np.array(p) for p in points])


def _reversed(pieces: Sequence[Piece]) -> list[Piece]:
    out: list[Piece] = []
    for piece in reversed(pieces):
        if isinstance(piece, Arc):
            out.append(Arc(piece.index, piece.center, piece.radius_m,
                           piece.start_rad + piece.sweep_rad, -piece.sweep_rad))
        else:
            out.append(piece)
    return out


def shortest_path(a: Sequence[float], b: Sequence[float], circles: Circles) -> Route | None:
    """The shortest path from ``a`` to ``b`` outside every disc; None if an end is inside one."""
    pa = (float(a[0]), float(a[1]))
    graph = _tangents(circles.key(), (pa,))
    d, pieces = graph.to_point(0, np.array([float(b[0]), float(b[1])]))
    if not math.isfinite(d):
        return None
    return Route(d, (*pieces, (float(b[0]), float(b[1]))))


def shortest_through_gate(start: Sequence[float], target: Sequence[float],
                          gate: Sequence[Sequence[float]], circles: Circles,
                          samples: int = 9, tol_m: float = 0.5) -> Route | None:
    """The shortest path from ``start`` to ``target`` that crosses segment ``gate`` and keeps
    out of every disc; None when no crossing point is reachable."""
    s = (float(start[0]), float(start[1]))
    t = (float(target[0]), float(target[1]))
    graph = _tangents(circles.key(), (s, t))
    g0, g1 = (np.asarray(p, dtype=np.float64) for p in gate)
    span = float(math.hypot(*(g1 - g0)))
    memo: dict[float, float] = {}

    def cost(x: float) -> float:
        if x not in memo:
            g = g0 + x * (g1 - g0)
            memo[x] = (graph.to_point(0, g, pieces=False)[0]
                       + graph.to_point(1, g, pieces=False)[0])
        return memo[x]

    xs = np.linspace(0.0, 1.0, samples)
    vals = [cost(float(x)) for x in xs]
    k = int(np.argmin(vals))
    if not math.isfinite(vals[k]):
        return None
    lo, hi = float(xs[max(k - 1, 0)]), float(xs[min(k + 1, samples - 1)])
    a, b = hi - _GOLDEN * (hi - lo), lo + _GOLDEN * (hi - lo)
    while (hi - lo) * span > tol_m:
        if cost(a) <= cost(b):
            hi, b = b, a
            a = hi - _GOLDEN * (hi - lo)
        else:
            lo, a = a, b
            b = lo + _GOLDEN * (hi - lo)
    x = min(memo, key=memo.__getitem__)
    g = g0 + x * (g1 - g0)
    d1, first = graph.to_point(0, g)
    d2, second = graph.to_point(1, g)
    gp = (float(g[0]), float(g[1]))
    return Route(d1 + d2, (*first, gp, *_reversed(second)))
