"""Trajectories on the autopilot's clock: the one factory that times a path as PX4 flies it.

A plan is safe only as long as each vehicle is where its plan says at every instant. PX4 does
not fly a constant speed: it creeps up to cruise off a hover and slows through every corner
(``planners.flight_predict``, fitted to recordings of real PX4), so a constant-speed clock runs
seconds ahead of the vehicle within the first leg. Every trajectory the planners commit, and
every peer's commit an agent rebuilds, is timed here from the same inputs (waypoints, speed,
departure, start velocity, the scene's flight model and acceptance radius), so all agents see
the same times.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from planners.flight_predict import predict
from planners.scene import Point2, Scene, Timing, Trajectory

__all__ = ["TRACK_TOLERANCE_M", "fly"]

TRACK_TOLERANCE_M = 1.0
"""How far the timed track's linear interpolation may stray from the predicted flight [m]:
small against the separation margin, and a track of tens of vertices rather than hundreds."""


def fly(scene: Scene, uav_id: str, waypoints: ArrayLike, *, depart_s: float = 0.0,
        start_velocity: Point2 | None = None, until_s: float = math.inf) -> Trajectory:
    """``waypoints`` flown at the scene's speed from ``depart_s``: timed by the scene's flight
    model (the vehicle at waypoint 0 at the departure, moving at ``start_velocity`` or from a
    hover), or at constant speed when the scene has none."""
    wp = np.asarray(waypoints, dtype=np.float64)
    if scene.flight is None or len(wp) < 2 or float(np.abs(np.diff(wp, axis=0)).max()) < 1e-6:
        return Trajectory(uav_id, wp, speed_m_s=scene.speed_m_s, depart_s=depart_s,
                          until_s=until_s)
    pred = predict(wp, scene.speed_m_s, scene.accept_radius_m, start_velocity=start_velocity,
                   model=scene.flight, tol_m=TRACK_TOLERANCE_M)
    # rounded to what goes on the wire (1 ms, 1 cm): peers rebuild exactly this flight
    times = np.round(pred.times_s - pred.times_s[0], 3)
    keep = np.concatenate(([True], np.diff(times) > 0.0))
    timing = Timing(np.round(np.maximum.accumulate(pred.waypoint_times_s), 3).astype(np.float64),
                    times[keep],
                    np.round(pred.points[keep], 2), start_velocity)
    return Trajectory(uav_id, wp, speed_m_s=scene.speed_m_s, depart_s=depart_s,
                      until_s=until_s, timing=timing)
