"""Where a vehicle is on its plan, and the speed that brings it back onto the plan's clock.

Separation is proven on the plans; a vehicle keeps it in flight only as long as it is near
where its plan says at every instant. Two numbers say how near: the *cross-track* error (how
far beside the plan's path it flies) and the *lag* (how far along the path it is behind, or
ahead of, the point the plan is at now). A speed command fixes the lag (PX4 follows
DO_CHANGE_SPEED within about 0.3 s); nothing but a new plan fixes a cross-track error.

The bound: plans keep ``d_s + M`` from each other (``M`` the planner's separation margin), so
two vehicles that each stay within ``M / 2`` of their plans keep ``d_s``. A vehicle replans
only when its position error exceeds ``M / 2``, or is on course to: a lag that even the top
speed cannot win back within the catch-up time (:func:`deviation`).

Pure: numpy in, frozen dataclasses out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planners.geometry import FloatArray
from planners.scene import Trajectory

__all__ = ["Pace", "Progress", "catch_up_speed", "deviation", "progress"]


@dataclass(frozen=True)
class Progress:
    """A vehicle's place on its plan at one instant."""

    plan_s: float
    """The plan time at the point of the path nearest the vehicle [s]."""
    lag_s: float
    """How far behind the plan's clock it is [s]; negative: ahead."""
    lag_m: float
    """The same along the path [m] (from that point to where the plan is now)."""
    cross_m: float
    """How far beside the path it is [m]."""
    error_m: float
    """Its distance from where the plan is now [m] (horizontal)."""
    plan_speed_m_s: float
    """The plan's own speed now [m/s]."""


def _arclength(points: FloatArray) -> FloatArray:
    seg = np.hypot(*np.diff(points[:, :2], axis=0).T)
    return np.concatenate(([0.0], np.cumsum(seg)))


def progress(traj: Trajectory, position: tuple[float, float] | FloatArray, now_s: float,
             window_s: float = 60.0) -> Progress:
    """Where ``position`` (east, north) is on ``traj`` at plan time ``now_s``.

    The nearest point of the path is searched among the segments the plan flies within
    ``window_s`` of now, so a path that passes the same place twice is read at the right pass.
    """
    points, times = traj.timed()
    xy = points[:, :2]
    s = _arclength(points)
    p = np.asarray(position, dtype=np.float64)[:2]
    here = np.array([np.interp(now_s, times, xy[:, k]) for k in range(2)])
    s_now = float(np.interp(now_s, times, s))
    if len(xy) < 2 or s[-1] < 1e-9:
        d = float(np.hypot(*(p - here)))
        return Progress(now_s, 0.0, 0.0, d, d, 0.0)
    a, b = xy[:-1], xy[1:]
    ab = b - a
    denom = np.maximum(np.sum(ab * ab, axis=1), 1e-12)
    f = np.clip(np.sum((p - a) * ab, axis=1) / denom, 0.0, 1.0)
    foot = a + f[:, None] * ab
    dist = np.hypot(*(p - foot).T)
    t_foot = times[:-1] + f * (times[1:] - times[:-1])
    near = np.abs(t_foot - now_s) <= window_s
    k = int(np.argmin(np.where(near, dist, np.inf))) if near.any() else int(np.argmin(dist))
    plan_s = float(t_foot[k])
    s_foot = float(s[k] + f[k] * (s[k + 1] - s[k]))
    # the plan's speed now: arclength per second around now
    dt = 0.5
    speed = (float(np.interp(now_s + dt, times, s)) - float(np.interp(now_s - dt, times, s))) / (
        2 * dt)
    return Progress(plan_s=plan_s, lag_s=now_s - plan_s, lag_m=s_now - s_foot,
                    cross_m=float(dist[k]), error_m=float(np.hypot(*(p - here))),
                    plan_speed_m_s=max(speed, 0.0))


@dataclass(frozen=True)
class Pace:
    """How the speed command closes the lag."""

    catch_up_s: float = 10.0
    """A lag of L metres is closed at L / catch_up_s beyond the plan's speed [s]."""
    deadband_m: float = 1.5
    """Lags under this are left to themselves (the plan's own speed is commanded) [m]."""
    min_fraction: float = 0.4
    """The command never goes below this share of the nominal speed (a vehicle ahead slows,
    it does not stop in front of its followers) [1]."""


def catch_up_speed(prog: Progress, nominal_m_s: float, top_m_s: float,
                   pace: Pace = Pace()) -> float:
    """The speed to command now [m/s]: the nominal (the plans' cruise), plus what closes the
    lag within ``pace.catch_up_s``, within ``[min_fraction * nominal, top]``."""
    if abs(prog.lag_m) < pace.deadband_m:
        return nominal_m_s
    want = nominal_m_s + prog.lag_m / pace.catch_up_s
    return float(min(top_m_s, max(pace.min_fraction * nominal_m_s, want)))


def deviation(prog: Progress, margin_m: float, lag_rate_m_s: float = 0.0,
              at_top_speed: bool = False) -> str | None:
    """Why the vehicle must replan now, or None while its speed command keeps it on plan.

    ``margin_m`` is the plans' separation margin M; each vehicle may use up half of it. Beyond
    M/2 beside the path or from where the plan is now, the bound is broken. A lag still within
    M/2 that grows (``lag_rate_m_s`` > 0) although the top speed is commanded
    (``at_top_speed``) will break it: the vehicle is slower than it is told, and no speed
    command wins it back (module docs).
    """
    half = 0.5 * margin_m
    if prog.cross_m > half:
        return f"{prog.cross_m:.1f} m beside the plan (bound {half:.1f} m)"
    if prog.error_m > half:
        return f"{prog.error_m:.1f} m from where the plan is now (bound {half:.1f} m)"
    if at_top_speed and lag_rate_m_s > 0.0 and prog.lag_m > 0.5 * half:
        return (f"{prog.lag_m:.1f} m behind and losing {lag_rate_m_s:.2f} m/s at the top "
                "speed")
    return None


