"""Load a mission YAML into frozen domain objects, or explain everything wrong with it.

``load_mission`` is the one boundary where operator input enters the agent: it parses the YAML
(duplicate keys are errors, positions kept for messages), validates the structure with
:mod:`agent.mission.schema`, checks the relations between fields with :mod:`agent.mission.checks`,
and converts the result into :class:`Mission` (planners.scene types inside). On any problem it
raises :class:`MissionError` carrying every error at once, each naming the field path, the value
and the fix, e.g. ``threats[1].radius_m: -5 must be greater than 0 (line 14)``.
"""

from __future__ import annotations

import difflib
import re
import types
import typing
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pymap3d
import yaml
from numpy.typing import ArrayLike, NDArray

from agent.errors import MissionError
from planners.allocation import AllocationParams
from planners.fleet import target_slots
from planners.flight_model import DEFAULT_MODEL
from planners.params import PlannerParams
from planners.scene import Channel, Geofence, Point2, Scene, Threat

if typing.TYPE_CHECKING:
    from pydantic import BaseModel

    from agent.mission.schema import MissionSpec

# pydantic and the schema are imported where a mission is validated, not with this module: the
# onboard agent uses these types but validates in a child process (:mod:`agent.mission.load`)
# and so never holds pydantic (about 13 MB of its resident memory).

__all__ = [
    "AgentParams",
    "Area",
    "FleetUav",
    "Mission",
    "MissionError",
    "Origin",
    "load_mission",
    "load_mission_spec",
    "mission_from_spec",
    "parse_mission",
]


@dataclass(frozen=True)
class Origin:
    """The geodetic point of ENU (0, 0, 0)."""

    lat: float
    """Latitude, WGS-84 [deg]."""
    lon: float
    """Longitude, WGS-84 [deg]."""
    alt: float
    """Altitude above mean sea level [m]."""

    def to_geodetic(self, enu: ArrayLike) -> NDArray[np.float64]:
        """WGS-84 ``(lat, lon, alt AMSL)`` rows for ENU rows ``(e, n[, up])`` [m].

        Latitude and longitude come from pymap3d's exact ENU conversion; the altitude is
        ``alt + up``, the convention of CONTRACTS.md (height above the origin, flat ground).
        """
        pts = np.atleast_2d(np.asarray(enu, dtype=np.float64))
        up = pts[:, 2] if pts.shape[1] > 2 else np.zeros(len(pts))
        lat, lon, _ = pymap3d.enu2geodetic(pts[:, 0], pts[:, 1], up, self.lat, self.lon,
                                           self.alt, deg=True)
        return np.column_stack([np.asarray(lat, dtype=np.float64),
                                np.asarray(lon, dtype=np.float64), self.alt + up])


@dataclass(frozen=True)
class Area:
    """A circular area in ENU."""

    center: Point2
    """Centre (east, north) [m]."""
    radius_m: float
    """Radius [m]."""


@dataclass(frozen=True)
class FleetUav:
    """A UAV of the mission's fleet and where it starts."""

    id: str
    start: Point2
    """Start (east, north) [m]."""


@dataclass(frozen=True)
class AgentParams:
    """How the onboard agent behaves (see agent.mission.schema.AgentSpec for meanings)."""

    lease_s: float = 1.0
    """Zenoh lease: how soon a silent peer is declared lost [s]."""
    state_rate_hz: float = 5.0
    """State publication rate [Hz]."""
    min_fleet: int = 1
    """UAVs needed to launch once ``launch_wait_s`` has passed (default: the whole fleet)."""
    launch_wait_s: float = 60.0
    """How long to wait for the whole fleet before launching with ``min_fleet`` [s]."""
    debounce_s: float = 0.2
    """Membership changes closer together than this form one epoch [s]."""
    deviation_margin_m: float = 15.0
    """Off or behind the plan by more than this triggers a replan [m]."""
    on_shutdown: Literal["continue", "hold", "rtl"] = "continue"
    """What the vehicle does when its agent stops."""
    vehicle_max_speed_m_s: float = 12.0
    """The vehicle's top horizontal speed [m/s]."""
    acceptance_radius_m: float = 2.0
    """A waypoint counts as reached within this distance [m]."""
    reaction_horizon_s: float = 2.0
    """How long a lower-priority UAV may still fly its previous plan after a higher-priority
    one replans (its commit wait, replan and upload) [s, wall]; plans keep d_s from those
    flights that long (times the sim speedup, plus the in-flight lead). 0 turns it off."""


@dataclass(frozen=True)
class Mission:
    """A validated mission, ready for planning and flying."""

    name: str
    """Mission name, also the Zenoh namespace."""
    origin: Origin
    scene: Scene
    """Threats, channels (given or generated), geofence, d_s, cruise altitude and speed."""
    start_area: Area
    target_area: Area
    target_slots: tuple[Point2, ...]
    """Target points in the target area, ``2 (d_s + M/2) + 2`` m or 1.5 x d_s apart
    (target_spacing_m), central first."""
    fleet: tuple[FleetUav, ...]
    allocation: AllocationParams
    planner: PlannerParams
    agent: AgentParams
    channels_generated: bool = False
    """True when the YAML gave no channels and they were generated from the threats."""

    def starts(self) -> dict[str, Point2]:
        """Fleet start per UAV id, in fleet order."""
        return {uav.id: uav.start for uav in self.fleet}


# ---------------------------------------------------------------- YAML with positions


class _StrictLoader(yaml.SafeLoader):
    """Safe YAML that refuses duplicate keys (PyYAML would keep the last one silently)."""


def _construct_mapping(loader: yaml.SafeLoader, node: yaml.MappingNode) -> dict[Any, Any]:
    seen: dict[Any, int] = {}
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=True)
        if isinstance(key, typing.Hashable) and key in seen:
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {key!r} (first given on line {seen[key]})",
                key_node.start_mark)
        if isinstance(key, typing.Hashable):
            seen[key] = key_node.start_mark.line + 1
    return loader.construct_mapping(node, deep=True)


_StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)
# YAML 1.1 (PyYAML) reads 4e-3 as a string, YAML 1.2 and every editor as a number. The schema's
# numbers are strict (a string is an error), so without this `energy_coefficient: 4e-3` would
# be refused.
_StrictLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float", re.compile(r"^[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+$"),
    list("-+0123456789"))


def _unreadable(text: str, source: str, exc: yaml.reader.ReaderError) -> MissionError:
    """A character YAML does not allow (the reader checks the whole text up front)."""
    pos = max(0, min(int(exc.position), len(text)))
    line, column = text.count("\n", 0, pos) + 1, pos - (text.rfind("\n", 0, pos) + 1) + 1
    return MissionError([f"{source}:{line}:{column}: YAML syntax error: character "
                         f"#x{int(exc.character):04x} is not allowed in YAML; remove it"])


def _parse_yaml(text: str, source: str) -> tuple[Any, yaml.Node | None]:
    try:
        loader = _StrictLoader(text)
    except yaml.reader.ReaderError as exc:
        raise _unreadable(text, source, exc) from None
    try:
        node = loader.get_single_node()
        data = loader.construct_document(node) if node is not None else None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = f"{source}:{mark.line + 1}:{mark.column + 1}" if mark else source
        what = "; ".join(str(p) for p in (exc.context, exc.problem) if p) or str(exc)
        if "'\\t'" in what:
            what += " (indent with spaces, not tabs)"
        raise MissionError([f"{where}: YAML syntax error: {what}"]) from None
    except yaml.reader.ReaderError as exc:
        raise _unreadable(text, source, exc) from None
    except yaml.YAMLError as exc:
        raise MissionError([f"{source}: YAML error: {exc}"]) from None
    finally:
        loader.dispose()
    return data, node


def _line_of(node: yaml.Node | None, loc: Sequence[str | int]) -> int | None:
    """The 1-based line of the deepest YAML node on the path ``loc``."""
    if node is None:
        return None
    line = node.start_mark.line + 1
    for part in loc:
        if isinstance(node, yaml.MappingNode):
            match = next(((k, v) for k, v in node.value
                          if isinstance(k, yaml.ScalarNode) and k.value == str(part)), None)
            if match is None:
                break
            line = match[0].start_mark.line + 1
            node = match[1]
        elif isinstance(node, yaml.SequenceNode) and isinstance(part, int) \
                and 0 <= part < len(node.value):
            node = node.value[part]
            line = node.start_mark.line + 1
        else:
            break
    return line


# ---------------------------------------------------------------- error messages


_PLAIN_KEY_RE = re.compile(r"[A-Za-z_][A-Za-z0-9_\-]*")


def _path(loc: Sequence[str | int]) -> str:
    """``threats[1].radius_m``; a key that is not a plain name is quoted: ``origin[' ']``."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif _PLAIN_KEY_RE.fullmatch(str(part)):
            out += ("." if out else "") + str(part)
        else:
            out += f"[{str(part)!r}]"
    return out or "(mission)"


def _unwrap(tp: Any) -> Any:
    """Strip Annotated and ``| None`` so that the model or list type shows."""
    while True:
        origin = typing.get_origin(tp)
        if origin is typing.Annotated:
            tp = typing.get_args(tp)[0]
        elif origin in (typing.Union, types.UnionType):
            rest = [a for a in typing.get_args(tp) if a is not type(None)]
            tp = rest[0]
        else:
            return tp


def _model_at(loc: Sequence[str | int]) -> type[BaseModel] | None:
    """The schema model that the mapping at ``loc`` is validated against."""
    from pydantic import BaseModel

    from agent.mission.schema import MissionSpec

    tp: Any = MissionSpec
    for part in loc:
        tp = _unwrap(tp)
        if isinstance(part, int):
            args = typing.get_args(tp)
            if typing.get_origin(tp) is not list or not args:
                return None
            tp = args[0]
        elif isinstance(tp, type) and issubclass(tp, BaseModel) and part in tp.model_fields:
            tp = tp.model_fields[part].annotation
        else:
            return None
    tp = _unwrap(tp)
    return tp if isinstance(tp, type) and issubclass(tp, BaseModel) else None


def _show(value: Any) -> str:
    text = repr(value) if isinstance(value, str) else str(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _describe(err: Mapping[str, Any]) -> str:
    loc: tuple[str | int, ...] = tuple(err["loc"])
    kind = err["type"]
    if kind == "missing":
        model = _model_at(loc[:-1])
        field = model.model_fields.get(str(loc[-1])) if model else None
        hint = f" ({field.description})" if field is not None and field.description else ""
        return f"{_path(loc)}: is required; add it{hint}"
    if kind == "extra_forbidden":
        model = _model_at(loc[:-1])
        allowed = list(model.model_fields) if model else []
        close = difflib.get_close_matches(str(loc[-1]), allowed, n=1)
        guess = f"did you mean {close[0]!r}? " if close else ""
        return (f"{_path(loc)}: unknown key; {guess}allowed here: {', '.join(allowed)}")
    msg = str(err["msg"]).removeprefix("Value error, ")
    msg = msg.replace("Input should be a valid tuple", "must be a list like [east, north]")
    for noun in ("Input should", "String should", "Tuple should", "List should"):
        msg = msg.replace(noun, "must")
    msg = msg.replace(" after validation", "")
    if kind == "string_pattern_mismatch":
        msg = ("must use only lower-case letters, digits, '-' and '_'" if loc == ("mission",)
               else "must use only letters, digits, '-' and '_'")
    elif kind in _STRICT_TYPES and isinstance(err["input"], str):
        msg = f"{msg}, not a string; write it without quotes"
    elif kind == "too_short" and loc == ("fleet",):
        msg = "must list at least one UAV: fleet: [{id: uav1, start: [east, north]}, ...]"
    return f"{_path(loc)}: {_show(err['input'])} {msg}"


_STRICT_TYPES = {"float_type", "int_type", "bool_type"}
"""Errors of the strict number and flag types (a quoted "150" is a string in YAML)."""


def _with_line(text: str, node: yaml.Node | None, loc: Sequence[str | int]) -> str:
    line = _line_of(node, loc)
    return f"{text} (line {line})" if line is not None else text


# ---------------------------------------------------------------- loading


def _validate(data: Any, node: yaml.Node | None, source: str) -> MissionSpec:
    from pydantic import ValidationError

    from agent.mission.checks import Problem, check_mission
    from agent.mission.schema import MissionSpec

    if not isinstance(data, dict):
        kind = "nothing" if data is None else type(data).__name__
        raise MissionError([f"{source}: the mission must be a YAML mapping of keys "
                            f"(mission:, origin:, ...), found {kind}"])
    try:
        spec = MissionSpec.model_validate(data)
    except ValidationError as exc:
        errors = [_with_line(_describe(e), node, tuple(e["loc"])) for e in exc.errors()]
        raise MissionError(errors) from None
    problems: list[Problem] = check_mission(spec, target_slots)
    if problems:
        raise MissionError([_with_line(f"{_path(p.loc)}: {p.message}", node, p.loc)
                            for p in problems])
    return spec


def parse_mission(text: str, source: str = "<mission>") -> tuple[MissionSpec, Mission]:
    """Validate mission YAML ``text``; ``source`` names it in messages. Raises MissionError."""
    data, node = _parse_yaml(text, source)
    spec = _validate(data, node, source)
    return spec, mission_from_spec(spec)


def _read(path: str | Path) -> str:
    try:
        return Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise MissionError([f"{path}: no such file"]) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise MissionError([f"{path}: cannot read: {exc}"]) from None


def load_mission_spec(path: str | Path) -> MissionSpec:
    """The validated schema form of a mission file (for dumping and editing tools)."""
    return parse_mission(_read(path), str(path))[0]


def load_mission(path: str | Path) -> Mission:
    """Load and validate a mission file. Raises MissionError listing every problem."""
    return parse_mission(_read(path), str(path))[1]


def mission_from_spec(spec: MissionSpec) -> Mission:
    """Convert a validated (and checked) spec into domain objects."""
    from agent.mission.checks import generate_channels, target_spacing_m

    channels = spec.channels if spec.channels is not None else generate_channels(spec)
    scene = Scene(
        threats=tuple(Threat(t.name, t.center, t.radius_m, t.value) for t in spec.threats),
        channels=tuple(Channel(c.name, c.gate, c.value) for c in channels),
        geofence=Geofence(tuple(spec.geofence.polygon), spec.geofence.max_altitude_m,
                          spec.geofence.min_altitude_m),
        safe_distance_m=spec.safe_distance_m,
        cruise_altitude_m=spec.cruise.altitude_m,
        speed_m_s=spec.cruise.speed_m_s,
        # PX4 flies every plan (and the sitl flies PX4's chain): time plans as it flies them
        flight=DEFAULT_MODEL,
        accept_radius_m=spec.agent.acceptance_radius_m,
    )
    a = spec.agent
    agent = AgentParams(
        lease_s=a.lease_s, state_rate_hz=a.state_rate_hz,
        min_fleet=a.min_fleet if a.min_fleet is not None else max(1, len(spec.fleet)),
        launch_wait_s=a.launch_wait_s, debounce_s=a.debounce_s,
        deviation_margin_m=a.deviation_margin_m, on_shutdown=a.on_shutdown,
        vehicle_max_speed_m_s=a.vehicle_max_speed_m_s, acceptance_radius_m=a.acceptance_radius_m,
        reaction_horizon_s=a.reaction_horizon_s,
    )
    p = spec.planner
    return Mission(
        name=spec.mission,
        origin=Origin(spec.origin.lat, spec.origin.lon, spec.origin.alt),
        scene=scene,
        start_area=Area(spec.start_area.center, spec.start_area.radius_m),
        target_area=Area(spec.target_area.center, spec.target_area.radius_m),
        target_slots=target_slots(spec.target_area.center, spec.target_area.radius_m,
                                  target_spacing_m(spec)),
        fleet=tuple(FleetUav(u.id, u.start) for u in spec.fleet),
        allocation=AllocationParams(spec.allocation.energy_coefficient,
                                    spec.allocation.iterations, spec.allocation.seed),
        planner=PlannerParams(particles=p.particles, iterations=p.iterations,
                              waypoints=p.waypoints, variant=p.variant, polish=p.polish,
                              threat_margin_m=p.threat_margin_m,
                              separation_margin_m=p.separation_margin_m),
        agent=agent,
        channels_generated=spec.channels is None,
    )
