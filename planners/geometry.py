"""Vectorised plane and space-time geometry for the planners.

Every function takes batches: a polyline batch is an ``(..., k, 2)`` array of vertices [m] and the
result keeps the leading ``...`` axes, so that a whole particle swarm ``(n_particles, k, 2)`` is
evaluated in one call. No Python loops over particles.

The minimum distance between two time-parameterised trajectories is exact: both trajectories are
piecewise linear in time, so on every interval between the merged breakpoints their difference
moves linearly and its squared norm is a quadratic in t, minimised in closed form.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "FloatArray",
    "TimedPolylines",
    "gate_miss_distance",
    "min_distance_timed",
    "min_distance_timed_batch",
    "point_in_polygon",
    "point_segment_distance",
    "polygon_outside_distance",
    "polyline_crosses_segment",
    "polyline_inside_polygon",
    "polyline_lengths",
    "polyline_times",
    "polylines_distance",
    "segment_circle_distance",
    "segment_segment_distance",
    "segments_intersect",
    "stack_timed",
    "threat_penetration",
]

FloatArray = NDArray[np.float64]

_EPS = 1e-12


def _arr(x: ArrayLike) -> FloatArray:
    return np.asarray(x, dtype=np.float64)


def _cross(ax: FloatArray, ay: FloatArray, bx: FloatArray, by: FloatArray) -> FloatArray:
    return ax * by - ay * bx


def point_segment_distance(p: ArrayLike, a: ArrayLike, b: ArrayLike) -> FloatArray:
    """Distance [m] from points ``p`` to segments ``a``-``b``; all ``(..., d)``, broadcast."""
    p_, a_, b_ = _arr(p), _arr(a), _arr(b)
    ab = b_ - a_
    denom = np.sum(ab * ab, axis=-1)
    dot = np.sum((p_ - a_) * ab, axis=-1)
    s = np.clip(np.divide(dot, denom, out=np.zeros(np.shape(dot)), where=denom > 0.0), 0.0, 1.0)
    closest = a_ + s[..., None] * ab
    return np.asarray(np.linalg.norm(p_ - closest, axis=-1), dtype=np.float64)


def segment_circle_distance(a: ArrayLike, b: ArrayLike, center: ArrayLike) -> FloatArray:
    """Distance [m] from a circle's centre to each segment ``a``-``b`` (``(..., 2)``)."""
    return point_segment_distance(center, a, b)


def threat_penetration(
    paths: ArrayLike, centers: ArrayLike, radii_m: ArrayLike
) -> FloatArray:
    """How deep each segment of each polyline reaches into each circle [m], 0 when clear.

    Args:
        paths: ``(..., k, 2)`` polylines [m].
        centers: ``(t, 2)`` circle centres [m].
        radii_m: ``(t,)`` radii [m].

    Returns:
        ``(..., k-1, t)`` penetration depths ``max(0, r - dist(segment, centre))`` [m].
    """
    p = _arr(paths)
    c = _arr(centers)
    r = _arr(radii_m)
    a = p[..., :-1, None, :]
    b = p[..., 1:, None, :]
    d = point_segment_distance(c, a, b)
    return np.maximum(r - d, 0.0)


def polyline_lengths(paths: ArrayLike) -> FloatArray:
    """Length [m] of each polyline in an ``(..., k, d)`` batch."""
    p = _arr(paths)
    return np.asarray(np.linalg.norm(np.diff(p, axis=-2), axis=-1).sum(axis=-1))


def polyline_times(paths: ArrayLike, speed_m_s: float, depart_s: float) -> FloatArray:
    """Time [s] each vertex is reached, flying at ``speed_m_s`` from ``depart_s``: ``(..., k)``."""
    p = _arr(paths)
    seg = np.linalg.norm(np.diff(p, axis=-2), axis=-1)
    zero = np.zeros((*seg.shape[:-1], 1))
    elapsed = np.concatenate((zero, np.cumsum(seg, axis=-1)), axis=-1) / speed_m_s
    return np.asarray(depart_s + elapsed)


def segments_intersect(
    a0: ArrayLike, a1: ArrayLike, b0: ArrayLike, b1: ArrayLike
) -> NDArray[np.bool_]:
    """Whether closed segments ``a0``-``a1`` and ``b0``-``b1`` (``(..., 2)``) share a point."""
    a0_, a1_, b0_, b1_ = _arr(a0), _arr(a1), _arr(b0), _arr(b1)
    ax, ay = (a1_ - a0_)[..., 0], (a1_ - a0_)[..., 1]
    bx, by = (b1_ - b0_)[..., 0], (b1_ - b0_)[..., 1]
    d1 = _cross(ax, ay, b0_[..., 0] - a0_[..., 0], b0_[..., 1] - a0_[..., 1])
    d2 = _cross(ax, ay, b1_[..., 0] - a0_[..., 0], b1_[..., 1] - a0_[..., 1])
    d3 = _cross(bx, by, a0_[..., 0] - b0_[..., 0], a0_[..., 1] - b0_[..., 1])
    d4 = _cross(bx, by, a1_[..., 0] - b0_[..., 0], a1_[..., 1] - b0_[..., 1])
    proper = (d1 * d2 <= 0.0) & (d3 * d4 <= 0.0)
    # Collinear segments: the cross products are all zero; check that the projections overlap.
    collinear = (np.abs(d1) < _EPS) & (np.abs(d2) < _EPS)
    touch = _endpoint_distance(a0_, a1_, b0_, b1_) <= 1e-9
    return np.asarray(np.where(collinear, touch, proper))


def _endpoint_distance(a0: FloatArray, a1: FloatArray, b0: FloatArray, b1: FloatArray
                       ) -> FloatArray:
    """Smallest endpoint-to-other-segment distance: the segment distance when they don't cross."""
    return np.minimum(
        np.minimum(point_segment_distance(a0, b0, b1), point_segment_distance(a1, b0, b1)),
        np.minimum(point_segment_distance(b0, a0, a1), point_segment_distance(b1, a0, a1)),
    )


def segment_segment_distance(
    a0: ArrayLike, a1: ArrayLike, b0: ArrayLike, b1: ArrayLike
) -> FloatArray:
    """Shortest distance [m] between 2-D segments ``a0``-``a1`` and ``b0``-``b1``; 0 if crossing."""
    a0_, a1_, b0_, b1_ = _arr(a0), _arr(a1), _arr(b0), _arr(b1)
    d = _endpoint_distance(a0_, a1_, b0_, b1_)
    return np.where(segments_intersect(a0_, a1_, b0_, b1_), 0.0, d)


def polylines_distance(a: ArrayLike, b: ArrayLike) -> float:
    """Smallest horizontal distance [m] between two polylines ``(k, 2+)`` and ``(l, 2+)``, in
    space only (when they are there does not count)."""
    p, q = _arr(a)[:, :2], _arr(b)[:, :2]
    if len(p) < 2 or len(q) < 2:
        p = p if len(p) >= 2 else np.vstack((p, p))
        q = q if len(q) >= 2 else np.vstack((q, q))
    d = segment_segment_distance(p[:-1, None], p[1:, None], q[None, :-1], q[None, 1:])
    return float(d.min())


def polyline_crosses_segment(paths: ArrayLike, gate: ArrayLike) -> NDArray[np.bool_]:
    """Whether each polyline of an ``(..., k, 2)`` batch crosses (or touches) the gate segment."""
    p = _arr(paths)
    g = _arr(gate)
    hits = segments_intersect(p[..., :-1, :], p[..., 1:, :], g[0], g[1])
    return np.asarray(hits.any(axis=-1))


def gate_miss_distance(paths: ArrayLike, gate: ArrayLike) -> FloatArray:
    """By how much [m] each polyline misses the gate: 0 when it crosses it (graded eq. (9))."""
    p = _arr(paths)
    g = _arr(gate)
    d = segment_segment_distance(p[..., :-1, :], p[..., 1:, :], g[0], g[1])
    return np.asarray(d.min(axis=-1))


def point_in_polygon(points: ArrayLike, polygon: ArrayLike) -> NDArray[np.bool_]:
    """Even-odd rule: whether each point ``(..., 2)`` lies inside the polygon ``(v, 2)``."""
    p = _arr(points)[..., None, :]
    v0 = _arr(polygon)
    v1 = np.roll(v0, -1, axis=0)
    px, py = p[..., 0], p[..., 1]
    straddles = (v0[:, 1] > py) != (v1[:, 1] > py)
    dy = np.where(np.abs(v1[:, 1] - v0[:, 1]) < _EPS, _EPS, v1[:, 1] - v0[:, 1])
    x_at = v0[:, 0] + (py - v0[:, 1]) * (v1[:, 0] - v0[:, 0]) / dy
    crossings = straddles & (px < x_at)
    return np.asarray(np.count_nonzero(crossings, axis=-1) % 2 == 1)


def polygon_outside_distance(points: ArrayLike, polygon: ArrayLike) -> FloatArray:
    """How far [m] each point ``(..., 2)`` lies outside the polygon; 0 inside."""
    p = _arr(points)
    v0 = _arr(polygon)
    v1 = np.roll(v0, -1, axis=0)
    d = point_segment_distance(p[..., None, :], v0, v1).min(axis=-1)
    return np.where(point_in_polygon(p, v0), 0.0, d)


def polyline_inside_polygon(paths: ArrayLike, polygon: ArrayLike) -> NDArray[np.bool_]:
    """Whether each polyline ``(..., k, 2)`` lies wholly inside the polygon (vertices and edges)."""
    p = _arr(paths)
    v0 = _arr(polygon)
    v1 = np.roll(v0, -1, axis=0)
    inside = point_in_polygon(p, v0).all(axis=-1)
    a = p[..., :-1, None, :]
    b = p[..., 1:, None, :]
    # A segment whose two ends are inside leaves the polygon only by crossing an edge properly;
    # touching the boundary counts as inside.
    ax, ay = (b - a)[..., 0], (b - a)[..., 1]
    ex, ey = (v1 - v0)[:, 0], (v1 - v0)[:, 1]
    d1 = _cross(ax, ay, v0[:, 0] - a[..., 0], v0[:, 1] - a[..., 1])
    d2 = _cross(ax, ay, v1[:, 0] - a[..., 0], v1[:, 1] - a[..., 1])
    d3 = _cross(ex, ey, a[..., 0] - v0[:, 0], a[..., 1] - v0[:, 1])
    d4 = _cross(ex, ey, b[..., 0] - v0[:, 0], b[..., 1] - v0[:, 1])
    proper = (d1 * d2 < 0.0) & (d3 * d4 < 0.0)
    return np.asarray(inside & ~proper.any(axis=(-1, -2)))


def min_distance_timed(
    wp_a: ArrayLike,
    times_a: ArrayLike,
    wp_b: ArrayLike,
    times_b: ArrayLike,
    until_s: float = math.inf,
) -> tuple[float, float]:
    """Exact minimum distance [m] between two timed polylines up to ``until_s``, and when [s].

    Each UAV is at its first waypoint until ``times[0]``, moves linearly between waypoints, and
    holds at its last waypoint after ``times[-1]``. On each interval of the merged breakpoints the
    relative position is ``d(t) = d0 + (d1 - d0) s`` with s in [0, 1]; ``|d|^2`` is minimised in
    closed form at ``s* = clip(-d0.(d1-d0) / |d1-d0|^2, 0, 1)``. A finite ``until_s`` (one of
    them stops existing then) is one more breakpoint, and the intervals after it are dropped.

    Args:
        wp_a: ``(k, d)`` waypoints [m] of the first trajectory.
        times_a: ``(k,)`` non-decreasing waypoint times [s].
        wp_b: ``(l, d)`` waypoints of the second.
        times_b: ``(l,)`` waypoint times [s].
        until_s: the last instant that counts [s] (inf: all time).
    """
    pa, ta = _arr(wp_a), _arr(times_a)
    pb, tb = _arr(wp_b), _arr(times_b)
    hi = min(max(ta[-1], tb[-1]), until_s)
    lo = min(ta[0], tb[0], hi)
    grid = np.unique(np.concatenate((ta, tb, [lo, hi])))
    grid = grid[(grid >= lo) & (grid <= hi)]
    pos_a = _interp_path(pa, ta, grid)
    pos_b = _interp_path(pb, tb, grid)
    rel = pos_a - pos_b
    if grid.size == 1:
        return float(np.linalg.norm(rel[0])), float(grid[0])
    d0 = rel[:-1]
    dd = rel[1:] - d0
    denom = np.sum(dd * dd, axis=-1)
    s = np.where(denom > _EPS, -np.sum(d0 * dd, axis=-1) / np.maximum(denom, _EPS), 0.0)
    s = np.clip(s, 0.0, 1.0)
    dist = np.linalg.norm(d0 + s[:, None] * dd, axis=-1)
    i = int(np.argmin(dist))
    t = grid[i] + s[i] * (grid[i + 1] - grid[i])
    return float(dist[i]), float(t)


def _interp_path(wp: FloatArray, ts: FloatArray, t: FloatArray) -> FloatArray:
    """Positions ``(len(t), d)`` of a timed polyline, holding at both ends."""
    idx = np.clip(np.searchsorted(ts, t, side="right") - 1, 0, len(ts) - 1)
    nxt = np.minimum(idx + 1, len(ts) - 1)
    span = ts[nxt] - ts[idx]
    frac = np.where(span > _EPS, (t - ts[idx]) / np.where(span > _EPS, span, 1.0), 0.0)
    frac = np.clip(frac, 0.0, 1.0)
    return np.asarray(wp[idx] + frac[:, None] * (wp[nxt] - wp[idx]))


@dataclass(frozen=True, eq=False)
class TimedPolylines:
    """Several timed polylines padded to one length and stacked, for batch queries."""

    waypoints: FloatArray
    """(m, l, d) waypoints [m]; shorter polylines repeat their last waypoint."""
    times_s: FloatArray
    """(m, l) non-decreasing waypoint times [s]; padding repeats the last time."""
    until_s: FloatArray = field(default_factory=lambda: np.zeros(0))
    """(m,) last instant each one exists [s] (inf: always); empty means all inf."""

    def __post_init__(self) -> None:
        if self.until_s.shape != (self.count,):
            if self.until_s.size:
                raise ValueError(f"until_s must have shape ({self.count},), "
                                 f"got {self.until_s.shape}")
            object.__setattr__(self, "until_s", np.full(self.count, np.inf))

    @property
    def count(self) -> int:
        """How many polylines are stacked."""
        return int(self.times_s.shape[0])

    @property
    def limited(self) -> bool:
        """Whether any of them exists only up to a finite time."""
        return bool(np.isfinite(self.until_s).any())

    def select(self, keep: NDArray[np.bool_] | NDArray[np.intp]) -> TimedPolylines:
        """The stacked polylines chosen by a boolean mask or index array."""
        return TimedPolylines(self.waypoints[keep], self.times_s[keep], self.until_s[keep])


def stack_timed(
    polylines: Sequence[tuple[ArrayLike, ArrayLike]],
    dims: int = 3,
    until_s: Sequence[float] | None = None,
) -> TimedPolylines:
    """Stack ``(waypoints (l, d), times (l,))`` pairs into one :class:`TimedPolylines`.

    ``until_s`` gives each one's last instant [s] (None: all exist for all time).
    """
    if not polylines:
        return TimedPolylines(np.zeros((0, 2, dims)), np.zeros((0, 2)), np.zeros(0))
    length = max(len(_arr(t)) for _, t in polylines)
    wps, tss = [], []
    for w, t in polylines:
        w_, t_ = _arr(w), _arr(t)
        pad = length - len(t_)
        wps.append(np.concatenate((w_, np.repeat(w_[-1:], pad, axis=0)), axis=0))
        tss.append(np.concatenate((t_, np.repeat(t_[-1:], pad))))
    until = (np.full(len(polylines), np.inf) if until_s is None
             else np.array(until_s, dtype=np.float64))
    if until.shape != (len(polylines),) or np.isnan(until).any():
        raise ValueError(f"until_s needs one time per polyline, got {until_s!r}")
    return TimedPolylines(np.stack(wps), np.stack(tss), until)


def _segment_features(p: FloatArray, t: FloatArray) -> FloatArray:
    """Per vertex: (start point, velocity, start time, duration) of the segment leaving it.

    ``p (..., k, d)``, ``t (..., k)`` -> ``(..., k, 2 d + 2)``; the last vertex gets the final
    hold (zero velocity, zero duration).
    """
    dt = np.diff(t, axis=-1, append=t[..., -1:])
    v = np.diff(p, axis=-2, append=p[..., -1:, :]) / np.maximum(dt, _EPS)[..., None]
    return np.concatenate((p, v, t[..., None], dt[..., None]), axis=-1)


def _position(feat: FloatArray, grid: FloatArray, dims: int) -> FloatArray:
    """Position at ``grid`` times from gathered segment features (holding at both ends)."""
    tau = np.clip(grid - feat[..., 2 * dims], 0.0, feat[..., 2 * dims + 1])
    return feat[..., :dims] + feat[..., dims : 2 * dims] * tau[..., None]


def min_distance_timed_batch(
    paths: ArrayLike, times: ArrayLike, others: TimedPolylines
) -> FloatArray:
    """Exact minimum distance [m] of each timed polyline of a batch to each stacked polyline.

    For every (candidate, other) pair the two breakpoint sets are merged by one sort; between
    consecutive merged breakpoints both move linearly (or hold), so the squared distance is a
    quadratic minimised in closed form. Holds before the first and after the last waypoint are
    implied. ``O(n * m * (k + l))`` array work, no Python loops over particles or peers.

    A stacked polyline with a finite ``until_s`` adds that instant as one more breakpoint
    (belonging to neither side, so both keep their segment there), and the intervals after it
    are dropped: exact over the window, no extra work when every ``until_s`` is inf.

    Args:
        paths: ``(n, k, d)`` polylines [m].
        times: ``(n, k)`` vertex times [s].
        others: ``m`` stacked polylines in the same ``d`` dimensions.

    Returns:
        ``(n, m)`` minimum distances [m].
    """
    p = _arr(paths)
    t = _arr(times)
    n, k = t.shape
    m, kb = others.times_s.shape
    dims = p.shape[2]
    feat_a = _segment_features(p, t)  # (n, k, 2 d + 2)
    feat_b = _segment_features(others.waypoints, others.times_s)  # (m, kb, 2 d + 2)
    parts = [np.broadcast_to(t[:, None], (n, m, k)),
             np.broadcast_to(others.times_s[None], (n, m, kb))]
    limited = others.limited
    if limited:
        # Beyond every breakpoint both hold: an inf limit is the same as the latest breakpoint.
        latest = max(float(t.max(initial=-np.inf)), float(others.times_s.max(initial=-np.inf)))
        until = np.minimum(others.until_s, latest)
        parts.append(np.broadcast_to(until[None, :, None], (n, m, 1)))
    grid_all = np.concatenate(parts, axis=2)  # (n, m, k + kb [+ 1])
    order = np.argsort(grid_all, axis=2, kind="stable")
    grid = np.take_along_axis(grid_all, order, axis=2)
    from_a = order < k
    from_b = (order >= k) & (order < k + kb) if limited else ~from_a
    ia = np.clip(np.cumsum(from_a, axis=2) - 1, 0, k - 1)
    ib = np.clip(np.cumsum(from_b, axis=2) - 1, 0, kb - 1)
    ga = feat_a[np.arange(n)[:, None, None], ia]  # (n, m, g, 2 d + 2)
    gb = feat_b[np.arange(m)[None, :, None], ib]
    rel = _position(ga, grid, dims) - _position(gb, grid, dims)  # (n, m, g, d)
    d0 = rel[:, :, :-1]
    dd = rel[:, :, 1:] - d0
    denom = np.sum(dd * dd, axis=-1)
    s = np.clip(-np.sum(d0 * dd, axis=-1) / np.maximum(denom, _EPS), 0.0, 1.0)
    s = np.where(denom > _EPS, s, 0.0)
    diff = d0 + dd * s[..., None]
    seg_d = np.sqrt(np.sum(diff * diff, axis=-1))
    if limited:
        # The limit is itself a breakpoint: every interval ends at or before it, or after.
        seg_d = np.where(grid[:, :, 1:] <= until[None, :, None], seg_d, np.inf)
    dist = seg_d.min(axis=2)
    # The earliest breakpoint is never after the limit (the limit is one of them).
    first = np.sqrt(np.sum(rel[:, :, 0] ** 2, axis=-1))
    return np.asarray(np.minimum(dist, first))
