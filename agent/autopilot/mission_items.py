"""Trajectory -> mission items, and back: the pure geodesy between the planner and the autopilot.

The planner works in local ENU metres about the mission origin; PX4 flies WGS-84 waypoints with
altitudes relative to its home. This module converts one into the other with pymap3d (exact
inverse pairs ``enu2geodetic`` / ``geodetic2enu``), and models what the MAVLink wire does to the
numbers (latitude and longitude as integer 1e-7 degrees, altitude as float32), so that the safety
gate can check the very numbers the vehicle will fly, and a downloaded mission can be compared
with what was sent.

Altitudes: ``up`` of a waypoint is metres above the origin's altitude (AMSL); the mission item's
``relative_altitude_m`` is metres above the vehicle's home, so ``home_amsl_m`` is needed when the
UAV takes off from a place higher or lower than the origin (it defaults to the origin's altitude).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import pymap3d
from numpy.typing import NDArray

from planners.scene import Trajectory

__all__ = [
    "DEFAULT_ACCEPTANCE_RADIUS_M",
    "GeoPoint",
    "GeodeticOrigin",
    "MissionItemSpec",
    "as_transmitted",
    "items_to_enu",
    "mission_differences",
    "trajectory_to_items",
]

DEFAULT_ACCEPTANCE_RADIUS_M = 2.0
"""Radius around a waypoint within which PX4 counts it as reached [m]."""

_DEG_E7 = 1e7


class GeodeticOrigin(Protocol):
    """Anything with a WGS-84 position: the mission origin (``agent.mission.config.Origin``)
    fits."""

    @property
    def lat(self) -> float: ...
    @property
    def lon(self) -> float: ...
    @property
    def alt(self) -> float: ...


@dataclass(frozen=True)
class GeoPoint:
    """A WGS-84 position."""

    lat: float
    """Latitude [deg]."""
    lon: float
    """Longitude [deg]."""
    alt: float
    """Altitude AMSL [m]."""


@dataclass(frozen=True)
class MissionItemSpec:
    """One waypoint as the autopilot gets it; field names follow MAVSDK's MissionItem."""

    latitude_deg: float
    """Latitude [deg]."""
    longitude_deg: float
    """Longitude [deg]."""
    relative_altitude_m: float
    """Altitude above the vehicle's home [m]."""
    speed_m_s: float
    """Ground speed towards this waypoint and after it [m/s]."""
    acceptance_radius_m: float
    """Distance within which the waypoint counts as reached [m]."""
    is_fly_through: bool
    """True: pass through without stopping; False: stop at it (the final waypoint)."""


def trajectory_to_items(
    trajectory: Trajectory,
    origin: GeodeticOrigin,
    *,
    home_amsl_m: float | None = None,
    acceptance_radius_m: float = DEFAULT_ACCEPTANCE_RADIUS_M,
) -> tuple[MissionItemSpec, ...]:
    """Mission items for every waypoint of ``trajectory``, first (start) to last (target).

    Args:
        trajectory: ENU waypoints [m] about ``origin`` and the cruise speed.
        origin: the mission origin the ENU frame is anchored at.
        home_amsl_m: the vehicle's home altitude AMSL [m]; defaults to ``origin.alt``.
        acceptance_radius_m: PX4's acceptance radius for every waypoint [m].

    Returns:
        One item per waypoint; every item but the last is fly-through.
    """
    home_m = origin.alt if home_amsl_m is None else home_amsl_m
    wp = trajectory.waypoints
    lat, lon, alt = pymap3d.enu2geodetic(
        wp[:, 0], wp[:, 1], wp[:, 2], origin.lat, origin.lon, origin.alt
    )
    last = len(wp) - 1
    return tuple(
        MissionItemSpec(
            latitude_deg=float(lat[i]),
            longitude_deg=float(lon[i]),
            relative_altitude_m=float(alt[i]) - home_m,
            speed_m_s=float(trajectory.speed_m_s),
            acceptance_radius_m=float(acceptance_radius_m),
            is_fly_through=i != last,
        )
        for i in range(len(wp))
    )


def items_to_enu(
    items: Sequence[MissionItemSpec],
    origin: GeodeticOrigin,
    *,
    home_amsl_m: float | None = None,
) -> NDArray[np.float64]:
    """The (k, 3) ENU positions [m] about ``origin`` of ``items``: the inverse of the above."""
    if not items:
        return np.empty((0, 3), dtype=np.float64)
    home_m = origin.alt if home_amsl_m is None else home_amsl_m
    lat = np.array([it.latitude_deg for it in items], dtype=np.float64)
    lon = np.array([it.longitude_deg for it in items], dtype=np.float64)
    alt = np.array([it.relative_altitude_m + home_m for it in items], dtype=np.float64)
    e, n, u = pymap3d.geodetic2enu(lat, lon, alt, origin.lat, origin.lon, origin.alt)
    return np.column_stack([np.asarray(e), np.asarray(n), np.asarray(u)]).astype(np.float64)


def _float32(x: float) -> float:
    return float(np.float32(x))


def as_transmitted(items: Sequence[MissionItemSpec]) -> tuple[MissionItemSpec, ...]:
    """``items`` as MISSION_ITEM_INT carries them: 1e-7 degree integers, float32 params.

    The safety gate checks these values, not the float64 ones, so that what is checked is what
    the vehicle receives.
    """
    return tuple(
        MissionItemSpec(
            latitude_deg=round(it.latitude_deg * _DEG_E7) / _DEG_E7,
            longitude_deg=round(it.longitude_deg * _DEG_E7) / _DEG_E7,
            relative_altitude_m=_float32(it.relative_altitude_m),
            speed_m_s=_float32(it.speed_m_s),
            acceptance_radius_m=_float32(it.acceptance_radius_m),
            is_fly_through=it.is_fly_through,
        )
        for it in items
    )


def _horizontal_m(a: MissionItemSpec, b: MissionItemSpec) -> float:
    """Approximate ground distance between two nearby items [m] (equirectangular, fine < 1 km)."""
    lat_rad = math.radians((a.latitude_deg + b.latitude_deg) / 2.0)
    dn = math.radians(b.latitude_deg - a.latitude_deg) * 6_371_008.8
    de = math.radians(b.longitude_deg - a.longitude_deg) * 6_371_008.8 * math.cos(lat_rad)
    return math.hypot(de, dn)


def mission_differences(
    expected: Sequence[MissionItemSpec],
    actual: Sequence[MissionItemSpec],
    *,
    position_tolerance_m: float = 0.05,
    speed_tolerance_m_s: float = 0.05,
    radius_tolerance_m: float = 0.05,
) -> tuple[str, ...]:
    """Human-readable differences between two missions; empty when they are the same mission.

    Used to compare a downloaded mission with the one uploaded. Tolerances cover the wire's
    quantisation (about 1 cm) and the adapter's per-upload nonce on the acceptance radius.
    """
    out: list[str] = []
    if len(expected) != len(actual):
        out.append(f"item count: expected {len(expected)}, got {len(actual)}")
        return tuple(out)
    for i, (a, b) in enumerate(zip(expected, actual, strict=True)):
        d_m = _horizontal_m(a, b)
        if not d_m <= position_tolerance_m:
            out.append(f"item {i}: horizontal position off by {d_m:.3f} m")
        dz_m = abs(a.relative_altitude_m - b.relative_altitude_m)
        if not dz_m <= position_tolerance_m:
            out.append(f"item {i}: relative altitude off by {dz_m:.3f} m")
        dv = abs(a.speed_m_s - b.speed_m_s)
        if not dv <= speed_tolerance_m_s:
            out.append(f"item {i}: speed {b.speed_m_s:.3f} m/s, expected {a.speed_m_s:.3f}")
        dr = abs(a.acceptance_radius_m - b.acceptance_radius_m)
        if not dr <= radius_tolerance_m:
            out.append(
                f"item {i}: acceptance radius {b.acceptance_radius_m:.3f} m, "
                f"expected {a.acceptance_radius_m:.3f}"
            )
        if a.is_fly_through != b.is_fly_through:
            out.append(f"item {i}: fly-through {b.is_fly_through}, expected {a.is_fly_through}")
    return tuple(out)
