"""PX4's jerk-limited setpoint smoother for one axis (``motion_planning/VelocitySmoothing``).

PX4 drives each axis of the position setpoint with a velocity target and reaches it along the
fastest profile within a jerk ``j`` and an acceleration ``a``: jerk +j for T1, none for T2
(constant acceleration), -j for T3, then constant velocity (the acceleration is a trapezoid,
the velocity an S).

Every control step PX4 first advances the axis along its current profile (by the step times a
"stretch" factor, see ``sitl.kinematics``), then plans the profile anew from where it is to the
new target (``updateDurations``), and stretches the shorter axes to the longest one's total time
(``timeSynchronization``) so that a multi-axis setpoint moves on a straight line.

Pure functions on floats: the simulated vehicle runs them several times per step.
"""

from __future__ import annotations

import math
from typing import NamedTuple

__all__ = ["Axis", "advance", "plan", "plan_in_time", "synchronise"]

_EPS = 1.1920929e-07
"""FLT_EPSILON, PX4's threshold for a zero acceleration or time."""


class Axis(NamedTuple):
    """One axis of the smoothed setpoint and the profile it follows."""

    accel: float
    """Acceleration [m/s^2]."""
    vel: float
    """Velocity [m/s]."""
    pos: float
    """Position [m]."""
    t1: float = 0.0
    """Duration of the first jerk phase [s]."""
    t2: float = 0.0
    """Duration of the constant-acceleration phase [s]."""
    t3: float = 0.0
    """Duration of the second jerk phase [s]."""
    jerk: float = 0.0
    """Signed jerk of the first phase (the last phase has the opposite sign) [m/s^3]."""
    vel_target: float = 0.0
    """The velocity the profile ends at [m/s]."""

    @property
    def total_s(self) -> float:
        """Time until the profile reaches its target velocity [s]."""
        return self.t1 + self.t2 + self.t3


def _poly(j: float, a: float, v: float, x: float, t: float) -> tuple[float, float, float]:
    t2 = t * t
    return a + j * t, v + a * t + 0.5 * j * t2, x + v * t + 0.5 * a * t2 + j * t2 * t / 6.0


def advance(ax: Axis, t_s: float) -> Axis:
    """``ax`` moved ``t_s`` seconds along its profile (PX4 ``updateTraj``)."""
    a, v, x = ax.accel, ax.vel, ax.pos
    t = t_s
    j = ax.jerk
    if t > 0.0:
        d = min(t, ax.t1)
        a, v, x = _poly(j, a, v, x, d)
        t -= d
    if t > 0.0:
        d = min(t, ax.t2)
        a, v, x = _poly(0.0, a, v, x, d)
        t -= d
    if t > 0.0:
        d = min(t, ax.t3)
        a, v, x = _poly(-j, a, v, x, d)
        t -= d
    if t > 0.0:
        a, v, x = _poly(0.0, 0.0, v, x, t)
    left = t_s
    t1 = max(ax.t1 - left, 0.0)
    left = max(left - ax.t1, 0.0)
    t2 = max(ax.t2 - left, 0.0)
    left = max(left - ax.t2, 0.0)
    t3 = max(ax.t3 - left, 0.0)
    return Axis(a, v, x, t1, t2, t3, j, ax.vel_target)


def _saturate_t1(a0: float, j: float, t1: float, a_max: float) -> float:
    a_end = a0 + j * t1
    if a_end > a_max:
        return (a_max - a0) / j
    if a_end < -a_max:
        return (-a_max - a0) / j
    return t1


def _direction(a0: float, v0: float, v_target: float, j_max: float) -> float:
    """+1 or -1: which way the jerk must first push (PX4 ``computeDirection``)."""
    v_zero_acc = v0
    if abs(a0) > _EPS:
        j = -math.copysign(j_max, a0)
        t = -a0 / j
        v_zero_acc = v0 + a0 * t + 0.5 * j * t * t
    dv = v_target - v_zero_acc
    if dv > 0.0:
        return 1.0
    if dv < 0.0:
        return -1.0
    return 1.0 if a0 > 0.0 else (-1.0 if a0 < 0.0 else 0.0)


def plan(a0: float, v0: float, x0: float, v_target: float, j_max: float, a_max: float,
         v_max: float) -> Axis:
    """The fastest profile from (a0, v0) to ``v_target`` (clamped to +-``v_max``)
    (PX4 ``updateDurationsMinimizeTotalTime``)."""
    vt = max(-v_max, min(v_max, v_target))
    d = _direction(a0, v0, vt, j_max)
    if d == 0.0:
        return Axis(a0, v0, x0, 0.0, 0.0, 0.0, 0.0, vt)
    j = d * j_max
    dv = vt - v0
    delta = 2.0 * a0 * a0 + 4.0 * j * dv
    t1 = 0.0
    if delta >= 0.0:
        sq = math.sqrt(delta)
        t_plus = (-a0 + 0.5 * sq) / j
        t_minus = (-a0 - 0.5 * sq) / j
        if t_plus >= 0.0 and a0 / j + t_plus >= 0.0:
            t1 = t_plus
        elif t_minus >= 0.0 and a0 / j + t_minus >= 0.0:
            t1 = t_minus
        t1 = max(_saturate_t1(a0, j, t1, a_max), 0.0)
    t3 = max(a0 / j + t1, 0.0)
    t2 = 0.0
    den = a0 + j * t1
    if abs(den) > _EPS:
        t2 = (-0.5 * t1 * t1 * j - t1 * t3 * j - t1 * a0 + 0.5 * t3 * t3 * j - t3 * a0 + dv) / den
    return Axis(a0, v0, x0, t1, max(t2, 0.0), t3, j, vt)


def plan_in_time(ax: Axis, total_s: float, j_max: float, a_max: float) -> Axis:
    """``ax``'s profile stretched to end at ``total_s`` (PX4 ``updateDurationsGivenTotalTime``)."""
    if ax.jerk == 0.0:
        return ax
    j = math.copysign(j_max, ax.jerk)
    a0 = ax.accel
    dv = ax.vel_target - ax.vel
    b = j * total_s - a0
    delta = total_s * total_s * j * j + 2.0 * total_s * a0 * j - a0 * a0 - 4.0 * j * dv
    t1 = 0.0
    if delta >= 0.0:
        sq = math.sqrt(delta)
        inv = 1.0 / (-2.0 * j)
        t_plus = max((-b + sq) * inv, 0.0)
        t_minus = max((-b - sq) * inv, 0.0)
        if a0 / j + t_plus >= 0.0 and t_plus + a0 / j + t_plus <= total_s:
            t1 = t_plus
        elif a0 / j + t_minus >= 0.0 and t_minus + a0 / j + t_minus <= total_s:
            t1 = t_minus
        t1 = _saturate_t1(a0, j, t1, a_max)
    t3 = max(a0 / j + t1, 0.0)
    t2 = max(total_s - t1 - t3, 0.0)
    return Axis(a0, ax.vel, ax.pos, t1, t2, t3, j, ax.vel_target)


def synchronise(axes: tuple[Axis, Axis, Axis], j_max: float,
                a_max: tuple[float, float, float]) -> tuple[Axis, Axis, Axis]:
    """Stretch every axis to the longest total time (PX4 ``timeSynchronization``); ``a_max``
    holds each axis' acceleration limit."""
    t0, t1, t2 = axes[0].total_s, axes[1].total_s, axes[2].total_s
    total = max(t0, t1, t2)
    if total <= _EPS:
        return axes
    longest = 0 if t0 == total else (1 if t1 == total else 2)
    a, b, c = (ax if i == longest or ax.total_s >= total
               else plan_in_time(ax, total, j_max, a_max[i]) for i, ax in enumerate(axes))
    return a, b, c
