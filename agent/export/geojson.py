"""The plan and its world as one GeoJSON FeatureCollection, for any map tool.

RFC 7946: positions are [longitude, latitude(, altitude)] in WGS-84 degrees (altitude AMSL [m]);
polygon rings are closed (first position repeated last) and exterior rings run
counter-clockwise. Circles (threats, start and target areas) become 64-gons. Each feature's
``properties.kind`` says what it is: trajectory, threat, gate, geofence, start_area,
target_area.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from agent.mission.config import Mission
from planners.scene import Point2

__all__ = ["CIRCLE_VERTICES", "geojson_document"]

CIRCLE_VERTICES = 64


def _lonlat(mission: Mission, enu: Sequence[Sequence[float]] | NDArray[np.float64]
            ) -> list[list[float]]:
    geo = mission.origin.to_geodetic(enu)
    return [[round(lon, 9), round(lat, 9)] for lat, lon, _ in geo.tolist()]


def _ring(mission: Mission, enu: NDArray[np.float64]) -> list[list[float]]:
    """A closed, counter-clockwise ring from ENU vertices (east/north is not mirrored)."""
    x, y = enu[:, 0], enu[:, 1]
    if float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))) < 0:
        enu = enu[::-1]
    ring = _lonlat(mission, enu)
    return [*ring, ring[0]]


def _circle(center: Point2, radius_m: float) -> NDArray[np.float64]:
    angles = np.linspace(0.0, 2.0 * math.pi, CIRCLE_VERTICES, endpoint=False)
    return np.column_stack([center[0] + radius_m * np.cos(angles),
                            center[1] + radius_m * np.sin(angles)])


def _feature(geometry: dict[str, Any], **properties: Any) -> dict[str, Any]:
    return {"type": "Feature", "geometry": geometry, "properties": properties}


def _polygon(ring: list[list[float]]) -> dict[str, Any]:
    return {"type": "Polygon", "coordinates": [ring]}


def geojson_document(mission: Mission, doc: Mapping[str, Any]) -> dict[str, Any]:
    """The FeatureCollection of a plan JSON ``doc`` and its ``mission``."""
    scene = mission.scene
    features: list[dict[str, Any]] = []
    for uav_id, uav in doc["uavs"].items():
        if not uav["waypoints_geodetic"]:
            continue
        line = [[lon, lat, alt] for lat, lon, alt in uav["waypoints_geodetic"]]
        features.append(_feature({"type": "LineString", "coordinates": line},
                                 kind="trajectory", uav=uav_id, channel=uav["channel"],
                                 length_m=uav["length_m"], speed_m_s=uav["speed_m_s"]))
    for t in scene.threats:
        features.append(_feature(_polygon(_ring(mission, _circle(t.center, t.radius_m))),
                                 kind="threat", name=t.name, radius_m=t.radius_m))
    for c in scene.channels:
        features.append(_feature({"type": "LineString", "coordinates": _lonlat(mission, c.gate)},
                                 kind="gate", channel=c.name, value=c.value))
    fence = scene.geofence
    features.append(_feature(_polygon(_ring(mission, np.asarray(fence.polygon, dtype=float))),
                             kind="geofence", max_altitude_m=fence.max_altitude_m,
                             min_altitude_m=fence.min_altitude_m))
    for kind, area in (("start_area", mission.start_area), ("target_area", mission.target_area)):
        features.append(_feature(_polygon(_ring(mission, _circle(area.center, area.radius_m))),
                                 kind=kind, radius_m=area.radius_m))
    return {"type": "FeatureCollection", "name": mission.name, "features": features}
