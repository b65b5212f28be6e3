"""Corners a multicopter can fly on time: a turn limit at every waypoint of a plan.

Plans are timed at one cruise speed (:class:`planners.scene.Trajectory`), but a vehicle flying a
waypoint mission turns with a bounded acceleration ``a``: it slows for the corner, swings wide
of it and falls behind the plan's clock. The project's ``sitl`` vehicle (PX4's defaults: 10 m/s,
3 m/s^2, 2 m acceptance radius) flying one corner between two 200 m legs from a hover, worst
distance from where the plan says it is (``tests/test_cornering.py`` flies it)::

    turn      0    15    30    45    60    75    90   120  [deg]
    off plan  4.0  4.0   4.0   7.9  12.8  18.1  22.7  29.3 [m]

The 4.0 m at any angle is the spin-up: started v/(2a) before the plan departs, as the agent
does, the vehicle is 4.2 m along when the plan leaves. Up to 30 degrees a corner adds nothing
measurable; beyond, the error grows by about 0.5 m per degree and eats the separation margin of
both vehicles. In the 20-UAV sim a UAV boxed in at its start was planned a 58-degree corner
40 m out, flew 15.5 m off its plan and came within 0.36 m of a peer. So a turn sharper than
``max_turn_deg`` is a violation of the cost, in metres: the excess angle [rad] times the turn
radius at cruise speed, ``v^2 / a`` (33 m at 10 m/s), the distance scale of the swing. The
first waypoint turns too when the vehicle is moving as the plan takes effect.
"""

from __future__ import annotations

import math

import numpy as np

from planners.geometry import FloatArray

__all__ = ["MAX_TURN_DEG", "turn_excess_m"]

MAX_TURN_DEG = 30.0
"""The sharpest turn at a waypoint a plan may have without a violation [deg] (table above)."""


def turn_excess_m(paths: FloatArray, velocity: FloatArray | None, speed_m_s: float,
                  accel_m_s2: float, max_turn_deg: float = MAX_TURN_DEG) -> FloatArray:
    """Summed turn beyond ``max_turn_deg`` of each polyline of a ``(..., k, 2)`` batch, as
    metres of swing: ``(...,)``.

    Args:
        paths: the polylines [m]; legs shorter than 1 mm carry no direction.
        velocity: the vehicle's horizontal velocity at the first waypoint ``(2,)`` [m/s], or
            None when it starts from a hover (no turn there).
        speed_m_s: cruise speed [m/s].
        accel_m_s2: the vehicle's horizontal acceleration [m/s^2].
        max_turn_deg: the turn that costs nothing [deg].
    """
    d = np.diff(np.asarray(paths, dtype=np.float64), axis=-2)
    if velocity is not None and float(np.hypot(*velocity)) > 1.0:
        head = np.broadcast_to(np.asarray(velocity, dtype=np.float64),
                               (*d.shape[:-2], 1, 2))
        d = np.concatenate((head, d), axis=-2)
    norm = np.linalg.norm(d, axis=-1)
    ok = norm > 1e-3
    unit = np.divide(d, norm[..., None], out=np.zeros_like(d), where=ok[..., None])
    cos = np.einsum("...kc,...kc->...k", unit[..., :-1, :], unit[..., 1:, :])
    cos = np.where(ok[..., :-1] & ok[..., 1:], np.clip(cos, -1.0, 1.0), 1.0)
    excess = np.maximum(np.arccos(cos) - math.radians(max_turn_deg), 0.0)
    return np.asarray(excess.sum(axis=-1) * speed_m_s * speed_m_s / accel_m_s2)
