"""The mission YAML as pydantic models: structure, types, ranges and defaults.

This is the operator-facing schema of CONTRACTS.md. Every model forbids unknown keys, so a typo
(``radius: 200`` for ``radius_m``) is an error rather than a silently ignored setting. The models
check one field at a time; relations between fields (a start area inside a threat, a gate beside
its threat, ...) are checked by :mod:`agent.mission.config` once the structure is valid. The same
models produce the JSON Schema that ``swarmplan schema`` writes for editors.

Coordinates are local ENU metres (east, north) relative to ``origin``; altitudes are metres above
the origin unless a key says otherwise.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, Strict, StringConstraints

__all__ = [
    "AgentSpec",
    "AllocationSpec",
    "AreaSpec",
    "ChannelSpec",
    "CruiseSpec",
    "FleetUavSpec",
    "GeofenceSpec",
    "MissionSpec",
    "OriginSpec",
    "PlannerSpec",
    "ThreatSpec",
    "json_schema",
]

Number = Annotated[float, Strict()]
"""A YAML number: an int or a float, never a string ("150"), a bool or null (strict mode)."""
Count = Annotated[int, Strict()]
"""A YAML integer: never a float (3.0), a string or a bool."""
Flag = Annotated[bool, Strict()]
"""A YAML boolean (true/false), never a string or a number."""
Finite = Annotated[Number, Field(allow_inf_nan=False)]
Positive = Annotated[Number, Field(gt=0, allow_inf_nan=False)]
MAX_EXTENT_M = 100_000.0
"""How far from the origin a mission may reach [m]: a multirotor mission is kilometres wide,
and the local ENU plane is a flat-earth approximation. Farther coordinates (1e300 m) used to
overflow the geometry checks instead of being refused."""
Coordinate = Annotated[Number, Field(ge=-MAX_EXTENT_M, le=MAX_EXTENT_M, allow_inf_nan=False)]
Extent = Annotated[Number, Field(gt=0, le=MAX_EXTENT_M, allow_inf_nan=False)]
Vec2 = tuple[Coordinate, Coordinate]
"""A horizontal point [east, north] in metres from the origin."""

MissionName = Annotated[
    str, StringConstraints(pattern=r"^[a-z0-9_-]+$", min_length=1, max_length=64)
]
"""Lower-case letters, digits, '-' and '_': the name is also the Zenoh key namespace."""

ItemName = Annotated[
    str, StringConstraints(pattern=r"^[A-Za-z0-9_-]+$", min_length=1, max_length=64)
]
"""Letters, digits, '-' and '_': names appear in Zenoh keys, file names and tables."""


class _Strict(BaseModel):
    """Base: unknown keys are errors, instances are immutable."""

    model_config = ConfigDict(extra="forbid", frozen=True)


class OriginSpec(_Strict):
    """The geodetic point that ENU (0, 0, 0) stands for."""

    lat: Annotated[Number, Field(ge=-90, le=90, description="Latitude, WGS-84 [deg].")]
    lon: Annotated[Number, Field(ge=-180, le=180, description="Longitude, WGS-84 [deg].")]
    alt: Annotated[Finite, Field(description="Altitude above mean sea level [m].")]


class CruiseSpec(_Strict):
    """How the trajectories are flown."""

    altitude_m: Annotated[Positive, Field(description="Cruise altitude above the origin [m].")]
    speed_m_s: Annotated[Positive, Field(description="Cruise ground speed [m/s].")]


class ThreatSpec(_Strict):
    """A circular keep-out area (radar, no-fly zone), a vertical cylinder."""

    name: ItemName
    center: Annotated[Vec2, Field(description="Centre [east, north] [m].")]
    radius_m: Annotated[Extent, Field(description="Keep-out radius [m].")]
    value: Annotated[
        Positive, Field(description="Threat value; the value of its generated channels.")
    ] = 1.0


class ChannelSpec(_Strict):
    """A way past the threats: the gate segment a UAV's path must cross, and its value w_j."""

    name: ItemName
    gate: Annotated[
        tuple[Vec2, Vec2],
        Field(description="The gate segment [[east, north], [east, north]] [m]; "
              "one end on the edge of the threat it passes."),
    ]
    value: Annotated[Positive, Field(description="w_j of eq. (1): how much it is worth.")] = 1.0
    threat: Annotated[
        ItemName | None,
        Field(description="The threat whose side this gate is beside; default the nearest."),
    ] = None


class AreaSpec(_Strict):
    """A circular area: where the fleet starts, or where its target slots are laid out."""

    center: Annotated[Vec2, Field(description="Centre [east, north] [m].")]
    radius_m: Annotated[Extent, Field(description="Radius [m].")]


class GeofenceSpec(_Strict):
    """Where the swarm may fly: a polygon and an altitude band."""

    polygon: Annotated[
        list[Vec2],
        Field(min_length=3, description="Vertices [[east, north], ...] [m], in order, "
              "the first not repeated at the end."),
    ]
    max_altitude_m: Annotated[
        Positive, Field(description="Highest allowed altitude above the origin [m].")
    ] = 120.0
    min_altitude_m: Annotated[
        Finite, Field(ge=0, description="Lowest allowed cruise altitude above the origin [m].")
    ] = 0.0


class AllocationSpec(_Strict):
    """Channel allocation by MCTS (eq. 1 and 3 of the paper)."""

    energy_coefficient: Annotated[
        Positive,
        Field(description="alpha [1/m]: capacity e_ij = min(1, 1/(alpha * d_ij)), d_ij the "
              "distance to the gate midpoint."),
    ] = 4e-3
    iterations: Annotated[Count, Field(ge=1, le=1_000_000, description="MCTS iterations.")] = 1000
    seed: Annotated[Count, Field(ge=0, description="Seed shared by every agent of a round.")] = 0


class PlannerSpec(_Strict):
    """Trajectory planning by (Know-)PSO."""

    particles: Annotated[Count, Field(ge=2, le=10_000, description="Swarm size.")] = 50
    iterations: Annotated[Count, Field(ge=1, le=100_000, description="PSO iterations.")] = 200
    waypoints: Annotated[
        Count, Field(ge=1, le=50, description="Interior waypoints between start and target.")
    ] = 6
    variant: Annotated[
        Literal["know-pso", "pso"], Field(description="Know-PSO (eqs. 5-8) or plain PSO.")
    ] = "know-pso"
    polish: Annotated[Flag, Field(description="Locally refine the best particle.")] = True
    threat_margin_m: Annotated[
        Finite,
        Field(ge=0, le=100, description="Plans keep this much beyond each threat's radius, for "
              "the vehicle's corner cutting and tracking error [m]."),
    ] = 5.0
    separation_margin_m: Annotated[
        Finite,
        Field(ge=0, le=100, description="Plans keep safe_distance_m plus this from every peer, "
              "for both vehicles' tracking error; the safety gate checks safe_distance_m "
              "itself [m]."),
    ] = 10.0


class AgentSpec(_Strict):
    """The onboard agent's behaviour."""

    lease_s: Annotated[
        Positive, Field(le=60, description="Zenoh lease: how soon a silent peer is lost [s].")
    ] = 1.0
    state_rate_hz: Annotated[
        Positive, Field(le=50, description="How often each agent publishes its state [Hz].")
    ] = 5.0
    min_fleet: Annotated[
        Count | None,
        Field(ge=1, description="UAVs needed to launch after launch_wait_s; default the "
              "whole fleet."),
    ] = None
    launch_wait_s: Annotated[
        Finite, Field(ge=0, description="How long to wait for the whole fleet [s].")
    ] = 60.0
    debounce_s: Annotated[
        Finite, Field(ge=0, le=10, description="Membership changes this close form one epoch [s].")
    ] = 0.2
    deviation_margin_m: Annotated[
        Positive, Field(description="Off or behind the plan by more than this replans [m].")
    ] = 15.0
    on_shutdown: Annotated[
        Literal["continue", "hold", "rtl"],
        Field(description="What the vehicle does when its agent stops."),
    ] = "continue"
    vehicle_max_speed_m_s: Annotated[
        Positive, Field(description="The vehicle's top speed (PX4 MPC_XY_VEL_MAX) [m/s].")
    ] = 12.0
    acceptance_radius_m: Annotated[
        Positive, Field(description="A waypoint counts as reached within this distance [m].")
    ] = 2.0
    reaction_horizon_s: Annotated[
        Finite,
        Field(ge=0, le=30, description="How long a lower-priority UAV may still fly its "
              "previous plan after a higher-priority one replans (commit wait, replan, upload); "
              "plans keep safe_distance_m from those flights that long [s, wall]. 0 turns it "
              "off."),
    ] = 2.0


class FleetUavSpec(_Strict):
    """One UAV of the fleet, for ``plan`` and ``sim`` (a real UAV takes its start from GPS)."""

    id: ItemName
    start: Annotated[Vec2, Field(description="Start [east, north] [m], inside start_area.")]


class MissionSpec(_Strict):
    """A swarmplan mission: the world, the fleet, and how to plan and fly it."""

    model_config = ConfigDict(
        extra="forbid", frozen=True, title="swarmplan mission",
    )

    mission: Annotated[
        MissionName, Field(description="Mission name, also the Zenoh namespace.")
    ]
    origin: OriginSpec
    cruise: CruiseSpec
    safe_distance_m: Annotated[
        Positive, Field(description="d_s: minimum distance between any two UAVs [m].")
    ]
    threats: Annotated[list[ThreatSpec], Field(min_length=1)]
    channels: Annotated[
        list[ChannelSpec] | None,
        Field(description="Omit to generate two per threat, one beside each side."),
    ] = None
    start_area: AreaSpec
    target_area: AreaSpec
    geofence: GeofenceSpec
    allocation: AllocationSpec = AllocationSpec()
    planner: PlannerSpec = PlannerSpec()
    agent: AgentSpec = AgentSpec()
    fleet: Annotated[
        list[FleetUavSpec],
        Field(min_length=1, description="The UAVs, at least one: the agents wait for all of "
              "them before take-off; plan and sim start them here, a real UAV takes its start "
              "from GPS."),
    ]


def json_schema() -> dict[str, Any]:
    """The mission's JSON Schema (draft 2020-12), for editors and other tools."""
    schema = MissionSpec.model_json_schema()
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", **schema}
