"""The trajectory cost: path length plus graded penalties, vectorised over a whole swarm.

Decision variables are the ``K`` interior waypoints at cruise altitude, flattened to
``x = (e1, n1, ..., eK, nK)`` [m]; a row of ``X (n_particles, 2K)`` is one candidate path
``start -> w1 -> ... -> wK -> target``. For each row::

    cost = length + W * (gate_miss + threat_depth + fence_out + separation_short + sharp_turns)

all in metres: ``gate_miss`` is how far the path passes from its allocated gate (eq. (9) made
graded: 0 when it crosses), ``threat_depth`` the summed depth of every segment into every
(margin-inflated) threat circle, ``fence_out`` the summed distance of vertices outside the
geofence, ``separation_short`` the summed shortfall below ``d_s + margin`` of the space-time
minimum distance to each peer trajectory, ``sharp_turns`` the turns beyond what the vehicle
flies on time, as metres of swing (:mod:`planners.cornering`). The penalty grows with the size
of the violation, so the swarm is led towards legality instead of facing the paper's flat +1000
cliff.

Separation has two modes. ``exact_separation=True`` (the polish) uses the closed-form minimum
over time of :func:`planners.geometry.min_distance_timed_batch`. The swarm search uses
``exact_separation=False``: distances at a fixed time grid (every ``sample_dt_s``), the peers'
positions precomputed once, the candidates' found by one flat ``searchsorted``; it can miss a
closest approach by the distance flown between samples, which the exact polish and the exact
hard check afterwards catch. The exact form costs ~10x more per call with several peers.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from planners.cornering import turn_excess_m
from planners.flight_batch import waypoint_times
from planners.flight_model import FlightModel
from planners.geometry import (
    FloatArray,
    TimedPolylines,
    min_distance_timed_batch,
    polygon_outside_distance,
)

__all__ = ["CostModel"]


@dataclass(frozen=True, eq=False)
class CostModel:
    """One UAV's planning problem, precomputed as arrays; call it on ``(n, 2K)`` particles."""

    start: FloatArray
    """(2,) [m]."""
    target: FloatArray
    """(2,) [m]."""
    gate: FloatArray | None
    """(2, 2) allocated gate [m], or None when no channel constrains the path."""
    threat_centers: FloatArray
    """(t, 2) [m]."""
    threat_radii_m: FloatArray
    """(t,) keep-out radii including the planning margin [m]."""
    fence: FloatArray | None
    """(v, 2) geofence polygon [m]."""
    peers: TimedPolylines
    """The relevant peers' trajectories (3-D), stacked."""
    separation_m: float
    """d_s + margin [m]."""
    altitude_m: float
    speed_m_s: float
    depart_s: float
    weight: float
    """W: cost per metre of violation [m/m]."""
    corner_accel_m_s2: float = float("inf")
    """The vehicle's horizontal acceleration for the turn limit (inf: turns cost nothing)
    [m/s^2]."""
    start_velocity: FloatArray | None = None
    """(2,) horizontal velocity at the start [m/s]; None from a hover."""
    exact_separation: bool = True
    """Closed-form separation (True) or the sampled time grid (False)."""
    sample_dt_s: float = 2.0
    """Time step of the sampled separation [s]."""
    flight: FlightModel | None = None
    """The autopilot's flight model: candidates reach their points when PX4 would
    (``planners.flight_batch.waypoint_times``), the clock the exact check judges them on;
    None: constant ``speed_m_s``."""
    accept_radius_m: float = 2.0
    """Every item's acceptance radius, for the flight model [m]."""
    fence_planes: FloatArray | None = field(default=None, init=False, repr=False)
    """(v, 3) outward edge lines ``a x + b y - c`` of a convex fence, else None (derived)."""
    grid_s: FloatArray = field(default_factory=lambda: np.zeros(0), init=False, repr=False)
    """(G,) sample times of the sampled separation [s] (derived)."""
    peer_x: FloatArray = field(default_factory=lambda: np.zeros((0, 0)), init=False, repr=False)
    """(G, m) peers' east positions at ``grid_s`` [m] (derived)."""
    peer_y: FloatArray = field(default_factory=lambda: np.zeros((0, 0)), init=False, repr=False)
    """(G, m) peers' north positions at ``grid_s`` [m] (derived)."""
    peer_dz2: FloatArray = field(default_factory=lambda: np.zeros((0, 0)), init=False, repr=False)
    """(G, m) squared altitude difference to each peer at ``grid_s``; inf outside the peer's
    moving phase (its holds are handled exactly) [m^2] (derived)."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "fence_planes", _convex_planes(self.fence))
        if self.peers.count:
            direct = float(np.linalg.norm(self.target - self.start))
            end = min(float(self.peers.times_s.max()), float(self.peers.until_s.max()),
                      self.depart_s + 3.0 * direct / self.speed_m_s)
            grid = np.arange(self.depart_s, end + self.sample_dt_s, self.sample_dt_s)
            samples = np.empty((self.peers.count, grid.size, 3))
            for j in range(self.peers.count):
                for c in range(3):
                    samples[j, :, c] = np.interp(grid, self.peers.times_s[j],
                                                 self.peers.waypoints[j, :, c])
            object.__setattr__(self, "grid_s", grid)
            dz2 = (samples[..., 2] - self.altitude_m) ** 2
            object.__setattr__(self, "peer_x", samples[..., 0].T.copy())
            object.__setattr__(self, "peer_y", samples[..., 1].T.copy())
            dz2_t = dz2.T.copy()  # (G, m)
            # The grid covers only the peers' moving phase; their holds are exact (static).
            t_dep = self.peers.times_s[:, 0]
            t_arr = self.peers.times_s[:, -1]
            moving = (grid[:, None] > t_dep[None]) & (grid[:, None] < t_arr[None])
            moving &= grid[:, None] <= self.peers.until_s[None]  # a limited peer ends there
            dz2_t[~moving] = np.inf
            object.__setattr__(self, "peer_dz2", dz2_t)

    def paths(self, x: FloatArray) -> FloatArray:
        """``(n, K+2, 2)`` polylines for ``(n, 2K)`` decision rows."""
        n = x.shape[0]
        p = np.empty((n, x.shape[1] // 2 + 2, 2))
        p[:, 0] = self.start
        p[:, 1:-1] = x.reshape(n, -1, 2)
        p[:, -1] = self.target
        return p

    def evaluate(self, x: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Lengths ``(n,)`` [m] and violations ``(n, 5)`` [m]: gate miss, threat depth,
        fence outside, separation shortfall, sharp turns."""
        p = self.paths(x)
        n = p.shape[0]
        out = np.zeros((n, 5))
        a = p[:, :-1]
        d = p[:, 1:] - a  # (n, k+1, 2) segment vectors
        dd = np.einsum("nkc,nkc->nk", d, d)
        seg = np.sqrt(dd)
        if self.gate is not None:
            out[:, 0] = _gate_miss(p, self.gate)
        if self.threat_radii_m.size:
            # (n, k+1, t): distance from each threat centre to each segment.
            ax, ay = a[..., 0, None], a[..., 1, None]
            dx, dy = d[..., 0, None], d[..., 1, None]
            wx = self.threat_centers[:, 0] - ax
            wy = self.threat_centers[:, 1] - ay
            s = (wx * dx + wy * dy) / np.maximum(dd, 1e-12)[..., None]
            np.clip(s, 0.0, 1.0, out=s)
            ex, ey = wx - s * dx, wy - s * dy
            dist = np.sqrt(ex * ex + ey * ey)
            out[:, 1] = np.maximum(self.threat_radii_m - dist, 0.0).sum(axis=(1, 2))
        if self.fence_planes is not None:
            fp = self.fence_planes
            inner = p[:, 1:-1, None, :]
            signed = inner[..., 0] * fp[:, 0] + inner[..., 1] * fp[:, 1] - fp[:, 2]
            out[:, 2] = np.maximum(signed.max(axis=2), 0.0).sum(axis=1)
        elif self.fence is not None:
            out[:, 2] = polygon_outside_distance(p[:, 1:-1], self.fence).sum(axis=1)
        if self.peers.count and not self.exact_separation:
            dmin = np.minimum(self._sampled_distance(p, seg), self._hold_distance(a, d, dd, seg))
            out[:, 3] = np.maximum(self.separation_m - dmin, 0.0).sum(axis=1)
        elif self.peers.count:
            times = self._times(p, seg)
            p3 = np.empty((n, p.shape[1], 3))
            p3[..., :2] = p
            p3[..., 2] = self.altitude_m
            dmin = min_distance_timed_batch(p3, times, self.peers)
            out[:, 3] = np.maximum(self.separation_m - dmin, 0.0).sum(axis=1)
        if self.corner_accel_m_s2 < float("inf"):
            out[:, 4] = turn_excess_m(p, self.start_velocity, self.speed_m_s,
                                      self.corner_accel_m_s2)
        return seg.sum(axis=1), out

    def _times(self, p: FloatArray, seg: FloatArray) -> FloatArray:
        """``(n, k)`` when each candidate reaches each of its points [s]."""
        if self.flight is not None:
            return self.depart_s + waypoint_times(p, self.speed_m_s, self.accept_radius_m,
                                                  start_velocity=self.start_velocity,
                                                  model=self.flight)
        times = np.empty((p.shape[0], p.shape[1]))
        times[:, 0] = self.depart_s
        np.cumsum(seg / self.speed_m_s, axis=1, out=times[:, 1:])
        times[:, 1:] += self.depart_s
        return times

    def _hold_distance(
        self, a: FloatArray, d: FloatArray, dd: FloatArray, seg: FloatArray
    ) -> FloatArray:
        """``(n, m)`` exact distance [m] to each peer while it holds at its start or its end.

        A holding peer is a fixed point over a time window; only the part of each candidate
        segment flown inside that window counts (segment parameter clipped to the window). A
        peer limited in time (``until_s``) holds only up to its limit: the window ends there.
        """
        n = a.shape[0]
        t = np.zeros((n, seg.shape[1] + 1))
        np.cumsum(seg / self.speed_m_s, axis=1, out=t[:, 1:])
        t += self.depart_s
        t0, t1 = t[:, :-1, None], t[:, 1:, None]  # (n, k+1, 1)
        span = np.maximum(t1 - t0, 1e-12)
        best = np.full((n, self.peers.count), np.inf)
        wp = self.peers.waypoints
        until = self.peers.until_s
        limited = self.peers.limited
        holds = [(wp[:, -1], self.peers.times_s[:, -1], True)]
        # The start hold lasts until departure or the limit, whichever is first.
        start_end = np.minimum(self.peers.times_s[:, 0], until) if limited else (
            self.peers.times_s[:, 0])
        if float(start_end.max()) > self.depart_s:  # someone leaves after us
            holds.append((wp[:, 0], start_end, False))
        end_t = float(t[:, -1].max())  # the latest arrival in the batch [s]
        for point, when, after in holds:
            # A candidate is within (time left) * speed of its target after ``when`` (of its
            # start before it): peers beyond that plus the separation cannot be reached.
            anchor = self.target if after else self.start
            reach = (end_t - when if after else when - self.depart_s) * self.speed_m_s
            gap = np.hypot(point[:, 0] - anchor[0], point[:, 1] - anchor[1])
            near = (reach > 0.0) & (gap - reach < self.separation_m)
            if after and limited:
                near &= when <= until  # it stops existing before it arrives
            keep = np.flatnonzero(near)
            if keep.size == 0:
                continue
            pt, wh = point[keep], when[keep]
            frac = np.clip((wh - t0) / span, 0.0, 1.0)  # (n, k+1, m')
            lo, hi = (frac, 1.0) if after else (0.0, frac)
            valid = (t1 >= wh) if after else (t0 <= wh)
            if after and limited:
                # The end hold lasts from arrival up to the limit only.
                stop = until[keep]
                hi = np.clip((stop - t0) / span, 0.0, 1.0)
                valid = valid & (t0 <= stop)
            wx = pt[:, 0] - a[..., 0, None]
            wy = pt[:, 1] - a[..., 1, None]
            dx, dy = d[..., 0, None], d[..., 1, None]
            s = np.clip((wx * dx + wy * dy) / np.maximum(dd, 1e-12)[..., None], lo, hi)
            ex, ey = wx - s * dx, wy - s * dy
            d2 = ex * ex + ey * ey + (pt[:, 2] - self.altitude_m) ** 2
            d2 = np.where(valid, d2, np.inf)
            best[:, keep] = np.minimum(best[:, keep], d2.min(axis=1))
        return np.asarray(np.sqrt(best))

    def _sampled_distance(self, p: FloatArray, seg: FloatArray) -> FloatArray:
        """``(n, m)`` smallest distance [m] to each peer over the time grid."""
        n, kk = p.shape[0], p.shape[1]
        cum = np.zeros((n, kk))
        np.cumsum(seg, axis=1, out=cum[:, 1:])
        flown = np.minimum((self.grid_s - self.depart_s) * self.speed_m_s, cum[:, -1:])  # (n, G)
        # One flat np.interp over all rows: offset each row's arc lengths by a large stride.
        stride = float(cum[:, -1].max()) + 1.0
        offs = (np.arange(n) * stride)[:, None]
        xp = (cum + offs).ravel()
        q = (flown + offs).ravel()
        g = self.grid_s.size
        px = np.interp(q, xp, p[..., 0].ravel()).reshape(n, g)
        py = np.interp(q, xp, p[..., 1].ravel()).reshape(n, g)
        # Prune (time, peer) pairs whose peer is farther than the separation from the box round
        # all candidates at that time: they cannot add a shortfall. Exact, and most pairs go.
        sx, sy = self.peer_x, self.peer_y  # (G, m)
        ox = np.maximum(np.maximum(px.min(axis=0)[:, None] - sx, sx - px.max(axis=0)[:, None]), 0)
        oy = np.maximum(np.maximum(py.min(axis=0)[:, None] - sy, sy - py.max(axis=0)[:, None]), 0)
        near = ox * ox + oy * oy + self.peer_dz2 < self.separation_m**2  # (G, m)
        dmin = np.full((n, self.peers.count), np.inf)
        jj, gg = np.nonzero(near.T)  # peer-major order, for reduceat
        if jj.size == 0:
            return dmin
        dx = px[:, gg] - sx[gg, jj]
        dy = py[:, gg] - sy[gg, jj]
        d2 = dx * dx + dy * dy + self.peer_dz2[gg, jj]  # (n, P)
        starts = np.flatnonzero(np.r_[True, jj[1:] != jj[:-1]])
        dmin[:, jj[starts]] = np.minimum.reduceat(d2, starts, axis=1)
        return np.asarray(np.sqrt(dmin))

    def violations(self, x: FloatArray) -> FloatArray:
        """``(n, 5)`` violations [m] (see :meth:`evaluate`)."""
        return self.evaluate(x)[1]

    def __call__(self, x: FloatArray) -> FloatArray:
        """Cost [m] of each row of ``x``: length + W * summed violations."""
        length, v = self.evaluate(x)
        return np.asarray(length + self.weight * v.sum(axis=1))

    def smooth(self, x: FloatArray, mu: float) -> FloatArray:
        """The polish objective, C1: length + mu * sum(v^2) [m] (mu in 1/m)."""
        length, v = self.evaluate(x)
        return np.asarray(length + mu * (v * v).sum(axis=1))


def _gate_miss(p: FloatArray, gate: FloatArray) -> FloatArray:
    """Graded eq. (9) [m]: 0 iff the polyline touches the gate segment.

    Where a path segment crosses the gate's line, the miss is how far beyond the gate's ends it
    crosses (measured along the line); a path that never crosses the line misses by its
    vertices' smallest distance to the gate. The smallest of these is the path's miss distance.
    """
    g0, g1 = gate
    u = g1 - g0
    glen = float(np.hypot(u[0], u[1]))
    u = u / glen
    half = 0.5 * glen
    mid = g0 + half * u
    frame = np.array([[-u[1], u[0]], [u[0], u[1]]])  # columns: side, along
    q = (p.reshape(-1, 2) @ frame - mid @ frame).reshape(p.shape)
    side = q[..., 0]  # signed distance to the gate's line [m]
    along = q[..., 1]  # coordinate along the gate, 0 at its midpoint [m]
    s0, s1 = side[:, :-1], side[:, 1:]
    a0 = along[:, :-1]
    with np.errstate(divide="ignore", invalid="ignore"):
        # Crossing point of each segment with the gate's line, as a coordinate along the gate.
        lam = a0 + (s0 / (s0 - s1)) * (along[:, 1:] - a0)
    lam = np.where(s0 * s1 <= 0.0, np.abs(lam), np.inf)
    lam[np.isnan(lam)] = 0.0  # a segment lying on the line: treat as crossing at the midpoint
    miss = np.maximum(lam.min(axis=1) - half, 0.0)
    never = np.isinf(miss)
    if never.any():
        off = np.maximum(np.abs(along[never]) - half, 0.0)
        miss[never] = np.sqrt(side[never] ** 2 + off * off).min(axis=1)
    return np.asarray(miss)


def _convex_planes(fence: FloatArray | None) -> FloatArray | None:
    """Outward unit edge normals and offsets of a convex polygon; None if not convex."""
    if fence is None or len(fence) < 3:
        return None
    v0 = np.asarray(fence, dtype=np.float64)
    e = np.roll(v0, -1, axis=0) - v0
    turn = e[:, 0] * np.roll(e, -1, axis=0)[:, 1] - e[:, 1] * np.roll(e, -1, axis=0)[:, 0]
    if not (np.all(turn >= -1e-9) or np.all(turn <= 1e-9)):
        return None
    orient = 1.0 if turn.sum() > 0 else -1.0  # counter-clockwise: outward normal is (ey, -ex)
    nrm = orient * np.stack((e[:, 1], -e[:, 0]), axis=1)
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-12)
    return np.column_stack((nrm, np.sum(nrm * v0, axis=1)))
