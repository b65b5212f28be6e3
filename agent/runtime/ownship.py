"""The own UAV as the agent sees it: the vehicle's telemetry in the mission's ENU frame.

Every collaborator that asks where this UAV is, how fast it goes, whether it is at cruise
altitude or whether its telemetry can be trusted asks here, so that the geodesy and the
trust rules live in one place.

Resume: a process that was stopped (SIGSTOP, a long GC pause) sees stale telemetry for a moment
(MAVSDK delivers the queued samples first): for ``RESUME_SETTLE_S`` after a gap, and while the
vehicle link is down, the own telemetry is not trusted (no deviation check, no replan from the
own position).
"""

from __future__ import annotations

import math
import time

import pymap3d

from agent.autopilot.state import VehicleState
from agent.autopilot.vehicle import Vehicle
from agent.mission.config import Mission
from agent.runtime.clock import PlanClocks
from agent.runtime.events import EventLog
from agent.runtime.peers import OwnReport
from planners.flight_takeoff import predict_takeoff

__all__ = ["ALT_TOLERANCE_M", "Ownship"]

ALT_TOLERANCE_M = 1.5
"""At cruise altitude within this [m]."""
_CLIMB_M_S = 3.0
"""Climb rate assumed for the take-off (PX4 MPC_Z_VEL_MAX_UP) [m/s]."""
_SPOOL_UP_S = 3.0
"""From arming to leaving the ground, plus the vertical acceleration phases [s]."""
_ACCEL_M_S2 = 3.0
"""Horizontal acceleration assumed when a plan starts from a hover [m/s^2] (PX4 MPC_ACC_HOR)."""
RESUME_SETTLE_S = 1.0
"""After a pause of the event loop, own telemetry is not trusted for this long [s, wall]."""


class Ownship:
    """The own vehicle's state, converted, with the trust rules; ``vehicle`` is set once
    connected."""

    def __init__(self, uav: str, mission: Mission, clocks: PlanClocks, events: EventLog) -> None:
        self.me = uav
        self.mission = mission
        self.clocks = clocks
        self.events = events
        self.vehicle: Vehicle | None = None
        self._settle_until_s = -math.inf

    @property
    def state(self) -> VehicleState:
        """The latest telemetry (an empty state before the vehicle is connected)."""
        return self.vehicle.state if self.vehicle is not None else VehicleState()

    def enu(self, vs: VehicleState | None = None) -> tuple[float, float, float] | None:
        """Position (east, north, up) about the mission origin [m]; None without a fix."""
        vs = self.state if vs is None else vs
        if vs.position is None:
            return None
        o = self.mission.origin
        e, n, u = pymap3d.geodetic2enu(vs.position.lat, vs.position.lon, vs.position.alt,
                                       o.lat, o.lon, o.alt)
        return (float(e), float(n), float(u))

    def velocity_enu(self, vs: VehicleState | None = None) -> tuple[float, float, float]:
        """Velocity (east, north, up) [m/s]; zero without telemetry."""
        vs = self.state if vs is None else vs
        if vs.velocity_ned_m_s is None:
            return (0.0, 0.0, 0.0)
        vn, ve, vd = vs.velocity_ned_m_s
        return (float(ve), float(vn), float(-vd))

    def speed_m_s(self) -> float:
        """Horizontal speed [m/s]."""
        v = self.velocity_enu()
        return math.hypot(v[0], v[1])

    def cruising(self) -> bool:
        """In the air at cruise altitude."""
        vs = self.state
        return vs.in_air and vs.relative_altitude_m >= (
            self.mission.scene.cruise_altitude_m - ALT_TOLERANCE_M)

    def climb_s(self) -> float:
        """How long until the vehicle is at cruise altitude, if it is not yet [mission s]."""
        if self.vehicle is None:
            return 0.0
        vs = self.state
        cruise = self.mission.scene.cruise_altitude_m
        if vs.in_air and vs.relative_altitude_m >= cruise - ALT_TOLERANCE_M:
            return 0.0
        climbed = vs.relative_altitude_m if vs.in_air and math.isfinite(vs.relative_altitude_m) \
            else 0.0
        model = self.mission.scene.flight
        if model is not None and not vs.in_air:  # PX4's spool-up and take-off, as it flies them
            up = predict_takeoff(cruise, model).reached_s
            return up if math.isfinite(up) else 0.0
        if model is not None:  # the rest of the climb, at MPC_Z_V_AUTO_UP
            return max(0.0, cruise - climbed) / model.climb_m_s
        return max(0.0, cruise - climbed) / _CLIMB_M_S + (0.0 if vs.in_air else _SPOOL_UP_S)

    def spin_up_s(self) -> float:
        """How much later than from cruise speed a plan from a hover is flown [s]: v/(2a) on
        the constant-speed clock; none when plans are timed by the flight model, whose clock
        starts at the start command."""
        if self.mission.scene.flight is not None:
            return 0.0
        return self.mission.scene.speed_m_s / (2 * _ACCEL_M_S2)

    def position_age_s(self) -> float:
        """How old the latest position sample is [s, wall] (0 before the first)."""
        vs = self.state
        return max(0.0, time.monotonic() - vs.position_time_s) if vs.position_time_s > 0 \
            else 0.0

    def report(self) -> OwnReport:
        """What the vehicle says, for the own State and snapshot (:mod:`agent.runtime.link`)."""
        vs = self.state
        geo = (vs.position.lat, vs.position.lon, vs.position.alt) if vs.position is not None \
            else None
        battery = vs.battery_remaining_percent
        return OwnReport(
            position_enu=self.enu(vs) if self.vehicle is not None else None,
            velocity_enu=self.velocity_enu(vs), geodetic=geo,
            battery_fraction=0.0 if math.isnan(battery) else min(1.0, max(0.0, battery / 100)),
            vehicle_link_up=vs.link_ok, airborne=vs.in_air,
            position_age_s=self.position_age_s())

    def note_resume(self, gap_s: float) -> None:
        """The event loop was paused for ``gap_s`` (the process was stopped): distrust the
        telemetry for a moment."""
        self._settle_until_s = self.clocks.proto_now() + RESUME_SETTLE_S
        self.events.emit("resumed", gap_s=round(gap_s, 3))

    def telemetry_trusted(self) -> bool:
        """False while the vehicle link is down or just after a resume (stale samples)."""
        vs = self.state
        return self.vehicle is not None and vs.link_ok \
            and self.clocks.proto_now() >= self._settle_until_s
