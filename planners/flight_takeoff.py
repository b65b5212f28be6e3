"""A mission started on the ground: how long PX4 takes to spool up and climb to the first item.

Part of the flight model (``planners.flight_model``), fitted to the recordings of real PX4: from
the start command PX4 waits about 4 s (spool-up and ramp), climbs at MPC_TKO_SPEED below
MPC_LAND_ALT1, then at MPC_Z_V_AUTO_UP, and slows into the altitude along its own limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planners.flight_model import DEFAULT_MODEL, FlightModel, speed_from_distance_at
from planners.geometry import FloatArray

__all__ = ["TakeoffPrediction", "predict_takeoff"]


@dataclass(frozen=True, eq=False)
class TakeoffPrediction:
    """A mission started on the ground: arm, spool up, climb vertically to the first item."""

    climb_start_s: float
    """When the vehicle leaves the ground, after the start command [s]."""
    reached_s: float
    """When PX4 reports the climb done (within NAV_MC_ALT_RAD of the altitude) [s]."""
    times_s: FloatArray
    """(m,) times of the climb profile [s]."""
    up_m: FloatArray
    """(m,) heights above the take-off point [m]."""



def predict_takeoff(altitude_m: float, model: FlightModel = DEFAULT_MODEL,
                    armed_before_s: float = 0.0) -> TakeoffPrediction:
    """A mission started on the ground, armed together with the start (or ``armed_before_s``
    earlier): the spool-up and take-off ramp, the climb at MPC_TKO_SPEED below
    MPC_LAND_ALT1, then at MPC_Z_V_AUTO_UP, slowing into the altitude along PX4's limit.

    Args:
        altitude_m: the first item's height above the take-off point [m].
        model: the flight model.
        armed_before_s: how long before the start command the vehicle was armed [s].
    """
    m = model
    spool = min(1.0, m.takeoff_delay_s)
    start = max(m.takeoff_delay_s - spool, m.takeoff_delay_s - armed_before_s)
    slow_v = m.takeoff_speed_m_s
    ramp_a = slow_v / 3.0  # MPC_TKO_SPEED / MPC_TKO_RAMP_T
    ts: list[float] = [0.0, start]
    zs: list[float] = [0.0, 0.0]
    t, z, v = start, 0.0, 0.0
    dt = 0.1
    accept = max(altitude_m - m.alt_accept_m, 0.0)
    reached = math.nan
    while z < altitude_m - 0.05 and t < start + 600.0:
        slow = z < m.takeoff_slow_alt_m
        cap = slow_v if slow else m.climb_m_s
        acc = ramp_a if slow else m.climb_accel_m_s2
        v_lim = min(cap, speed_from_distance_at(altitude_m - z, 0.0, m.climb_accel_m_s2,
                                                m.jerk_m_s3))
        v = min(v + acc * dt, v_lim) if v < v_lim else v_lim
        z += v * dt
        t += dt
        ts.append(t)
        zs.append(min(z, altitude_m))
        if math.isnan(reached) and z >= accept:
            reached = t + m.vert_lag_s
    ts_arr = np.array(ts) + np.concatenate(([0.0, 0.0], np.full(len(ts) - 2, m.vert_lag_s)))
    return TakeoffPrediction(start, float(reached), ts_arr, np.array(zs))
