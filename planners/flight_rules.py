"""PX4's waypoint-speed rule, vectorised: a swarm of candidate paths ``(n, k, 2)`` in one call.

The same rule as :func:`planners.flight_model.speed_limit_at` (PX4 ``TrajMath.hpp``,
``TrajectoryConstraints.hpp``) on arrays, for the planners; the simulated vehicle uses the float
version. Points are ``(..., 2)`` ENU [m], broadcast over the leading axes.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from planners.flight_model import DEFAULT_MODEL, FlightModel
from planners.geometry import FloatArray

__all__ = ["entry_speed", "passing_speeds", "speed_from_distance", "speed_limit", "turn_speed"]


def _arr(x: ArrayLike) -> FloatArray:
    return np.asarray(x, dtype=np.float64)


def speed_from_distance(distance_m: ArrayLike, final_speed_m_s: ArrayLike, accel_m_s2: float,
                        jerk_m_s3: float) -> FloatArray:
    """The largest speed from which a vehicle slows to ``final_speed_m_s`` within
    ``distance_m`` (PX4 ``TrajMath.hpp`` ``computeMaxSpeedFromDistance``) [m/s].

    PX4 assumes a constant deceleration ``a`` that starts only after a delay of ``2 a / j``
    (the time to swing the acceleration round at jerk ``j``), which gives
    ``v**2 + (4 a**2 / j) v = 2 a d + v_f**2``; the result is never below ``v_f``.
    """
    d = np.maximum(_arr(distance_m), 0.0)
    vf = _arr(final_speed_m_s)
    b = 4.0 * accel_m_s2 * accel_m_s2 / jerk_m_s3
    v = 0.5 * (-b + np.sqrt(b * b + 4.0 * (2.0 * accel_m_s2 * d + vf * vf)))
    return np.asarray(np.maximum(v, vf))


def turn_speed(turn_rad: ArrayLike, accel_m_s2: float, radius_m: ArrayLike) -> FloatArray:
    """The speed PX4 plans for a corner that turns by ``turn_rad`` [m/s].

    PX4 (``computeMaxSpeedInWaypoint``) fits a circle tangent to both legs at the acceptance
    radius ``R`` and allows a centripetal acceleration ``a`` on it: ``v = sqrt(a R tan(alpha/2))``
    with ``alpha = pi - turn`` the angle between the legs. A straight line allows any speed
    (PX4 clamps alpha just below pi; here the result is infinite), a U-turn none.
    """
    alpha = np.pi - np.clip(_arr(turn_rad), 0.0, np.pi)
    with np.errstate(over="ignore", invalid="ignore"):
        tan_half = np.where(alpha >= np.pi - 1e-9, np.inf, np.tan(alpha / 2.0))
        return np.asarray(np.sqrt(accel_m_s2 * _arr(radius_m) * tan_half))


def _turn_angle(a: FloatArray, b: FloatArray, c: FloatArray) -> FloatArray:
    """Turn [rad] at ``b`` from the direction a->b to b->c; 0 where a leg has no length."""
    u = b - a
    w = c - b
    nu = np.linalg.norm(u, axis=-1)
    nw = np.linalg.norm(w, axis=-1)
    ok = (nu > 1e-3) & (nw > 1e-3)
    cos = np.einsum("...i,...i->...", u, w) / np.where(ok, nu * nw, 1.0)
    return np.where(ok, np.arccos(np.clip(cos, -1.0, 1.0)), 0.0)


def entry_speed(start: ArrayLike, target: ArrayLike, nxt: ArrayLike, exit_speed_m_s: ArrayLike,
                radius_m: ArrayLike, cruise_m_s: ArrayLike,
                model: FlightModel = DEFAULT_MODEL) -> FloatArray:
    """The largest speed at ``start`` on the way to ``target``, then ``nxt`` (PX4
    ``TrajectoryConstraints.hpp`` ``computeStartXYSpeedFromWaypoints``) [m/s].

    The speed allowed at ``target`` is the corner speed (:func:`turn_speed` with
    MPC_XY_TRAJ_P * MPC_ACC_HOR and the target's acceptance radius), capped by ``exit_speed``
    (what is allowed after it) and the cruise speed; it is 0 when ``nxt`` is ``target`` or
    within the acceptance radius of it (stop there). Points are ``(..., 2)`` [m], broadcast.
    """
    s, t, n = _arr(start)[..., :2], _arr(target)[..., :2], _arr(nxt)[..., :2]
    r = _arr(radius_m)
    cruise = np.minimum(_arr(cruise_m_s), model.max_speed_m_s)
    d_next = np.linalg.norm(t - n, axis=-1)
    corner = turn_speed(_turn_angle(s, t, n), model.turn_gain * model.accel_m_s2, r)
    at_target = np.minimum(np.minimum(corner, _arr(exit_speed_m_s)), cruise)
    at_target = np.where((d_next > 1e-3) & (d_next >= r), at_target, 0.0)
    d = np.linalg.norm(s - t, axis=-1)
    return np.asarray(np.minimum(cruise, speed_from_distance(d, at_target, model.accel_m_s2,
                                                             model.jerk_m_s3)))


def speed_limit(position: ArrayLike, target: ArrayLike, nxt: ArrayLike, radius_m: ArrayLike,
                cruise_m_s: ArrayLike, model: FlightModel = DEFAULT_MODEL) -> FloatArray:
    """The speed PX4's setpoint may have at ``position`` flying to ``target`` then ``nxt``
    (``computeXYSpeedFromWaypoints<3>``): it looks two waypoints ahead, and plans to stop at
    ``nxt`` (the navigator's triplet holds no more) [m/s]."""
    exit_speed = entry_speed(target, nxt, nxt, 0.0, radius_m, cruise_m_s, model)
    return entry_speed(position, target, nxt, exit_speed, radius_m, cruise_m_s, model)


def passing_speeds(points: ArrayLike, cruise_m_s: ArrayLike, radius_m: ArrayLike,
                   model: FlightModel = DEFAULT_MODEL) -> FloatArray:
    """The speed PX4 plans at each vertex of polylines ``(..., k, 2)`` [m/s], ``(..., k)``.

    Vertex 0 is the start (its speed is not planned: 0 here) and the last vertex a stop (0);
    every other vertex gets the corner speed for its turn, capped by the speed from which the
    vehicle can still stop at the vertex after it, and by the cruise speed.
    """
    p = _arr(points)[..., :2]
    k = p.shape[-2]
    out = np.zeros(p.shape[:-1])
    if k < 3:
        return out
    prev, here, nxt = p[..., :-2, :], p[..., 1:-1, :], p[..., 2:, :]
    cruise = _arr(cruise_m_s)[..., None] if np.ndim(cruise_m_s) else _arr(cruise_m_s)
    radius = _arr(radius_m)[..., None] if np.ndim(radius_m) else _arr(radius_m)
    exit_speed = entry_speed(here, nxt, nxt, 0.0, radius, cruise, model)
    corner = turn_speed(_turn_angle(prev, here, nxt), model.turn_gain * model.accel_m_s2, radius)
    v = np.minimum(np.minimum(corner, exit_speed), np.minimum(cruise, model.max_speed_m_s))
    d_next = np.linalg.norm(nxt - here, axis=-1)
    out[..., 1:-1] = np.where(d_next >= radius, v, 0.0)
    return out
