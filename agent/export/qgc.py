"""One QGroundControl ``.plan`` file per UAV, from the plan JSON.

The QGC JSON plan format (fileType "Plan", version 1): a mission (version 2, PX4 firmware 12,
multirotor vehicle type 2) of NAV_WAYPOINT items (command 16, frame 3 = global, altitude
relative to home) with one DO_CHANGE_SPEED (178) after the first waypoint, the geofence as an
inclusion polygon, no rally points. Waypoint coordinates are the JSON's ``waypoints_geodetic``
unchanged, so the operator sees in QGC exactly what the swarm will fly.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agent.mission.config import Mission

__all__ = ["MAV_CMD_DO_CHANGE_SPEED", "MAV_CMD_NAV_WAYPOINT", "qgc_plan", "write_qgc_plans"]

MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_DO_CHANGE_SPEED = 178
MAV_FRAME_MISSION = 2
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
MAV_AUTOPILOT_PX4 = 12
MAV_TYPE_QUADROTOR = 2
SPEED_TYPE_GROUND = 1
ALT_MODE_RELATIVE = 1
"""QGC's plan-wide altitude mode "relative to home"."""


def _clockwise(latlon: Sequence[Sequence[float]]) -> list[list[float]]:
    """The polygon's vertices in clockwise order on the map, as QGC expects."""
    pts = np.asarray(latlon, dtype=np.float64)
    x, y = pts[:, 1], pts[:, 0]  # lon east, lat north
    area = float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
    ordered = pts if area < 0 else pts[::-1]
    return [[float(lat), float(lon)] for lat, lon in ordered]


def _waypoint(seq: int, lat: float, lon: float, alt_rel_m: float) -> dict[str, Any]:
    return {
        "type": "SimpleItem", "autoContinue": True, "command": MAV_CMD_NAV_WAYPOINT,
        "doJumpId": seq, "frame": MAV_FRAME_GLOBAL_RELATIVE_ALT,
        "params": [0, 0, 0, None, lat, lon, alt_rel_m],
    }


def _change_speed(seq: int, speed_m_s: float) -> dict[str, Any]:
    return {
        "type": "SimpleItem", "autoContinue": True, "command": MAV_CMD_DO_CHANGE_SPEED,
        "doJumpId": seq, "frame": MAV_FRAME_MISSION,
        "params": [SPEED_TYPE_GROUND, speed_m_s, -1, 0, 0, 0, 0],
    }


def qgc_plan(mission: Mission, uav: Mapping[str, Any]) -> dict[str, Any]:
    """The QGC plan of one UAV entry of the plan JSON (``doc["uavs"][id]``)."""
    o = mission.origin
    geo = uav["waypoints_geodetic"]
    speed = float(uav["speed_m_s"])
    items: list[dict[str, Any]] = []
    for lat, lon, alt in geo:
        items.append(_waypoint(len(items) + 1, lat, lon, round(alt - o.alt, 3)))
        if len(items) == 1:
            items.append(_change_speed(len(items) + 1, speed))
    home_lat, home_lon = geo[0][0], geo[0][1]
    fence = mission.origin.to_geodetic(mission.scene.geofence.polygon)[:, :2]
    return {
        "fileType": "Plan",
        "version": 1,
        "groundStation": "QGroundControl",
        "mission": {
            "version": 2,
            "firmwareType": MAV_AUTOPILOT_PX4,
            "vehicleType": MAV_TYPE_QUADROTOR,
            "globalPlanAltitudeMode": ALT_MODE_RELATIVE,
            "cruiseSpeed": speed,
            "hoverSpeed": speed,
            "plannedHomePosition": [home_lat, home_lon, o.alt],
            "items": items,
        },
        "geoFence": {
            "version": 2,
            "circles": [],
            "polygons": [{"inclusion": True, "polygon": _clockwise(fence.tolist()),
                          "version": 1}],
        },
        "rallyPoints": {"version": 2, "points": []},
    }


def write_qgc_plans(mission: Mission, doc: Mapping[str, Any], directory: Path) -> list[Path]:
    """Write ``<uav>.plan`` for every UAV with a trajectory; the paths written."""
    directory.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    for uav_id, uav in doc["uavs"].items():
        if not uav["waypoints_geodetic"]:
            continue
        path = directory / f"{uav_id}.plan"
        path.write_text(json.dumps(qgc_plan(mission, uav), indent=4) + "\n", encoding="utf-8")
        written.append(path)
    return written
