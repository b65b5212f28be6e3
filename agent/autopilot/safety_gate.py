"""The safety gate: the last check before a mission goes to the autopilot.

A mission reaches the vehicle only as an :class:`ApprovedMission`, and the only way to get one is
:func:`check_mission` passing: ``agent.autopilot.vehicle.Vehicle.upload`` takes nothing else, and
``ApprovedMission`` cannot be built outside this module (its constructor wants a private key).
So a caller cannot skip the gate by accident; mypy flags passing raw items, and the runtime
refuses a forged token.

What the gate checks, on the numbers the vehicle will actually receive (after the wire's
quantisation, ``agent.autopilot.mission_items.as_transmitted``):

- the planner's own hard check, ``planners.safety.check_trajectory``: gate crossing, threat
  keep-out, horizontal geofence, altitude band, separation >= d_s against every committed peer
  trajectory and every ghost (a lost peer's last commit);
- the altitude band of the geofence, again, on the transmitted altitudes;
- no waypoint lower than ``min_relative_altitude_m`` above home (a waypoint on the ground would
  make PX4 fly into it);
- the item count within what the autopilot stores; the speed within the vehicle's limits;
- the geodetic round trip: every transmitted item converted back to ENU lies within
  ``roundtrip_tolerance_m`` of its planned waypoint (catches a wrong origin or frame).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from agent.autopilot.mission_items import (
    DEFAULT_ACCEPTANCE_RADIUS_M,
    GeodeticOrigin,
    MissionItemSpec,
    as_transmitted,
    items_to_enu,
    trajectory_to_items,
)
from agent.errors import UnsafeMission
from planners.safety import check_trajectory
from planners.scene import Channel, Scene, Trajectory

__all__ = [
    "ApprovedMission",
    "GateFinding",
    "GateResult",
    "UploadLimits",
    "check_mission",
]

_GATE_KEY = object()


@dataclass(frozen=True)
class UploadLimits:
    """What the vehicle accepts, beyond the scene's own rules."""

    max_items: int = 100
    """Most mission items per upload (MAVSDK sends two MAVLink items per waypoint)."""
    max_speed_m_s: float = 12.0
    """The vehicle's top horizontal speed (PX4 MPC_XY_VEL_MAX default) [m/s]."""
    min_speed_m_s: float = 0.5
    """Slowest sensible cruise speed [m/s]."""
    min_relative_altitude_m: float = 2.0
    """Lowest waypoint above home [m]."""
    roundtrip_tolerance_m: float = 0.05
    """ENU -> geodetic (transmitted) -> ENU must land this close to the plan [m]."""
    acceptance_radius_m: float = DEFAULT_ACCEPTANCE_RADIUS_M
    """PX4's waypoint acceptance radius [m]."""


@dataclass(frozen=True)
class GateFinding:
    """One reason the gate refused a mission."""

    kind: str
    """``gate``, ``threat``, ``geofence``, ``altitude``, ``separation`` (from the planner's
    check) or ``speed``, ``item_count``, ``relative_altitude``, ``roundtrip``, ``nonfinite``."""
    detail: str
    """Human text: which item or peer, by how much [m]."""

    def __str__(self) -> str:
        return f"{self.kind}: {self.detail}"


@dataclass(frozen=True)
class ApprovedMission:
    """A mission that passed the gate: the only thing ``Vehicle.upload`` accepts."""

    uav_id: str
    items: tuple[MissionItemSpec, ...]
    """Exactly what goes to the vehicle (already quantised as on the wire)."""
    trajectory: Trajectory = field(repr=False)
    """The trajectory the items were made from."""
    home_amsl_m: float
    """Home altitude the relative altitudes refer to [m AMSL]."""
    _key: object = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self._key is not _GATE_KEY:
            raise TypeError(
                "an ApprovedMission is issued only by agent.autopilot.safety_gate.check_mission")


@dataclass(frozen=True)
class GateResult:
    """The gate's verdict on one mission."""

    uav_id: str
    findings: tuple[GateFinding, ...]
    """Every reason for refusal; empty when the mission passed."""
    mission: ApprovedMission | None
    """The token to upload; None when refused."""

    @property
    def passed(self) -> bool:
        """True when the mission may be uploaded."""
        return self.mission is not None

    def approved(self) -> ApprovedMission:
        """The approved mission; raises :class:`UnsafeMission` listing the findings if refused."""
        if self.mission is None:
            raise UnsafeMission(self.uav_id, [str(f) for f in self.findings])
        return self.mission


def _upload_findings(
    scene: Scene,
    trajectory: Trajectory,
    items: Sequence[MissionItemSpec],
    origin: GeodeticOrigin,
    home_amsl_m: float,
    limits: UploadLimits,
) -> list[GateFinding]:
    out: list[GateFinding] = []
    if len(items) > limits.max_items:
        out.append(GateFinding("item_count", f"{len(items)} items > {limits.max_items}"))
    speed = trajectory.speed_m_s
    if not limits.min_speed_m_s <= speed <= limits.max_speed_m_s:
        out.append(
            GateFinding(
                "speed",
                f"{speed:.2f} m/s outside [{limits.min_speed_m_s}, {limits.max_speed_m_s}] m/s",
            )
        )
    flown = items_to_enu(items, origin, home_amsl_m=home_amsl_m)
    fence = scene.geofence
    for i, (item, (_, _, up_m)) in enumerate(zip(items, flown, strict=True)):
        if not fence.min_altitude_m <= up_m <= fence.max_altitude_m:
            out.append(
                GateFinding(
                    "altitude",
                    f"item {i} at {up_m:.2f} m above the origin, outside the geofence band "
                    f"[{fence.min_altitude_m}, {fence.max_altitude_m}] m",
                )
            )
        if item.relative_altitude_m < limits.min_relative_altitude_m:
            out.append(
                GateFinding(
                    "relative_altitude",
                    f"item {i} at {item.relative_altitude_m:.2f} m above home "
                    f"< {limits.min_relative_altitude_m} m",
                )
            )
    error_m = np.linalg.norm(flown - trajectory.waypoints, axis=1)
    worst = int(np.argmax(error_m))
    if not float(error_m[worst]) <= limits.roundtrip_tolerance_m:
        out.append(
            GateFinding(
                "roundtrip",
                f"item {worst} lands {float(error_m[worst]):.3f} m from its waypoint "
                f"(> {limits.roundtrip_tolerance_m} m): origin or frame mismatch",
            )
        )
    return out


def check_mission(
    scene: Scene,
    trajectory: Trajectory,
    channel: Channel | None,
    committed_and_ghosts: Sequence[Trajectory],
    origin: GeodeticOrigin,
    *,
    home_amsl_m: float | None = None,
    limits: UploadLimits = UploadLimits(),
    separation_from_s: float | None = None,
) -> GateResult:
    """Check ``trajectory`` as the mission it becomes; approve it only if nothing is wrong.

    Args:
        scene: threats, geofence, d_s of the mission.
        trajectory: this UAV's planned trajectory (ENU about ``origin``).
        channel: the allocated channel whose gate the path must cross; None skips that check.
        committed_and_ghosts: every other UAV's committed trajectory for this epoch and every
            ghost; a trajectory with this UAV's own id is ignored (its previous plan).
        origin: the mission origin.
        home_amsl_m: the vehicle's home altitude [m AMSL]; defaults to ``origin.alt``.
        limits: the vehicle's limits.
        separation_from_s: check separation only from this time on (None: all time), both
            sides clipped there (``planners.scene.Trajectory.clip_from``). For an in-flight mission
            whose first item lies ahead of the vehicle, or a plan whose departure has passed: before
            that time the vehicle is elsewhere (on its way to the first item, or flying its
            previous mission), and a clipped obstacle would be compared with a past position,
            a phantom conflict.

    Returns:
        The verdict; ``result.approved()`` is what ``Vehicle.upload`` takes.
    """
    home_m = origin.alt if home_amsl_m is None else home_amsl_m
    uav_id = trajectory.uav_id
    if not (np.isfinite(trajectory.waypoints).all() and math.isfinite(trajectory.speed_m_s)):
        finding = GateFinding("nonfinite", "trajectory has NaN or infinite waypoints or speed")
        return GateResult(uav_id=uav_id, findings=(finding,), mission=None)
    others = [t for t in committed_and_ghosts if t.uav_id != uav_id]
    if separation_from_s is None:
        violations = check_trajectory(scene, trajectory, channel, others)
    else:
        t0 = separation_from_s
        violations = check_trajectory(scene, trajectory, channel, []) + tuple(
            v for v in check_trajectory(scene, trajectory.clip_from(t0), None,
                                        [o.clip_from(t0) for o in others if o.until_s >= t0])
            if v.kind == "separation")
    findings = [GateFinding(v.kind, v.detail) for v in violations]
    items = as_transmitted(
        trajectory_to_items(
            trajectory, origin, home_amsl_m=home_m, acceptance_radius_m=limits.acceptance_radius_m
        )
    )
    findings += _upload_findings(scene, trajectory, items, origin, home_m, limits)
    if findings:
        return GateResult(uav_id=uav_id, findings=tuple(findings), mission=None)
    mission = ApprovedMission(
        uav_id=uav_id, items=items, trajectory=trajectory, home_amsl_m=home_m, _key=_GATE_KEY
    )
    return GateResult(uav_id=uav_id, findings=(), mission=mission)
