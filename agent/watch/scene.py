"""The mission's geometry for the page, in local ENU metres: ``GET /api/mission`` (pure).

What the page draws under the UAVs: the geofence, the threats, the channels' gates, the start
and target areas, the target slots and the fleet's starts. All of it is in the mission YAML,
which the observer loads itself: nothing of it travels on the bus.
"""

from __future__ import annotations

from typing import Any

from agent.mission.config import Mission

__all__ = ["CHANNEL_COLOURS", "channel_colours", "scene_json"]

CHANNEL_COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf",
                   "#8c564b", "#e377c2")
"""One colour per channel, in the mission's channel order (repeating after eight)."""


def channel_colours(mission: Mission) -> dict[str, str]:
    return {c.name: CHANNEL_COLOURS[i % len(CHANNEL_COLOURS)]
            for i, c in enumerate(mission.scene.channels)}


def _pt(p: tuple[float, float]) -> list[float]:
    return [round(float(p[0]), 2), round(float(p[1]), 2)]


def scene_json(mission: Mission) -> dict[str, Any]:
    """The geometry the page draws, with the channel colours it draws plans in."""
    s = mission.scene
    colours = channel_colours(mission)
    return {
        "mission": mission.name,
        "origin": {"lat": mission.origin.lat, "lon": mission.origin.lon,
                   "alt": mission.origin.alt},
        "safe_distance_m": s.safe_distance_m,
        "cruise_altitude_m": s.cruise_altitude_m,
        "speed_m_s": s.speed_m_s,
        "geofence": {"polygon_enu": [_pt(p) for p in s.geofence.polygon],
                     "max_altitude_m": s.geofence.max_altitude_m,
                     "min_altitude_m": s.geofence.min_altitude_m},
        "threats": [{"name": t.name, "center_enu": _pt(t.center), "radius_m": t.radius_m}
                    for t in s.threats],
        "channels": [{"name": c.name, "gate_enu": [_pt(c.gate[0]), _pt(c.gate[1])],
                      "value": c.value, "colour": colours[c.name]} for c in s.channels],
        "start_area": {"center_enu": _pt(mission.start_area.center),
                       "radius_m": mission.start_area.radius_m},
        "target_area": {"center_enu": _pt(mission.target_area.center),
                        "radius_m": mission.target_area.radius_m},
        "target_slots_enu": [_pt(p) for p in mission.target_slots],
        "fleet": [{"id": f.id, "start_enu": _pt(f.start)} for f in mission.fleet],
    }
