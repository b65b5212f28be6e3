"""Plans by route: the shortest route through the channel, or a lane beside it, flown now or
after the shortest wait that keeps every peer clear (:mod:`planners.routes`,
:mod:`planners.waits`). Tried before any swarm search (``PlannerParams.route_first``): exact,
and milliseconds."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from planners.cornering import MAX_TURN_DEG
from planners.geometry import FloatArray, point_in_polygon, point_segment_distance
from planners.params import PlannerParams
from planners.routes import flyable_polyline, lane_circles, route_through
from planners.safety import Violation, check_trajectory
from planners.scene import Channel, Scene, Trajectory, UavTask
from planners.timing import fly
from planners.visibility import Circles
from planners.waits import first_clear_delay

__all__ = ["route_plan", "unavoidable"]


def route_plan(scene: Scene, task: UavTask, channel: Channel | None,
               others: Sequence[Trajectory], params: PlannerParams, *,
               may_wait: bool = False) -> Trajectory | None:
    """The shortest route through the channel, or a lane beside it, that keeps d_s plus the
    margin from every peer, leaving at once or (``may_wait``) after the shortest delay that
    does; None when none of them does (then the swarm search plans).

    Waits come before lanes: a wait costs time, a lane length (issue: no UAV flies more than
    1.05 L* when waiting would avoid the detour)."""
    if unavoidable(scene, task, others):
        return None
    clearance = scene.safe_distance_m + params.separation_margin_m
    width = params.lane_width_m if params.lane_width_m is not None else clearance
    still = scene.safe_distance_m + 0.5 * params.separation_margin_m
    parked = _parked_circles(task, others, still)
    for lane in range(params.lanes + 1):
        threats = lane_circles(scene, channel, params.threat_margin_m, lane, width)
        xy = _route_round(task, channel, threats, parked, params.route_turn_deg)
        if xy is None or not _turns_in(task, xy, params):
            continue
        traj = _along(task, scene, xy)
        # a peer that never moves has no tracking error: half the margin covers the own
        delay = first_clear_delay(traj, others, clearance,
                                  params.max_wait_s if may_wait else 0.0, params.wait_step_s,
                                  still_clearance_m=still)
        if delay is None:
            continue
        plan = replace(traj, depart_s=traj.depart_s + delay) if delay > 0.0 else traj
        if not check_trajectory(scene, plan, channel, others):
            return plan
    return None


def _along(task: UavTask, scene: Scene, xy: FloatArray) -> Trajectory:
    """The trajectory along route waypoints ``xy`` (start first) at cruise altitude."""
    wp = np.column_stack((xy, np.full(len(xy), scene.cruise_altitude_m)))
    return fly(scene, task.uav_id, wp, depart_s=task.depart_s, start_velocity=task.velocity)


def _turns_in(task: UavTask, xy: FloatArray, params: PlannerParams) -> bool:
    """Whether a moving UAV turns into the route's first leg within the turn limit (a sharper
    turn is for the swarm search, which shapes it)."""
    if task.velocity is None or math.hypot(*task.velocity) <= 1.0:
        return True
    leg = xy[1] - xy[0]
    v = np.asarray(task.velocity, dtype=np.float64)
    cos = float(leg @ v) / max(float(np.hypot(*leg)) * float(np.hypot(*v)), 1e-9)
    return cos >= math.cos(math.radians(MAX_TURN_DEG))


def _route_round(task: UavTask, channel: Channel | None, threats: Circles, parked: Circles,
                 turn_deg: float, rounds: int = 4) -> FloatArray | None:
    """The flyable route round the threats and the parked peers it would pass too close to
    (those are added a few at a time: the graph grows with the square of its circles)."""
    use: list[int] = []
    for _ in range(rounds):
        circles = Circles.of([*threats.centers, *parked.centers[use]],
                             [*threats.radii, *parked.radii[use]])
        route = route_through(task.start, task.target, channel, circles)
        if route is None:
            return None
        xy = flyable_polyline(route, turn_deg)
        near = [k for k in range(len(parked)) if k not in use
                and float(point_segment_distance(parked.centers[k], xy[:-1], xy[1:]).min())
                < parked.radii[k]]
        if not near:
            return xy
        use += near
    return None


def _parked_circles(task: UavTask, others: Sequence[Trajectory], clearance_m: float) -> Circles:
    """Where the peers end (they hold there for good) and where peers hover, as circles the
    route goes round (``clearance_m``: they stand still, so d_s plus half the margin), but
    those that hold the own start or target: no route avoids them (a wait may)."""
    ends = [(float(o.waypoints[-1, 0]), float(o.waypoints[-1, 1])) for o in others
            if o.uav_id != task.uav_id and (math.isinf(o.until_s) or o.length_m < 1e-6)]
    keep = [e for e in ends if math.dist(e, task.start) > clearance_m
            and math.dist(e, task.target) > clearance_m]
    return Circles.of(keep, [clearance_m + 0.5] * len(keep))


def unavoidable(
    scene: Scene, task: UavTask, others: Sequence[Trajectory]
) -> tuple[Violation, ...]:
    """Violations that every path from this start to this target must have."""
    found: list[Violation] = []
    fence = scene.geofence
    for name, (x, y) in (("start", task.start), ("target", task.target)):
        for threat in scene.threats:
            if np.hypot(x - threat.center[0], y - threat.center[1]) < threat.radius_m:
                found.append(Violation("threat", f"{name} lies inside threat {threat.name!r}"))
        if len(fence.polygon) >= 3 and not bool(
            point_in_polygon(np.array([x, y]), np.array(fence.polygon))
        ):
            found.append(Violation("geofence", f"{name} lies outside the geofence"))
    if not fence.min_altitude_m <= scene.cruise_altitude_m <= fence.max_altitude_m:
        found.append(Violation("altitude", f"cruise altitude {scene.cruise_altitude_m:.1f} m is "
                               "outside the geofence's altitude band"))
    start = np.array([*task.start, scene.cruise_altitude_m])
    target = np.array([*task.target, scene.cruise_altitude_m])
    # No path arrives before the straight line would; a peer limited in time (``until_s``)
    # that is gone by then cannot be met at the target.
    earliest_arrival_s = task.depart_s + float(np.linalg.norm(target - start)) / scene.speed_m_s
    for o in others:
        if o.uav_id == task.uav_id:
            continue
        d_start = float(np.linalg.norm(o.position_at(task.depart_s) - start))
        if d_start < scene.safe_distance_m and task.depart_s <= o.until_s:
            found.append(Violation("separation", f"{d_start:.2f} m from {o.uav_id} at the start "
                                   f"at departure (needs {scene.safe_distance_m:.1f} m)"))
        d_end = float(np.linalg.norm(o.waypoints[-1] - target))
        if d_end < scene.safe_distance_m and o.until_s >= earliest_arrival_s:
            found.append(Violation("separation", f"{o.uav_id} ends {d_end:.2f} m from the target "
                                   f"(needs {scene.safe_distance_m:.1f} m)"))
    return tuple(found)
