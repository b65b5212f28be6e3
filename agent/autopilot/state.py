"""The vehicle as the agent sees it: immutable telemetry snapshots, and what MAVSDK's samples
change in them.

Pure: the adapter (:mod:`agent.autopilot.vehicle`, the only module that imports ``mavsdk``)
passes MAVSDK's sample objects in and publishes the changes; nothing here needs the library,
only the samples' attributes.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

from agent.autopilot.mission_items import GeoPoint

__all__ = [
    "UploadReport",
    "VehicleState",
    "battery_changes",
    "health_changes",
    "home_changes",
    "position_changes",
    "velocity_changes",
]


@dataclass(frozen=True)
class VehicleState:
    """The latest telemetry of one vehicle: an immutable snapshot, replaced on every change."""

    link_ok: bool = False
    """MAVSDK connected and the autopilot's heartbeat fresh."""
    connected: bool = False
    """MAVSDK's own connection state (its heartbeat timeout is about 3 s)."""
    last_heartbeat_s: float = -math.inf
    """``time.monotonic()`` of the autopilot's last heartbeat [s]."""
    position: GeoPoint | None = None
    """Latest global position (altitude AMSL) or None before the first fix."""
    relative_altitude_m: float = math.nan
    """Altitude above home [m]."""
    position_time_s: float = -math.inf
    """``time.monotonic()`` when the latest position sample arrived [s]."""
    velocity_ned_m_s: tuple[float, float, float] | None = None
    """Velocity north, east, down [m/s]."""
    home: GeoPoint | None = None
    """Home position (altitude AMSL)."""
    mission_current: int = 0
    """MAVSDK mission index being flown (== total once the mission is complete)."""
    mission_total: int = 0
    """MAVSDK mission item count of the vehicle's mission."""
    flight_mode: str = "UNKNOWN"
    """MAVSDK FlightMode name: HOLD, MISSION, RETURN_TO_LAUNCH, ..."""
    battery_remaining_percent: float = math.nan
    """Battery remaining [%]."""
    armed: bool = False
    in_air: bool = False
    global_position_ok: bool = False
    home_position_ok: bool = False
    armable: bool = False
    version: int = 0
    """Incremented on every change; lets waiters tell snapshots apart."""

    def heartbeat_age_s(self, now_s: float | None = None) -> float:
        """Seconds since the autopilot's last heartbeat (``inf`` before the first)."""
        return (time.monotonic() if now_s is None else now_s) - self.last_heartbeat_s

    @property
    def ready(self) -> bool:
        """Ready to fly a mission: position and home known, and armable or already armed."""
        known = self.position is not None and self.home is not None
        healthy = self.global_position_ok and self.home_position_ok
        return known and healthy and (self.armable or self.armed)

    @property
    def mission_complete(self) -> bool:
        """The vehicle finished its mission (MAVSDK reports current == total)."""
        return self.mission_total > 0 and self.mission_current >= self.mission_total


@dataclass(frozen=True)
class UploadReport:
    """How an accepted upload went."""

    items: int
    """MAVSDK mission items sent."""
    attempts: int
    """Upload calls made (more than one when MAVSDK answered BUSY)."""
    duration_s: float
    """Wall time from the first attempt to the vehicle's acceptance [s]."""
    accepted_monotonic_s: float
    """``time.monotonic()`` when the vehicle accepted it [s]."""
    current_item_forced: bool = False
    """In flight: PX4 did not restart at item 0 by itself and the adapter set it."""


def position_changes(p: Any) -> dict[str, Any]:
    """A MAVSDK ``Position`` sample, arrived now."""
    return {
        "position": GeoPoint(lat=float(p.latitude_deg), lon=float(p.longitude_deg),
                             alt=float(p.absolute_altitude_m)),
        "relative_altitude_m": float(p.relative_altitude_m),
        "position_time_s": time.monotonic(),
    }


def velocity_changes(v: Any) -> dict[str, Any]:
    """A MAVSDK ``VelocityNed`` sample."""
    return {"velocity_ned_m_s": (float(v.north_m_s), float(v.east_m_s), float(v.down_m_s))}


def home_changes(h: Any) -> dict[str, Any]:
    """A MAVSDK home ``Position``."""
    return {"home": GeoPoint(lat=float(h.latitude_deg), lon=float(h.longitude_deg),
                             alt=float(h.absolute_altitude_m))}


def battery_changes(b: Any) -> dict[str, Any]:
    """A MAVSDK ``Battery`` sample."""
    return {"battery_remaining_percent": float(b.remaining_percent)}


def health_changes(h: Any) -> dict[str, Any]:
    """A MAVSDK ``Health`` sample."""
    return {"global_position_ok": bool(h.is_global_position_ok),
            "home_position_ok": bool(h.is_home_position_ok),
            "armable": bool(h.is_armable)}
