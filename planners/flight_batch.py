"""When each point of a swarm of candidate paths is reached: :func:`planners.flight_predict.predict`
in closed form over ``(n, k, 2)`` paths at once, for the particle swarm's cost.

The same ingredients as the one-path predictor (its module says which), with each corner's
arrival speed taken as the steady speed and the speed-up losses added leg by leg, within
``tests/test_flight_predict.py``'s tolerance of :func:`~planners.flight_predict.predict`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from planners.flight_model import DEFAULT_MODEL, FlightModel
from planners.flight_predict import _b, _steady
from planners.geometry import FloatArray

__all__ = ["waypoint_times"]


def waypoint_times(paths: ArrayLike, speed_m_s: float, accept_radius_m: float = 2.0,
                   start_velocity: ArrayLike | None = None, model: FlightModel = DEFAULT_MODEL,
                   first_leg_speed_m_s: float | None = None) -> FloatArray:
    """When each point of each path is reached, for a swarm of candidate paths at once.

    The closed-form version of :func:`predict` for ``(n, k, 2)`` paths (the PSO cost): each
    corner's arrival speed is taken as the steady speed, so the corners' losses add up leg by
    leg without a loop over the paths.

    Args:
        paths: ``(n, k, 2)`` (or ``(k, 2)``) ENU points [m]; point 0 is where the vehicle is at
            the start command, the others are the mission's items in order.
        speed_m_s: every item's speed [m/s].
        accept_radius_m: every item's acceptance radius [m].
        start_velocity: the vehicle's horizontal velocity at the start ``(2,)`` [m/s]; None: a
            hover.
        model: the flight model.
        first_leg_speed_m_s: the speed PX4 flies the first leg at (None: the item speed).

    Returns:
        ``(n, k)`` times [s] since the start command (0 for point 0).
    """
    p = np.asarray(paths, dtype=np.float64)[..., :2]
    single = p.ndim == 2
    if single:
        p = p[None]
    n, k = p.shape[0], p.shape[1]
    out = np.zeros((n, k))
    if k < 2:
        return out[0] if single else out
    m = model
    r = accept_radius_m
    first = speed_m_s if first_leg_speed_m_s is None else first_leg_speed_m_s
    cap = m.steady_speed_limit_m_s
    w_item = min(_steady(speed_m_s, m), cap)
    w_first = min(_steady(first, m), cap)
    dx, dy = p[:, 1:, 0] - p[:, :-1, 0], p[:, 1:, 1] - p[:, :-1, 1]
    seg = np.sqrt(dx * dx + dy * dy)  # (n, k-1)
    turn = np.zeros((n, k))
    cut = np.zeros((n, k))
    if k >= 3:
        nu, nw = seg[:, :-1], seg[:, 1:]
        ok = (nu > r) & (nw > 1e-3)  # a point reached from within its radius is no corner
        prod = np.where(ok, nu * nw, 1.0)
        cos = (dx[:, :-1] * dx[:, 1:] + dy[:, :-1] * dy[:, 1:]) / prod
        turn[:, 1:-1] = np.where(ok, np.arccos(np.clip(cos, -1.0, 1.0)), 0.0)
        cut[:, 1:-1] = np.minimum(np.minimum(m.corner_cut * r, 0.5 * nu), 0.5 * nw)
    tan_half = np.tan(0.5 * turn)
    bent = turn > 1e-6
    safe_tan = np.where(bent, tan_half, 1.0)
    arc = np.where(bent, cut * turn / safe_tan, 2.0 * cut)
    back = np.minimum(r, seg)
    legs = seg - back
    if k >= 3:
        legs[:, 1:] += back[:, :-1] - (2.0 * cut[:, 1:-1] - arc[:, 1:-1])
    legs = np.maximum(legs, 0.0)  # (n, k-1): leg j-1 ends at point j's switch
    a = m.accel_m_s2
    b = _b(m)
    # PX4's planned speed at each point: the corner's circle, a stop at the next point, cruise
    corner = np.where(bent, np.sqrt(m.turn_gain * a * r / safe_tan), np.inf)
    after = np.zeros((n, k))
    after[:, :-1] = 0.5 * (-b + np.sqrt(b * b + 8.0 * a * seg))
    plan = np.minimum(corner, after)
    plan[:, 1] = np.minimum(plan[:, 1], min(first, m.max_speed_m_s))
    plan[:, 2:] = np.minimum(plan[:, 2:], min(speed_m_s, m.max_speed_m_s))
    plan[:, -1] = 0.0
    d_off = r + m.brake_offset_m
    v_plan = np.maximum(0.5 * (-b + np.sqrt(b * b + 4.0 * (2.0 * a * d_off + plan * plan))), plan)
    # arrival at point j at the steady speed of the leg into it
    w_arr = np.full((n, k), w_item)
    w_arr[:, :2] = w_first
    w = w_arr[:, 1:]  # index j-1: the leg into point j
    braked = w_arr > v_plan
    v_lo = np.maximum(v_plan, 1e-3)
    v_hi = np.maximum(w_arr, v_lo)
    t_b = (v_hi - v_lo) / a + b / (2.0 * a) * np.log(v_hi / v_lo)
    v_eff = np.where(braked, w_arr - (w_arr - v_plan) * (1.0 - np.exp(-t_b / m.pass_lag_s)),
                     w_arr)
    # time lost slowing from w to v_eff along the limit, against cruising on at w
    v_lo2 = np.maximum(v_eff, 1e-3)
    v_hi2 = np.maximum(w_arr, v_lo2)
    d_b = (v_hi2 * v_hi2 + b * v_hi2 - v_lo2 * v_lo2 - b * v_lo2) / (2.0 * a)
    t_bb = (v_hi2 - v_lo2) / a + b / (2.0 * a) * np.log(v_hi2 / v_lo2)
    brake_loss = np.where(braked, t_bb - d_b / w_arr, 0.0)
    # each leg starts a speed-up from the speed at its start (a hover or the corner's apex)
    u = np.empty((n, k - 1))
    u[:, 0] = _start_speed_batch(p, start_velocity)
    apex = v_eff[:, 1:-1] * np.cos(0.5 * turn[:, 1:-1]) ** m.turn_dip
    u[:, 1:] = apex
    hold = np.zeros((n, k - 1))
    hold[:, 1:] = m.turn_delay_s_per_rad * turn[:, 1:-1]
    # a leg that did not need to slow down continues the speed-up it is in: its loss is the
    # part of that speed-up's loss which falls on it (restart = where a speed-up begins)
    restart = np.ones((n, k - 1), dtype=bool)
    restart[:, 1:] = braked[:, 1:-1] | (apex < v_eff[:, 1:-1] - 0.05) | (w[:, 1:] != w[:, :-1])
    owner = np.maximum.accumulate(np.where(restart, np.arange(k - 1), 0), axis=1)
    s_cum = np.cumsum(legs, axis=1)  # distance at the end of each leg
    s_start = s_cum - legs
    rows = np.arange(n)[:, None]
    dist = s_cum - s_start[rows, owner]
    u_own, w_own, hold_own = u[rows, owner], w[rows, owner], hold[rows, owner]
    tau = dist / w_own
    for _ in range(2):  # tau = (dist + lost(tau)) / w: a fixed point, fast to converge
        tau = (dist + _lost(tau, u_own, w_own, hold_own, m)) / w_own
    end_lost = _lost(tau, u_own, w_own, hold_own, m)
    start_lost = np.zeros((n, k - 1))
    start_lost[:, 1:] = np.where(restart[:, 1:], 0.0, end_lost[:, :-1])
    leg_time = (legs + end_lost - start_lost) / w + brake_loss[:, 1:]
    out[:, 1:] = np.cumsum(leg_time, axis=1)
    return out[0] if single else out


def _lost(tau: FloatArray, u: FloatArray, w: FloatArray, hold: FloatArray,
          m: FlightModel) -> FloatArray:
    """Distance a speed-up from ``u`` to ``w`` (after holding ``u`` for ``hold``) has lost
    against flying at ``w``, ``tau`` after it began."""
    c, td, tc = m.creep_share, m.ramp_delay_s, m.creep_time_s
    dw = w - u
    held = np.minimum(tau, hold)
    tau = np.maximum(tau - hold, 0.0)
    tf = np.maximum((1.0 - c) * np.abs(dw) / m.ramp_accel_m_s2, 1e-6)
    x = np.maximum(tau - td, 0.0)
    r1 = np.minimum(x, tf)
    ramp_gain = r1 * r1 / (2.0 * tf) + np.maximum(x - tf, 0.0)
    y = np.maximum(x - tf, 0.0)
    creep_gain = y - tc * (1.0 - np.exp(-y / tc))
    return np.asarray(dw * (held + tau - (1.0 - c) * ramp_gain - c * creep_gain))


def _start_speed_batch(p: FloatArray, start_velocity: ArrayLike | None) -> FloatArray:
    n = p.shape[0]
    if start_velocity is None:
        return np.zeros(n)
    v = np.broadcast_to(np.asarray(start_velocity, dtype=np.float64)[..., :2], (n, 2))
    d = p[:, 1] - p[:, 0]
    nd = np.linalg.norm(d, axis=1)
    along = np.einsum("ni,ni->n", v, d) / np.where(nd > 1e-6, nd, 1.0)
    return np.asarray(np.where(nd > 1e-6, np.maximum(along, 0.0), np.linalg.norm(v, axis=1)))
