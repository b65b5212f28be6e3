"""The exact hard check of a trajectory: gate, threats, geofence, altitude, separation in time.

Used by the planner before it returns a trajectory and by the agent's safety gate before any
upload. Nothing here samples: threat clearance is the exact segment-to-centre distance, the fence
test is exact polygon containment, and separation is the closed-form minimum over time of the
3-D distance between two piecewise-linear trajectories (see :mod:`planners.geometry`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from planners.geometry import (
    TimedPolylines,
    min_distance_timed,
    min_distance_timed_batch,
    polyline_crosses_segment,
    polyline_inside_polygon,
    segment_circle_distance,
    stack_timed,
)
from planners.scene import Channel, Scene, Trajectory

__all__ = ["Violation", "ViolationKind", "check_trajectory", "min_separation",
           "stack_trajectories"]

ViolationKind = Literal["gate", "threat", "geofence", "altitude", "separation"]


@dataclass(frozen=True)
class Violation:
    """One broken hard constraint."""

    kind: ViolationKind
    detail: str
    """Human text: which threat or peer, and by how much [m]."""


def stack_trajectories(trajectories: Sequence[Trajectory]) -> TimedPolylines:
    """The trajectories (waypoints, times and time limits) as one batch for
    :func:`planners.geometry.min_distance_timed_batch`."""
    return stack_timed([o.timed() for o in trajectories],
                       until_s=[o.until_s for o in trajectories])


def min_separation(a: Trajectory, b: Trajectory) -> tuple[float, float]:
    """Exact minimum 3-D distance [m] between two trajectories while both exist, and when [s].

    Both sit at their first waypoint before departure and hold at the last after arrival; only
    instants up to the earlier of their ``until_s`` count.
    """
    pa, ta = a.timed()
    pb, tb = b.timed()
    return min_distance_timed(pa, ta, pb, tb, until_s=min(a.until_s, b.until_s))


def check_trajectory(
    scene: Scene,
    trajectory: Trajectory,
    channel: Channel | None,
    others: Sequence[Trajectory],
) -> tuple[Violation, ...]:
    """Every hard constraint ``trajectory`` breaks; empty when it may be flown.

    Args:
        scene: threats, geofence, d_s.
        trajectory: the candidate.
        channel: the allocated channel whose gate it must cross, or None for no gate constraint.
        others: trajectories to keep ``scene.safe_distance_m`` from at every instant they exist
            (up to their ``until_s``; a peer with the same ``uav_id`` as the candidate is
            skipped: it is the UAV's own old plan).
    """
    wp = trajectory.waypoints
    xy = wp[:, :2]
    found: list[Violation] = []
    if channel is not None and not bool(polyline_crosses_segment(xy, np.array(channel.gate))):
        found.append(Violation("gate", f"does not cross the gate of channel {channel.name!r}"))
    for threat in scene.threats:
        d = float(segment_circle_distance(xy[:-1], xy[1:], np.array(threat.center)).min())
        if d < threat.radius_m:
            found.append(Violation(
                "threat", f"enters threat {threat.name!r} by {threat.radius_m - d:.2f} m"))
    fence = scene.geofence
    if len(fence.polygon) >= 3 and not bool(polyline_inside_polygon(xy, np.array(fence.polygon))):
        found.append(Violation("geofence", "leaves the geofence polygon"))
    z = wp[:, 2]
    if z.min() < fence.min_altitude_m or z.max() > fence.max_altitude_m:
        found.append(Violation(
            "altitude",
            f"altitude {z.min():.1f}..{z.max():.1f} m outside "
            f"{fence.min_altitude_m:.1f}..{fence.max_altitude_m:.1f} m"))
    peers = [o for o in others if o.uav_id != trajectory.uav_id]
    if peers:
        # One exact batched pass over all peers; the pairwise form names when, for violators.
        stacked = stack_timed([o.timed() for o in peers],
                              until_s=[min(o.until_s, trajectory.until_s) for o in peers])
        points, times = trajectory.timed()
        dists = min_distance_timed_batch(points[None], times[None], stacked)[0]
        for other, d_all in zip(peers, dists, strict=True):
            if d_all >= scene.safe_distance_m + 1e-9:
                continue
            d, t = min_separation(trajectory, other)
            if d >= scene.safe_distance_m:
                continue
            found.append(Violation(
                "separation",
                f"{d:.2f} m from {other.uav_id} at t={t:.1f} s "
                f"(needs {scene.safe_distance_m:.1f} m)"))
    return tuple(found)
