"""Speed headroom: a plan's cruise speed must leave the vehicle room to catch up.

The pacer (:mod:`agent.runtime.pacer`) keeps a vehicle on its plan's clock by commanding more
than the plan's speed when it lags; the most it can command is what the airframe holds (the
flight model's steady limit, 9.6 m/s on PX4's SIH quadx at its 45-degree tilt limit) and the
mission's vehicle top speed. A plan at 10 m/s on SIH leaves nothing: a late vehicle stays late
until the deviation rule replans it (measured on real PX4: the first legs of paper-4uav at 10 m/s
made three deviation replans of 15.0-15.1 m). A mission may still plan that fast, e.g. for an
airframe whose model is not the default; it is warned, not refused.
"""

from __future__ import annotations

import math

from agent.mission.config import Mission
from planners.flight_model import top_speed_m_s

__all__ = ["HEADROOM_FRACTION", "headroom_warning"]

HEADROOM_FRACTION = 0.9
"""A cruise speed above this share of the top speed leaves too little to catch up with [1]."""


def headroom_warning(mission: Mission) -> str | None:
    """What to tell the operator when the cruise speed leaves too little headroom, else None."""
    speed = mission.scene.speed_m_s
    top = top_speed_m_s(mission.scene.flight, mission.agent.vehicle_max_speed_m_s)
    most = HEADROOM_FRACTION * top
    if speed <= most + 1e-9:
        return None
    advice = math.floor(most * 10.0) / 10.0
    return (f"cruise.speed_m_s: {speed:g} m/s leaves no headroom to catch up a late vehicle "
            f"(it holds at most {top:.2f} m/s); plan at {advice:.1f} m/s or less "
            f"({HEADROOM_FRACTION:g} of it), or late vehicles are replanned instead of paced")
