"""The part of a mission that ``swarmplan sim`` needs, from ``agent.mission.config.load_mission``.

While ``agent.mission.config`` is not there (helpers build in parallel), a minimal reader of the
same YAML keys stands in; once it is, the validated loader is used and its errors are passed on.
Either way the result is a :class:`MissionView`, so the rest of ``sim`` does not care.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from agent.errors import SimInputError
from agent.sim.track import ThreatCircle
from planners.scene import Point2

__all__ = ["MissionView", "SimInputError", "load_mission_view"]


@dataclass(frozen=True)
class MissionView:
    """What ``sim`` reads from a mission."""

    name: str
    """Mission name, also the Zenoh namespace."""
    origin: tuple[float, float, float]
    """lat [deg], lon [deg], alt AMSL [m] of the ENU origin."""
    fleet: Mapping[str, Point2]
    """UAV id -> fleet start (east, north) [m], in file order."""
    start_center: Point2
    start_radius_m: float
    safe_distance_m: float
    threats: tuple[ThreatCircle, ...]
    scene: Any = None
    """The validated ``planners.scene.Scene`` when ``agent.mission.config`` loaded it (for
    pictures)."""


def load_mission_view(path: str | Path) -> MissionView:
    """Load ``path`` with ``agent.mission.config.load_mission`` if present, else the minimal reader.

    Raises:
        SimInputError: the file is missing or invalid; the message lists every problem.
    """
    if not Path(path).is_file():
        raise SimInputError(f"mission file {str(path)!r} not found")
    try:
        config = importlib.import_module("agent.mission.config")
    except ModuleNotFoundError as exc:
        if exc.name != "agent.mission.config":
            raise
        return _view_from_yaml(Path(path))
    try:
        mission = config.load_mission(path)
    except config.MissionError as exc:
        errors = getattr(exc, "errors", None) or [str(exc)]
        raise SimInputError("\n".join(str(e) for e in errors)) from exc
    view = _view_from_mission(mission)
    if not view.fleet:
        raise SimInputError(_NO_FLEET)
    return view


_NO_FLEET = "fleet: sim needs a fleet list of {id, start} (at least one UAV)"


def _view_from_mission(m: Any) -> MissionView:
    scene = m.scene
    return MissionView(
        name=str(m.name),
        origin=(float(m.origin.lat), float(m.origin.lon), float(m.origin.alt)),
        fleet={str(u.id): (float(u.start[0]), float(u.start[1])) for u in m.fleet},
        start_center=(float(m.start_area.center[0]), float(m.start_area.center[1])),
        start_radius_m=float(m.start_area.radius_m),
        safe_distance_m=float(scene.safe_distance_m),
        threats=tuple(
            ThreatCircle(str(t.name), (float(t.center[0]), float(t.center[1])), float(t.radius_m))
            for t in scene.threats
        ),
        scene=scene,
    )


def _view_from_yaml(path: Path) -> MissionView:
    """Stand-in reader of the keys ``sim`` needs (CONTRACTS.md names); swap-out target."""
    try:
        doc = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise SimInputError(f"{path}: not readable YAML: {exc}") from exc
    if not isinstance(doc, dict):
        raise SimInputError(f"{path}: expected a mapping at the top level")
    errors: list[str] = []

    def num(where: str, v: Any, positive: bool = False) -> float:
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            errors.append(f"{where}: {v!r} must be a number")
            return 0.0
        if positive and v <= 0:
            errors.append(f"{where}: {v!r} must be > 0")
        return float(v)

    def point(where: str, v: Any) -> Point2:
        if not isinstance(v, list | tuple) or len(v) != 2:
            errors.append(f"{where}: {v!r} must be [east, north] in metres")
            return (0.0, 0.0)
        return (num(f"{where}[0]", v[0]), num(f"{where}[1]", v[1]))

    def mapping(key: str) -> dict[str, Any]:
        v = doc.get(key)
        if not isinstance(v, dict):
            errors.append(f"{key}: missing or not a mapping")
            return {}
        return v

    name = doc.get("mission")
    if not isinstance(name, str) or not name:
        errors.append("mission: must be the mission's name (a non-empty string)")
    origin = mapping("origin")
    lat = num("origin.lat", origin.get("lat"))
    lon = num("origin.lon", origin.get("lon"))
    alt = num("origin.alt", origin.get("alt"))
    safe = num("safe_distance_m", doc.get("safe_distance_m"), positive=True)
    start_area = mapping("start_area")
    center = point("start_area.center", start_area.get("center"))
    radius = num("start_area.radius_m", start_area.get("radius_m"), positive=True)
    threats: list[ThreatCircle] = []
    for i, t in enumerate(doc.get("threats") or []):
        if not isinstance(t, dict):
            errors.append(f"threats[{i}]: must be a mapping")
            continue
        threats.append(
            ThreatCircle(
                str(t.get("name", f"threat{i}")),
                point(f"threats[{i}].center", t.get("center")),
                num(f"threats[{i}].radius_m", t.get("radius_m"), positive=True),
            )
        )
    fleet: dict[str, Point2] = {}
    raw_fleet = doc.get("fleet")
    if not isinstance(raw_fleet, list) or not raw_fleet:
        errors.append(_NO_FLEET)
        raw_fleet = []
    for i, u in enumerate(raw_fleet):
        uid = u.get("id") if isinstance(u, dict) else None
        if not isinstance(uid, str) or not uid:
            errors.append(f"fleet[{i}].id: must be a UAV id string")
            continue
        if uid in fleet:
            errors.append(f"fleet[{i}].id: duplicate UAV id {uid!r}")
        fleet[uid] = point(f"fleet[{i}].start", u.get("start"))
    if errors:
        raise SimInputError("\n".join(errors))
    return MissionView(
        name=str(name),
        origin=(lat, lon, alt),
        fleet=fleet,
        start_center=center,
        start_radius_m=radius,
        safe_distance_m=safe,
        threats=tuple(threats),
    )
