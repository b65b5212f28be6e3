"""Recorded PX4 flights as test cases: the derived fixture, and the flight model flown on them.

The fixture (``tests/data/px4_dynamics.json``, written by ``bench/px4_fit.py --write-fixture``
from the recordings of real PX4) holds per scenario what was uploaded (waypoints, speed,
acceptance radius), the start state, the speed commands, when PX4 reported each waypoint
reached, and the horizontal track at 5 Hz, all on a clock that starts at the start command.

:func:`fly_in_process` flies a scenario on :mod:`sitl.flight` directly (no MAVLink): the same
items as MAVSDK encodes them, from the same start state, with the same speed commands. The
MAVSDK replay test flies the same scenarios through real MAVSDK against ``sitl.vehicle``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from planners.geometry import FloatArray
from sitl import flight
from sitl.flight import FlightState
from sitl.geo import Origin
from sitl.kinematics import Body
from sitl.mission import MissionItem, to_plan
from sitl.modes import FlightMode, LandedState

__all__ = [
    "ALTITUDE_M",
    "FIXTURE",
    "ORIGIN",
    "Fit",
    "Flown",
    "Scenario",
    "compare",
    "fly_in_process",
    "hovering",
    "load_fixture",
    "mission_items",
    "moving",
    "parse_scenarios",
]

FIXTURE = Path(__file__).resolve().parents[1] / "tests" / "data" / "px4_dynamics.json"
"""The derived fixture, in the repository."""
ORIGIN = Origin(47.397742, 8.545594, 488.0)
"""PX4 SITL's default home, where the recordings were made."""
ALTITUDE_M = 20.0
"""Every recorded item is at 20 m above home."""


@dataclass(frozen=True)
class Scenario:
    """One recorded mission flight of PX4."""

    name: str
    waypoints: FloatArray
    """(k, 2) ENU items flown [m], at ``ALTITUDE_M``."""
    speed_m_s: float
    """Every item's speed (MAVSDK's DO_CHANGE_SPEED after each waypoint) [m/s]."""
    accept_radius_m: float
    """Every item's acceptance radius [m]."""
    start: tuple[float, float, float]
    """Position at the start command (east, north, up) [m]."""
    start_velocity: tuple[float, float]
    """Horizontal velocity at the start command (east, north) [m/s]."""
    on_ground: bool
    """Started disarmed on the ground (armed together with the start)."""
    speed_commands: tuple[tuple[float, float], ...]
    """(time [s], speed [m/s]) of each Action.set_current_speed."""
    reached_s: tuple[float | None, ...]
    """When PX4 reported each waypoint reached (MISSION_ITEM_REACHED) [s]."""
    track_t_s: FloatArray
    """Track sample times [s] (5 Hz)."""
    track: FloatArray
    """(m, 3) ENU positions of the track [m]."""
    before: FloatArray | None = None
    """(k, 2) items of the mission flown before this one, when this one was uploaded in flight."""
    upload_east_m: float = math.nan
    """This mission was uploaded when the earlier one reached this east coordinate [m]."""
    passing_m_s: tuple[float | None, ...] = ()
    """PX4's horizontal speed at its closest approach to each waypoint [m/s]."""

    @property
    def moving_start(self) -> bool:
        """It started in flight at speed (a re-upload)."""
        return math.hypot(*self.start_velocity) > 1.0

    @property
    def end_s(self) -> float:
        """When PX4 reported the last waypoint reached [s]."""
        last = self.reached_s[-1]
        return float(last) if last is not None else float(self.track_t_s[-1])


def _triple(v: Sequence[float]) -> tuple[float, float, float]:
    return float(v[0]), float(v[1]), float(v[2])


def _pair(v: Sequence[float]) -> tuple[float, float]:
    return float(v[0]), float(v[1])


def load_fixture(path: Path = FIXTURE) -> dict[str, Scenario]:
    """The scenarios of the derived fixture, by name."""
    return parse_scenarios(json.loads(path.read_text())["scenarios"])


def parse_scenarios(raw: dict[str, Any]) -> dict[str, Scenario]:
    """Scenarios from the fixture's ``scenarios`` mapping (as ``bench/px4_fit.py`` derives
    it from the recordings)."""
    out: dict[str, Scenario] = {}
    for name, d in raw.items():
        tr = d["track"]
        before = d.get("before")
        out[name] = Scenario(
            name=name,
            waypoints=np.array(d["waypoints_enu"], dtype=np.float64),
            speed_m_s=float(d["speed_m_s"]),
            accept_radius_m=float(d["acceptance_radius_m"]),
            start=_triple(d["start"]["position_enu"]),
            start_velocity=_pair(d["start"]["velocity_en"]),
            on_ground=bool(d["start"]["on_ground"]),
            speed_commands=tuple((float(t), float(v)) for t, v in d["speed_commands"]),
            reached_s=tuple(None if t is None else float(t) for t in d["reached_s"]),
            track_t_s=np.array(tr["t_s"], dtype=np.float64),
            track=np.column_stack([tr["east_m"], tr["north_m"], tr["up_m"]]).astype(np.float64),
            before=None if before is None else np.array(before["waypoints_enu"], dtype=np.float64),
            upload_east_m=float(before["upload_east_m"]) if before is not None else math.nan,
            passing_m_s=tuple(None if v is None else float(v) for v in d.get("passing_m_s", [])),
        )
    return out


def mission_items(points: Sequence[Sequence[float]] | FloatArray, speed_m_s: float,
                  accept_radius_m: float, up_m: float = ALTITUDE_M) -> tuple[MissionItem, ...]:
    """Items as MAVSDK encodes MissionItems with a speed: NAV_WAYPOINT + DO_CHANGE_SPEED each,
    fly-through except the last (hold 0)."""
    items: list[MissionItem] = []
    for p in points:
        lat, lon, _ = ORIGIN.to_geodetic(float(p[0]), float(p[1]), 0.0)
        items.append(MissionItem(len(items), 3, 16, int(not items), 1, 0.0, accept_radius_m, 0.0,
                                 math.nan, round(lat * 1e7), round(lon * 1e7), up_m))
        items.append(MissionItem(len(items), 2, 178, 0, 1, 1.0, speed_m_s, -1.0, 0.0, 0, 0,
                                 math.nan))
    return tuple(items)


def hovering(east_m: float, north_m: float, up_m: float = ALTITUDE_M,
             state: FlightState | None = None) -> FlightState:
    """An armed vehicle hovering in HOLD at a point, its controller settled."""
    s = state or FlightState()
    body = Body(east_m=east_m, north_m=north_m, up_m=up_m)
    return replace(s, body=body, armed=True, landed=LandedState.IN_AIR, mode=FlightMode.LOITER,
                   target=(east_m, north_m, up_m), home=(0.0, 0.0, 0.0))


def moving(east_m: float, north_m: float, v_east_m_s: float, v_north_m_s: float,
           up_m: float = ALTITUDE_M, state: FlightState | None = None) -> FlightState:
    """An armed vehicle in flight at a steady velocity: its integrator holds off the drag."""
    s = hovering(east_m, north_m, up_m, state)
    drag = s.config.model.drag_per_s
    body = replace(s.body, v_east_m_s=v_east_m_s, v_north_m_s=v_north_m_s,
                   integ_east=drag * v_east_m_s, integ_north=drag * v_north_m_s,
                   force_east=drag * v_east_m_s, force_north=drag * v_north_m_s,
                   turn_cap_m_s=math.hypot(v_east_m_s, v_north_m_s))
    return replace(s, body=body)


@dataclass(frozen=True)
class Flown:
    """A scenario flown by the model: its track and when it reached each waypoint."""

    t_s: FloatArray
    """Sample times since the start command [s]."""
    track: FloatArray
    """(m, 3) ENU positions [m]."""
    reached_s: tuple[float | None, ...]
    """When each waypoint was reported reached [s]."""


def _start_state(sc: Scenario, dt_s: float) -> FlightState:
    if sc.on_ground:
        s = replace(FlightState(), body=Body(east_m=sc.start[0], north_m=sc.start[1]))
        return s
    if sc.moving_start:
        s = moving(sc.start[0], sc.start[1], *sc.start_velocity)
        # it is flying the earlier mission at its speed
        before = sc.before if sc.before is not None else sc.waypoints[-1:]
        s = flight.load_mission(s, to_plan(mission_items(before, sc.speed_m_s,
                                                         sc.accept_radius_m), ORIGIN), 1)
        s, _ = flight.set_mode(s, FlightMode.MISSION)
        return replace(s, speed_m_s=sc.speed_m_s, mission_speed_m_s=sc.speed_m_s,
                       current_seq=2 * (len(before) - 1))
    return hovering(sc.start[0], sc.start[1])


def fly_in_process(sc: Scenario, dt_s: float = 0.05, after_s: float = 8.0,
                   state: FlightState | None = None, limit_s: float | None = None) -> Flown:
    """Fly ``sc`` on the flight model: upload, (arm,) start, speed commands as recorded."""
    s = state if state is not None else _start_state(sc, dt_s)
    t0 = s.t_s
    plan = to_plan(mission_items(sc.waypoints, sc.speed_m_s, sc.accept_radius_m), ORIGIN)
    s = flight.load_mission(s, plan, 2)
    if sc.on_ground:
        s, _ = flight.arm(s)
    if s.mode is not FlightMode.MISSION:
        s, _ = flight.set_mode(s, FlightMode.MISSION)
    commands = list(sc.speed_commands)
    n = len(sc.waypoints)
    reached: list[float | None] = [None] * n
    count = s.reached_count
    times: list[float] = [0.0]
    track: list[tuple[float, float, float]] = [(s.body.east_m, s.body.north_m, s.body.up_m)]
    limit = limit_s if limit_s is not None else sc.end_s * 1.5 + 60.0
    t = 0.0
    while t < limit:
        while commands and commands[0][0] <= t + 1e-9:
            s, _ = flight.change_speed(s, commands.pop(0)[1])
        s = flight.step(s, dt_s)
        t = s.t_s - t0
        if s.reached_count != count:
            count = s.reached_count
            wp = (s.reached_seq - 1) // 2
            if 0 <= wp < n and reached[wp] is None:
                reached[wp] = t
        times.append(t)
        track.append((s.body.east_m, s.body.north_m, s.body.up_m))
        if s.complete and reached[-1] is not None and t > reached[-1] + after_s:
            break
    return Flown(np.array(times), np.array(track), tuple(reached))


@dataclass(frozen=True)
class Fit:
    """How closely a flight matches the recording."""

    p50_m: float
    """Median horizontal distance at equal time since the start [m]."""
    p95_m: float
    """95th percentile of it [m]."""
    max_m: float
    """Largest [m]."""
    last_ratio: float
    """Time to reach the last waypoint over PX4's [-]."""
    waypoint_errors_s: tuple[float, ...]
    """Reached time minus PX4's, per waypoint [s] (NaN where either is missing)."""


def compare(sc: Scenario, t_s: FloatArray, track: FloatArray,
            reached_s: Sequence[float | None]) -> Fit:
    """Horizontal distance to PX4's track at equal time since the start command, up to PX4's
    last waypoint, and the reached times against PX4's."""
    keep = (sc.track_t_s >= 0.0) & (sc.track_t_s <= sc.end_s)
    tt = sc.track_t_s[keep]
    east = np.interp(tt, t_s, track[:, 0])
    north = np.interp(tt, t_s, track[:, 1])
    err = np.hypot(east - sc.track[keep, 0], north - sc.track[keep, 1])
    errors = tuple(math.nan if a is None or b is None else a - b
                   for a, b in zip(reached_s, sc.reached_s, strict=True))
    last = reached_s[-1]
    ratio = last / sc.end_s if last is not None else math.nan
    return Fit(float(np.percentile(err, 50)), float(np.percentile(err, 95)), float(err.max()),
               ratio, errors)
