"""The planning domain: threats, channels, geofence, UAV tasks and trajectories.

Everything here is a frozen dataclass in local ENU metres (east, north, up) relative to the
mission origin. Planning is horizontal at the cruise altitude: threats are vertical cylinders,
gates are horizontal segments, and a trajectory's waypoints carry the altitude explicitly.

Timing semantics (shared with ``plan --json`` in CONTRACTS.md): a UAV leaves its first waypoint
at ``depart_s`` and flies the polyline, then holds at its last waypoint. Without a
:class:`Timing` it flies at constant ``speed_m_s``; with one (``planners.timing.fly``, from the
scene's flight model) it is where PX4's predicted flight puts it: slower off a hover, slower
through every corner, and later at the target.
As an obstacle, a trajectory may be limited in time (``until_s``): it exists only up to that
instant, e.g. a peer's old plan that it will stop flying once it has reacted to a new one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from planners.flight_model import FlightModel

__all__ = [
    "Channel",
    "Geofence",
    "Point2",
    "Scene",
    "Threat",
    "Timing",
    "Trajectory",
    "UavTask",
]

Point2 = tuple[float, float]
"""A horizontal point (east, north) [m]."""


@dataclass(frozen=True)
class Threat:
    """A circular keep-out area (radar, no-fly zone)."""

    name: str
    """Operator's name for it."""
    center: Point2
    """Centre (east, north) [m]."""
    radius_m: float
    """Radius of the keep-out circle [m]."""
    value: float = 1.0
    """Threat value; informs the channel values when channels are generated."""


@dataclass(frozen=True)
class Channel:
    """A way past the threats: the gate segment a path must cross, and its value w_j."""

    name: str
    """Operator's name (e.g. "top", "bottom")."""
    gate: tuple[Point2, Point2]
    """The segment (two ENU points [m]) the UAV's path must cross."""
    value: float = 1.0
    """w_j in eq. (1)."""

    @property
    def midpoint(self) -> Point2:
        """Gate midpoint [m]; the allocation's distances d_ij are measured to it."""
        (ax, ay), (bx, by) = self.gate
        return ((ax + bx) / 2.0, (ay + by) / 2.0)


@dataclass(frozen=True)
class Geofence:
    """Where the swarm may fly: a horizontal polygon and an altitude band."""

    polygon: tuple[Point2, ...]
    """Vertices (east, north) [m], in order, not repeated at the end."""
    max_altitude_m: float
    """Highest allowed altitude above the origin [m]."""
    min_altitude_m: float = 0.0
    """Lowest allowed altitude above the origin while cruising [m]."""


@dataclass(frozen=True)
class Scene:
    """Everything a planner needs about the world, shared by all UAVs of a mission."""

    threats: tuple[Threat, ...]
    channels: tuple[Channel, ...]
    geofence: Geofence
    safe_distance_m: float
    """d_s: minimum 3-D distance between any two UAVs at any instant [m]."""
    cruise_altitude_m: float
    """Altitude above the origin at which the trajectories are flown [m]."""
    speed_m_s: float
    """Cruise ground speed [m/s]: every waypoint's commanded speed."""
    flight: FlightModel | None = None
    """How the autopilot flies a trajectory (``planners.timing``): None plans on the
    constant-speed clock (pure tests, the paper's model)."""
    accept_radius_m: float = 2.0
    """The acceptance radius of every uploaded waypoint [m]: where PX4 turns to the next."""

    def channel(self, name: str) -> Channel:
        """The channel called ``name``; KeyError if there is none."""
        for ch in self.channels:
            if ch.name == name:
                return ch
        raise KeyError(name)


@dataclass(frozen=True)
class UavTask:
    """One UAV's planning problem: from where, to where, and when it may leave."""

    uav_id: str
    start: Point2
    """Where the new trajectory begins (east, north) [m]: fleet start or predicted position."""
    target: Point2
    """Its own target slot (east, north) [m]."""
    depart_s: float = 0.0
    """When the UAV leaves ``start`` [s], on the plan's clock."""
    velocity: Point2 | None = None
    """Its horizontal velocity (east, north) at ``start`` [m/s] when it is moving as the plan
    takes effect (the first waypoint is then a turn too); None from a hover."""


def _frozen_array(values: object, ncols: int) -> NDArray[np.float64]:
    arr = np.array(values, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != ncols or arr.shape[0] < 2:
        raise ValueError(f"waypoints must be an (k>=2, {ncols}) array, got shape {arr.shape}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class Timing:
    """When the vehicle is where along a trajectory, relative to its departure [s]: the
    autopilot's predicted flight (``planners.timing``) instead of the constant-speed clock.

    Relative, so that a wait (``dataclasses.replace(traj, depart_s=...)``) moves it along.
    """

    waypoint_s: NDArray[np.float64] = field(repr=False)
    """(k,) when each waypoint is reached (PX4: the item's acceptance radius) [s]; 0 first."""
    track_s: NDArray[np.float64] = field(repr=False)
    """(m,) times of the track's vertices [s], increasing from 0; the last is the stop."""
    track: NDArray[np.float64] = field(repr=False)
    """(m, 3) ENU vertices [m] where the vehicle is then; linear in between."""
    start_velocity: Point2 | None = None
    """The horizontal velocity it was timed from at the departure (None: a hover) [m/s]:
    peers need it to time a commit alike."""

    def __post_init__(self) -> None:
        for name in ("waypoint_s", "track_s", "track"):
            arr = np.array(getattr(self, name), dtype=np.float64)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        if (self.track.ndim != 2 or self.track.shape[1] != 3
                or self.track_s.shape != (len(self.track),) or len(self.track) < 2):
            raise ValueError("a timing's track must be (m>=2, 3) with one time per vertex")
        if np.any(np.diff(self.track_s) < 0.0) or self.track_s[0] != 0.0:
            raise ValueError("a timing's track times must increase from 0")

    def after(self, dt_s: float) -> Timing:
        """The same flight ``dt_s`` after the departure, as the new departure."""
        later = self.track_s > dt_s
        head_t = np.concatenate(([dt_s], self.track_s[later])) - dt_s
        head = np.array([[np.interp(dt_s, self.track_s, self.track[:, k]) for k in range(3)]])
        track = np.vstack((head, self.track[later]))
        if len(track) < 2:
            track, head_t = np.vstack((head, head)), np.array([0.0, 0.0])
        ahead = self.waypoint_s[self.waypoint_s > dt_s] - dt_s
        return Timing(np.concatenate(([0.0], ahead)), head_t, track)


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A time-parameterised polyline: leave waypoint 0 at ``depart_s``, fly at ``speed_m_s``
    (or as ``timing`` predicts the autopilot flies it)."""

    uav_id: str
    waypoints: NDArray[np.float64] = field(repr=False)
    """(k, 3) ENU waypoints [m]; read-only. First is the start, last the target."""
    speed_m_s: float
    depart_s: float = 0.0
    """Departure time from the first waypoint [s]."""
    until_s: float = math.inf
    """As an obstacle it exists only up to this time [s] (inf: always). Separation checks
    against it ignore every later instant; it does not change where it is before."""
    timing: Timing | None = field(default=None, repr=False)
    """The autopilot's predicted flight of it; None: constant ``speed_m_s``."""

    _along_m: NDArray[np.float64] = field(init=False, repr=False, compare=False)
    """Distance along the path at each waypoint [m], computed once: checks ask for the times
    of the same trajectory many thousand times in a round."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "waypoints", _frozen_array(self.waypoints, 3))
        if not self.speed_m_s > 0.0:
            raise ValueError(f"speed_m_s must be > 0, got {self.speed_m_s}")
        if math.isnan(self.until_s) or self.until_s == -math.inf:
            raise ValueError(f"until_s must be a time or inf, got {self.until_s}")
        seg = np.sqrt(np.square(self.waypoints[1:] - self.waypoints[:-1]).sum(axis=1))
        along = np.concatenate(([0.0], np.cumsum(seg)))
        along.setflags(write=False)
        object.__setattr__(self, "_along_m", along)
        if self.timing is not None and len(self.timing.waypoint_s) != len(self.waypoints):
            raise ValueError("timing.waypoint_s needs one time per waypoint")

    @cached_property
    def slack_m(self) -> float:
        """How far the timed track strays from the waypoint polyline [m] (0 without a timing):
        spatial screens may use the few waypoints instead of the track, widened by this.
        Computed when first asked (only the waits' screens ask; trajectories are made by the
        thousand in a round)."""
        if self.timing is None or len(self.waypoints) < 2:
            return 0.0
        pts, wp = self.timing.track[:, :2], self.waypoints[:, :2]
        a, ab = wp[:-1], wp[1:] - wp[:-1]
        f = np.clip(np.einsum("mkd,kd->mk", pts[:, None] - a, ab)
                    / np.maximum(np.einsum("kd,kd->k", ab, ab), 1e-12), 0.0, 1.0)
        gap = np.hypot(*(pts[:, None] - (a + f[..., None] * ab)).transpose(2, 0, 1))
        # the vertices' farthest, plus a metre: the track is the predicted flight sampled
        # within its tolerance (planners.timing.TRACK_TOLERANCE_M), corners cut inside
        return float(gap.min(axis=1).max()) + 1.0

    @property
    def length_m(self) -> float:
        """Path length along the polyline [m]."""
        return float(self._along_m[-1])

    @property
    def arrive_s(self) -> float:
        """When it comes to rest at the last waypoint [s]; it holds there afterwards."""
        if self.timing is not None:
            return self.depart_s + float(self.timing.track_s[-1])
        return self.depart_s + self.length_m / self.speed_m_s

    def times(self) -> NDArray[np.float64]:
        """The time [s] at which each waypoint is reached."""
        if self.timing is not None:
            return self.depart_s + self.timing.waypoint_s
        return self.depart_s + self._along_m / self.speed_m_s

    def position_at(self, t_s: float) -> NDArray[np.float64]:
        """ENU position [m] at time ``t_s``: start before departure, target after arrival."""
        points, ts = self.timed()
        return np.array([np.interp(t_s, ts, points[:, k]) for k in range(3)])

    def timed(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(points (m, 3), times (m,))``: where the UAV is when, as a timed polyline (linear
        in between, holding at both ends). Separation is judged on it."""
        if self.timing is not None:
            return self.timing.track, self.depart_s + self.timing.track_s
        return self.waypoints, self.times()

    def clip_from(self, t0_s: float) -> Trajectory:
        """This trajectory from time ``t0_s`` on: its position then becomes the first waypoint.

        An in-flight plan says nothing about the time before its departure, when the UAV was
        still flying its previous plan; a check over all time would count conflicts in the past
        (peers passing the new start point before the UAV got there). Clipping every obstacle at
        the own departure compares only what is still to come. Unchanged if it departs after
        ``t0_s``.
        """
        if t0_s <= self.depart_s:
            return self
        later = self.times() > t0_s
        head = self.position_at(t0_s)
        waypoints = (np.vstack((head, self.waypoints[later])) if later.any()
                     else np.vstack((head, head)))
        timing = None
        if self.timing is not None:
            timing = self.timing.after(t0_s - self.depart_s)
            if len(timing.waypoint_s) != len(waypoints):  # none left: held at the end
                timing = Timing(np.zeros(len(waypoints)), timing.track_s, timing.track)
        return Trajectory(self.uav_id, waypoints, speed_m_s=self.speed_m_s, depart_s=t0_s,
                          until_s=self.until_s, timing=timing)
