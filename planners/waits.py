"""Waiting at the start instead of detouring: the departure delay as a one-dimensional search.

A UAV that hovers at its start may leave later on the same path rather than fly round the peers
that pass first (the path is already the shortest; a wait costs time, not length). The delays
are searched all at once: the own trajectory and every peer are sampled on one time grid, each
delay is a shift of the own samples by whole grid steps, and the smallest delay whose sampled
clearance holds is then confirmed by the exact check. ``O(W G m)`` array work for W delays, G
samples and m peers: a few milliseconds for 20 peers and 60 delays.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from planners.geometry import FloatArray, min_distance_timed_batch, polylines_distance
from planners.safety import stack_trajectories
from planners.scene import Trajectory

__all__ = ["clear_delays", "first_clear_delay", "near_in_space", "sample_positions"]


def sample_positions(traj: Trajectory, grid_s: FloatArray) -> FloatArray:
    """``(G, 3)`` positions of ``traj`` at the grid's times (holding at both ends)."""
    points, times = traj.timed()
    return np.stack([np.interp(grid_s, times, points[:, k]) for k in range(3)], axis=1)


def clearances(others: Sequence[Trajectory], clearance_m: float,
               still_clearance_m: float | None) -> FloatArray:
    """Per peer the distance to keep: ``still_clearance_m`` from one that never moves (a
    hover or a parked UAV has no tracking error to cover), ``clearance_m`` from the rest."""
    still = clearance_m if still_clearance_m is None else still_clearance_m
    return np.array([still if o.length_m < 1e-6 else clearance_m for o in others])


def clear_delays(traj: Trajectory, others: Sequence[Trajectory], clearance_m: float,
                 max_delay_s: float, step_s: float = 0.5,
                 start_s: float = 0.0,
                 still_clearance_m: float | None = None) -> tuple[FloatArray, FloatArray]:
    """The delays ``start_s, start_s + step, ..., max_delay_s`` [s] and, per delay, how much
    of its clearance [m] ``traj`` (leaving that much later) keeps at worst, sampled, from any
    peer, plus ``clearance_m``, capped at ``clearance_m`` (so ``>= clearance_m`` means clear;
    see :func:`clearances`)."""
    delays = np.arange(start_s, max_delay_s + 1e-9, step_s)
    peers = [o for o in others if o.uav_id != traj.uav_id]
    if not peers:
        return delays, np.full(len(delays), clearance_m)
    end = max(traj.arrive_s + max_delay_s,
              max(min(o.arrive_s, o.until_s) for o in peers)) + step_s
    grid = np.arange(traj.depart_s, end + step_s, step_s)
    own = sample_positions(traj, grid)  # (G, 3), unshifted
    theirs = np.stack([sample_positions(o, grid) for o in peers], axis=1)  # (G, m, 3)
    alive = np.stack([grid <= o.until_s for o in peers], axis=1)  # (G, m)
    shift = np.rint(delays / step_s).astype(int)
    idx = np.clip(np.arange(len(grid))[None, :] - shift[:, None], 0, len(grid) - 1)
    moved = own[idx]  # (W, G, 3): leaving ``delay`` later, hovering at the start before
    d = np.linalg.norm(moved[:, :, None, :] - theirs[None], axis=-1)  # (W, G, m)
    need = clearances(peers, clearance_m, still_clearance_m)
    d = np.where(alive[None], d - need[None, None, :], np.inf)
    return delays, np.minimum(d.min(axis=(1, 2)) + clearance_m, clearance_m)


def near_in_space(traj: Trajectory, others: Sequence[Trajectory],
                  clearance_m: float) -> list[Trajectory]:
    """The peers whose paths come within ``clearance_m`` of ``traj``'s path anywhere (when
    does not count): the others are clear of it whenever it leaves."""
    points, _ = traj.timed()
    return [o for o in others if o.uav_id != traj.uav_id
            and polylines_distance(points, o.timed()[0]) < clearance_m]


def first_clear_delay(traj: Trajectory, others: Sequence[Trajectory], clearance_m: float,
                      max_delay_s: float, step_s: float = 0.5,
                      chunk: int = 16, still_clearance_m: float | None = None) -> float | None:
    """The smallest delay [s] after which ``traj`` keeps ``clearance_m`` from every peer at
    every instant (sampled, then the exact distance confirms it); None if none up to
    ``max_delay_s`` does. No delay is tried first exactly (the common case), then the delays
    in chunks of ``chunk``. A peer that never moves needs only ``still_clearance_m``
    (:func:`clearances`)."""
    peers = near_in_space(traj, others, clearance_m)
    if not peers:
        return 0.0
    stacked = stack_trajectories(peers)
    need = clearances(peers, clearance_m, still_clearance_m)
    points, times = traj.timed()

    def exact_ok(delay_s: float) -> bool:
        d = min_distance_timed_batch(points[None], (times + delay_s)[None], stacked)[0]
        return bool(np.all(d >= need - 1e-6))

    if exact_ok(0.0):
        return 0.0
    first = step_s
    while first <= max_delay_s + 1e-9:
        last = min(max_delay_s, first + (chunk - 1) * step_s)
        delays, reach = clear_delays(traj, peers, clearance_m, last, step_s, start_s=first,
                                     still_clearance_m=still_clearance_m)
        for k in np.nonzero(reach >= clearance_m - 1e-9)[0]:
            if exact_ok(float(delays[k])):
                return float(delays[k])
        first = last + step_s
    return None
