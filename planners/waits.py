"""Waiting at the start instead of detouring: the departure delay as a one-dimensional search.

A UAV that hovers at its start may leave later on the same path rather than fly round the peers
that pass first (the path is already the shortest; a wait costs time, not length). The delays
are searched all at once: the own trajectory and every peer are sampled on one time grid, each
delay is a shift of the own samples by whole grid steps, and the smallest delay whose sampled
clearance holds is then confirmed by the exact check. ``O(W G m)`` array work for W delays, G
samples and m peers: a few milliseconds for 20 peers and 60 delays.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from planners.geometry import (
    FloatArray,
    min_distance_timed_batch,
    point_segment_distance,
    segment_segment_distance,
)
from planners.safety import stack_trajectories
from planners.scene import Trajectory

__all__ = ["first_clear_delay", "near_in_space", "sample_positions",
           "split_at_rest"]


LEG_PAD_S = 3.0
"""A timed peer flies each leg of its polyline within this of the waypoint times [s]: PX4
switches to the next item at the acceptance radius and cuts the corner around then."""


def sample_positions(traj: Trajectory, grid_s: FloatArray) -> FloatArray:
    """``(G, 3)`` positions of ``traj`` at the grid's times (holding at both ends)."""
    points, times = traj.timed()
    return np.stack([np.interp(grid_s, times, points[:, k]) for k in range(3)], axis=1)


def split_at_rest(others: Sequence[Trajectory], clearance_m: float,
                  still_clearance_m: float | None) -> tuple[list[Trajectory], FloatArray]:
    """The peers as obstacles with the distance to keep from each: a UAV at rest (hovering, or
    parked at its slot after arrival) has no tracking error to cover, so ``still_clearance_m``
    does; while it flies, ``clearance_m``. A flying peer becomes its flight up to its arrival
    and its parking point from then on (held there for all time, on the safe side)."""
    still = clearance_m if still_clearance_m is None else still_clearance_m
    out: list[Trajectory] = []
    need: list[float] = []
    for o in others:
        if o.length_m < 1e-6 or still >= clearance_m:
            out.append(o)
            need.append(still if o.length_m < 1e-6 else clearance_m)
            continue
        out.append(replace(o, until_s=min(o.until_s, o.arrive_s)))
        need.append(clearance_m)
        if math.isinf(o.until_s) or o.until_s > o.arrive_s:
            end = np.repeat(o.waypoints[-1:], 2, axis=0)
            out.append(Trajectory(o.uav_id, end, speed_m_s=o.speed_m_s, depart_s=o.arrive_s,
                                  until_s=o.until_s))
            need.append(still)
    return out, np.array(need)


@dataclass(frozen=True)
class _Screen:
    """The (instant, peer) samples near the own path, for any delay up to the screen's
    maximum: built once per search, each chunk of delays is then only array arithmetic."""

    grid_len: int
    own: NDArray[np.float32]
    """(G, 3) own positions on the grid, unshifted."""
    gi: NDArray[np.intp]
    """Grid index of each near sample."""
    t_s: FloatArray
    """Its time."""
    at: NDArray[np.float32]
    """(s, 3) the peer's position there."""
    need: NDArray[np.float32]
    """(s,) the clearance the peer needs while both fly."""
    still: float
    arrive_s: float
    step_s: float


def _screen(traj: Trajectory, peers: Sequence[Trajectory], need: FloatArray, still: float,
            max_delay_s: float, step_s: float) -> _Screen | None:
    """The samples that a departure delay up to ``max_delay_s`` can bring within reach of
    ``peers`` (split as :func:`split_at_rest` does, ``need`` each while both fly); None when
    no peer is near the own path at any instant (every delay is clear)."""
    if not peers:
        return None
    end = max(traj.arrive_s + max_delay_s,
              max(min(o.arrive_s, o.until_s) for o in peers)) + step_s
    grid = np.arange(traj.depart_s, end + step_s, step_s)
    # Only where a peer is near the own path at all can a delay matter: a sparse set of
    # (instant, peer) pairs, each then tried against every delay.
    alive = np.stack([grid <= o.until_s for o in peers], axis=1)  # (G, m)
    gi, mi = np.nonzero(alive & _near_path(traj, peers, need, grid, step_s))
    if len(gi) == 0:
        return None
    at = np.empty((len(gi), 3))
    for j in np.unique(mi):  # each peer sampled only at its own near instants
        sel = mi == j
        at[sel] = sample_positions(peers[j], grid[gi[sel]])
    path = traj.waypoints  # widened by how far the own track strays from it
    close = point_segment_distance(at[:, None, :], path[None, :-1], path[None, 1:]).min(axis=1)
    keep = close < need[mi] + step_s * traj.speed_m_s + traj.slack_m
    if not keep.any():
        return None
    gi, mi = gi[keep], mi[keep]
    # float32: the sampled screen only has to be right to well under a metre
    return _Screen(len(grid), sample_positions(traj, grid).astype(np.float32), gi, grid[gi],
                   at[keep].astype(np.float32), need[mi].astype(np.float32), still,
                   traj.arrive_s, step_s)


def _clear_on(screen: _Screen, delays: FloatArray) -> NDArray[np.bool_]:
    """Per delay, whether every screened sample keeps its clearance."""
    shift = np.rint(delays / screen.step_s).astype(int)
    raw = screen.gi[None, :] - shift[:, None]  # (W, s)
    moved = screen.own[np.clip(raw, 0, screen.grid_len - 1)]  # (W, s, 3): hovering first
    # while the own UAV hovers at its start or is parked at its slot it has no tracking error
    at_rest = (raw <= 0) | (screen.t_s[None, :] - delays[:, None] >= screen.arrive_s)
    needs = np.where(at_rest, np.float32(screen.still), screen.need[None, :])
    moved -= screen.at[None]
    d2 = np.einsum("wsk,wsk->ws", moved, moved)
    clear: NDArray[np.bool_] = np.all(d2 >= needs * needs, axis=1)
    return clear


def near_in_space(traj: Trajectory, others: Sequence[Trajectory],
                  clearance_m: float) -> list[Trajectory]:
    """The peers whose paths come within ``clearance_m`` of ``traj``'s path anywhere (when
    does not count): the others are clear of it whenever it leaves."""
    peers = [o for o in others if o.uav_id != traj.uav_id]
    if not peers:
        return []
    # on the waypoint polylines, widened by how far each timed track strays from its own:
    # a few segments each instead of the tracks' tens (a superset of the track-based answer)
    own = _segments(traj.waypoints)
    segs = [_segments(o.waypoints) for o in peers]
    theirs = np.concatenate(segs)  # (S, 2, 2): every peer's segments, one after the other
    d = segment_segment_distance(own[:, None, 0], own[:, None, 1], theirs[None, :, 0],
                                 theirs[None, :, 1]).min(axis=0)  # (S,)
    first = np.cumsum([0] + [len(g) for g in segs[:-1]])
    closest = np.minimum.reduceat(d, first)
    return [o for o, c in zip(peers, closest, strict=True)
            if c < clearance_m + traj.slack_m + o.slack_m]


def _near_path(traj: Trajectory, peers: Sequence[Trajectory], need: FloatArray,
               grid: FloatArray, step_s: float) -> NDArray[np.bool_]:
    """``(G, m)``: at which grid instants each peer is on a stretch of its path that comes
    within its ``need`` of the own path (a step either side, for the sampling), holds at the
    ends included."""
    # On the waypoint polylines (a few legs each, not the tracks' tens of segments), widened by
    # how far each track strays from its own, and each leg's span padded by LEG_PAD_S: PX4
    # switches legs at the acceptance radius and cuts the corner around that time.
    own = _segments(traj.waypoints)
    timed = [(o.waypoints, o.times()) for o in peers]
    segs = [_segments(points) for points, _ in timed]
    every = np.concatenate(segs)
    d = segment_segment_distance(own[:, None, 0], own[:, None, 1], every[None, :, 0],
                                 every[None, :, 1]).min(axis=0)  # (S,)
    first = np.cumsum([0] + [len(g) for g in segs[:-1]])
    mask = np.zeros((len(grid), len(peers)), dtype=bool)
    for j, ((_, times), k0) in enumerate(zip(timed, first, strict=True)):
        near = d[k0:k0 + len(segs[j])] < need[j] + traj.slack_m + peers[j].slack_m
        if not near.any():
            continue
        pad = LEG_PAD_S if peers[j].timing is not None else 0.0
        spans = [(times[i] - pad, times[i + 1] + pad) for i in np.nonzero(near)[0]]
        if near[0]:
            spans.append((-np.inf, times[0] + pad))
        if near[-1]:  # it comes to rest after the last waypoint's switch
            spans.append((times[-1] - pad, np.inf))
        for lo, hi in spans:
            mask[:, j] |= (grid >= lo - step_s) & (grid <= hi + step_s)
    return mask


def _segments(points: FloatArray) -> FloatArray:
    """The horizontal segments of a polyline, ``(k - 1, 2, 2)``; a point is one of length 0."""
    p = points[:, :2] if len(points) >= 2 else np.vstack((points[:, :2], points[:, :2]))
    return np.stack((p[:-1], p[1:]), axis=1)


def first_clear_delay(traj: Trajectory, others: Sequence[Trajectory], clearance_m: float,
                      max_delay_s: float, step_s: float = 0.5,
                      still_clearance_m: float | None = None) -> float | None:
    """The smallest delay [s] after which ``traj`` keeps ``clearance_m`` from every peer at
    every instant (sampled, then the exact distance confirms it); None if none up to
    ``max_delay_s`` does. No delay is tried first exactly (the common case), then the steps on
    the sampled grid in growing chunks (16, 64, 256 delays). While either UAV stands still (a hover,
    a parked one) only ``still_clearance_m`` is needed (:func:`split_at_rest`)."""
    near = near_in_space(traj, others, clearance_m)
    if not near:
        return 0.0
    peers, need = split_at_rest(near, clearance_m, still_clearance_m)
    still = clearance_m if still_clearance_m is None else still_clearance_m

    stacked = stack_trajectories(peers)
    points, times = traj.timed()

    def exact_ok(delay_s: float) -> bool:
        # full clearance all the time is the common, cheap answer; else the windows in turn
        d = min_distance_timed_batch(points[None], (times + delay_s)[None], stacked)[0]
        return bool(np.all(d >= need - 1e-6)) or _exact_clear(
            replace(traj, depart_s=traj.depart_s + delay_s), peers, need, still)

    if exact_ok(0.0):
        return 0.0
    screen = _screen(traj, peers, need, still, max_delay_s, step_s)
    first, count = step_s, 16  # short waits are the common case: small chunks first, growing
    while first <= max_delay_s + 1e-9:
        last = min(max_delay_s, first + (count - 1) * step_s)
        delays = np.arange(first, last + 1e-9, step_s)
        clear = (np.ones(len(delays), dtype=bool) if screen is None
                 else _clear_on(screen, delays))
        for k in np.nonzero(clear)[0]:
            if exact_ok(float(delays[k])):
                return float(delays[k])
        first, count = last + step_s, 4 * count
    return None


def _exact_clear(traj: Trajectory, peers: Sequence[Trajectory], need: FloatArray,
                 still_m: float) -> bool:
    """Whether ``traj`` keeps ``need`` from each peer piece while it flies and ``still_m``
    while it hovers at its start or stands at its end (no own tracking error then): the
    exact distance over each of the three windows."""
    t0, t1 = traj.depart_s, traj.arrive_s
    points, times = traj.timed()
    start, end = points[:1], points[-1:]
    checks = [(np.vstack((start, start))[None], np.array([[t0 - 1.0, t0]]),
               [replace(o, until_s=min(o.until_s, t0)) for o in peers],
               np.full(len(peers), still_m))]
    alive = [k for k, o in enumerate(peers) if o.until_s > t0]
    if alive:
        checks.append((points[None], times[None],
                       [replace(peers[k].clip_from(t0), until_s=min(peers[k].until_s, t1))
                        for k in alive], need[alive]))
    parked = [o.clip_from(t1) for o in peers if o.until_s > t1]
    if parked:
        checks.append((np.vstack((end, end))[None], np.array([[t1, t1 + 1.0]]), parked,
                       np.full(len(parked), still_m)))
    return all(bool(np.all(min_distance_timed_batch(p, t, stack_trajectories(o))[0]
                           >= n - 1e-6)) for p, t, o, n in checks)
