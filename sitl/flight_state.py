"""The vehicle's flight state and configuration (``sitl.flight`` steps and commands them).

Frozen data only: which phase the vehicle is in, its mission and where it is on it, the fault
knobs, and the body's kinematic state; the logic is in :mod:`sitl.flight`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum, IntEnum

from planners.flight_model import DEFAULT_MODEL, FlightModel
from sitl.kinematics import CALM, Body, Disturbance
from sitl.mission import PlanItem
from sitl.modes import FlightMode, LandedState, MissionState

__all__ = ["FlightConfig", "FlightState", "Phase", "Point3", "Result"]

Point3 = tuple[float, float, float]
"""(east, north, up) [m] in the local frame."""


class Result(IntEnum):
    """MAV_RESULT, as COMMAND_ACK carries it."""

    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4


class Phase(Enum):
    """Sub-phase of the current mode."""

    IDLE = "idle"
    CLIMB = "climb"
    """Vertical climb (mission start on the ground, RTL climb)."""
    FLY = "fly"
    HOLD = "hold"
    """Hovering at a reached item until ``hold_until_s``."""
    RETURN = "return"
    DESCEND = "descend"


@dataclass(frozen=True)
class FlightConfig:
    """Vehicle parameters (PX4 names and defaults)."""

    model: FlightModel = DEFAULT_MODEL
    """PX4's parameters and the airframe's (the planners' flight model)."""
    cruise_speed_m_s: float = 5.0
    """Speed of missions until a DO_CHANGE_SPEED, and of RTL (MPC_XY_CRUISE) [m/s]."""
    takeoff_alt_m: float = 2.5
    """Take-off altitude above home (MIS_TAKEOFF_ALT) [m]."""
    rtl_alt_m: float = 30.0
    """Return altitude above home (RTL_RETURN_ALT) [m]."""
    land_speed_m_s: float = 0.7
    """Final descent rate (MPC_LAND_SPEED) [m/s]."""
    land_alt1_m: float = 10.0
    """Below this height the descent slows down (MPC_LAND_ALT1) [m]."""
    land_alt2_m: float = 5.0
    """Below this height the descent is at land speed (MPC_LAND_ALT2) [m]."""
    disarm_land_s: float = 2.0
    """Auto-disarm after landing (COM_DISARM_LAND) [s]."""
    disarm_preflight_s: float = 10.0
    """Auto-disarm when armed but not taking off (COM_DISARM_PRFLT) [s]."""
    flight_time_s: float = 1500.0
    """Hover time of a full battery [s]."""


@dataclass(frozen=True)
class FlightState:
    """Everything that evolves in flight; replaced, never mutated."""

    t_s: float = 0.0
    """Simulated time [s] on the shared clock."""
    body: Body = field(default_factory=Body)
    """Kinematic state."""
    config: FlightConfig = field(default_factory=FlightConfig)
    """Parameters."""
    armed: bool = False
    mode: FlightMode = FlightMode.LOITER
    landed: LandedState = LandedState.ON_GROUND
    phase: Phase = Phase.IDLE
    target: Point3 = (0.0, 0.0, 0.0)
    """Hold, take-off, land or return target of the current mode [m]."""
    speed_m_s: float = 5.0
    """Current cruise speed [m/s]."""
    home: Point3 = (0.0, 0.0, 0.0)
    """Home position, set at boot and on arming [m]."""
    plan: tuple[PlanItem, ...] = ()
    """The loaded mission."""
    mission_id: int = 0
    """CRC of the loaded mission."""
    current_seq: int = 0
    """MAVLink index of the current item."""
    started: bool = False
    """The mission has been started since it was loaded."""
    started_at_s: float = math.nan
    """When the mission was last started or resumed (or, flying one, a new one loaded) [s]."""
    complete: bool = False
    hold_until_s: float = 0.0
    """End of the hover at a reached item [s]."""
    reached_seq: int = -1
    """MAVLink index last reported as reached (-1: none yet)."""
    reached_count: int = 0
    """Number of reached events so far, so observers see repeats of the same index."""
    armed_at_s: float = 0.0
    landed_at_s: float | None = None
    """Touchdown time of the last landing, None when not landed from a flight [s]."""
    mode_before_rtl: FlightMode = FlightMode.LOITER
    battery_pct: float = 100.0
    """Remaining battery [%]."""
    gps_ok: bool = True
    disturbance: Disturbance = CALM
    """Timing faults of the airframe: speed factor and steady wind."""
    leg_from: Point3 | None = None
    """Where the leg to the current item began (the previous item, or the position where the
    item became current): the line PX4 rejoins after a turn."""
    mission_speed_m_s: float = math.nan
    """Speed of the last DO_CHANGE_SPEED item run in this mission, replayed when the mission is
    resumed (PX4 ``replayCachedSpeedChangeItems``); NaN: none yet [m/s]."""
    climb_at_s: float = 0.0
    """A take-off from the ground starts climbing at this time (spool-up, take-off ramp) [s]."""

    @property
    def in_air(self) -> bool:
        """True unless on the ground."""
        return self.landed is not LandedState.ON_GROUND

    @property
    def mission_state(self) -> MissionState:
        """MISSION_CURRENT.mission_state as PX4 reports it."""
        if not self.plan:
            return MissionState.NO_MISSION
        if self.complete:
            return MissionState.COMPLETE
        if self.mode is FlightMode.MISSION:
            return MissionState.ACTIVE
        return MissionState.PAUSED if self.started else MissionState.NOT_STARTED

    @property
    def prearm_ok(self) -> bool:
        """PX4's pre-arm checks: GPS, battery, and a mission when in MISSION mode."""
        if not self.gps_ok or self.battery_pct <= 0.0:
            return False
        return not (self.mode is FlightMode.MISSION and not self.plan)
