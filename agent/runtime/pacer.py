"""Schedule keeping in flight: speed commands that bring the vehicle back onto its plan's clock.

Plans are timed as PX4 flies them (``planners.timing``), but a vehicle still drifts off the
clock: a late start, a gust, a model error. A lag along the path is fixed by a speed command
(PX4 follows DO_CHANGE_SPEED within about 0.3 s); nothing but a new plan fixes a cross-track
error (``FlightWatch``'s deviation rule). :class:`Pacer` reads where the vehicle is on its
plan (``planners.tracking.progress``) and commands ``catch_up_speed``: the plan's speed plus
what closes the lag within 10 s, never below 0.4 of it and never above what the airframe
holds (the flight model's steady limit and the mission's vehicle top speed). A vehicle ahead
of its plan slows down; one behind speeds up only where that limit leaves headroom above the
plan's speed (none at 10 m/s on SIH, whose tilt limit holds 9.6 m/s: plan at 8 m/s to keep
some). PX4 applies each item's own speed again at every waypoint, so the command is renewed.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

from planners.flight_model import FlightModel, top_speed_m_s
from planners.scene import Trajectory
from planners.tracking import Pace, catch_up_speed, progress

__all__ = ["COMMAND_EVERY_S", "Pacer"]

COMMAND_EVERY_S = 1.0
"""Shortest wall time between two speed commands [s]."""
_CHANGE_M_S = 0.3
"""A new command only when it differs by this much from the last (or a waypoint passed) [m/s]."""


@dataclass
class Pacer:
    """The speed command for the own plan now; remembers what it last commanded."""

    top_m_s: float
    """The fastest the vehicle holds [m/s]."""
    pace: Pace = field(default_factory=Pace)
    commanded_m_s: float = math.nan
    commanded_at_s: float = -math.inf
    """When it last commanded [s, wall]."""
    waypoints_seen: int = 0

    @classmethod
    def of(cls, model: FlightModel | None, vehicle_max_m_s: float) -> Pacer:
        return cls(top_m_s=top_speed_m_s(model, vehicle_max_m_s))

    def command(self, plan: Trajectory, position: tuple[float, float], plan_now_s: float,
                waypoints_passed: int) -> float | None:
        """The speed to command now, or None (no change worth a command yet)."""
        now = time.monotonic()
        if now - self.commanded_at_s < COMMAND_EVERY_S or plan_now_s < plan.depart_s:
            return None
        prog = progress(plan, position, plan_now_s)
        want = catch_up_speed(prog, plan.speed_m_s, max(self.top_m_s, plan.speed_m_s),
                              self.pace)
        renewed = waypoints_passed != self.waypoints_seen  # PX4 reset it at the waypoint
        if not renewed and (abs(want - self.commanded_m_s) < _CHANGE_M_S
                            or (math.isnan(self.commanded_m_s)
                                and abs(want - plan.speed_m_s) < _CHANGE_M_S)):
            return None
        self.commanded_m_s, self.commanded_at_s = want, now
        self.waypoints_seen = waypoints_passed
        return want
